"""One parameter table for config YAML, ``-p name:=value`` on the CLIs, the node and the Python API.

Names are the ROS parameter names of CONTRACTS.md §2 (dotted; nested YAML is flattened).
Backend-specific names are the fields of the chosen backend's config dataclass, prefixed with
``recognizer.`` or ``segmenter.`` (e.g. ``recognizer.model``, ``segmenter.flow_preset``).
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from aerotrack_ros.core.engine import EngineConfig
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.core.recognizer import CATEGORY_PRESETS, RecognizerConfig

NODE_NAME = "aerotrack"
MAX_PARAMS_FILE_BYTES = 1 << 20

_REC = RecognizerConfig()
CORE_PARAMS: dict[str, tuple[Any, str]] = {
    "query": ("", "comma-separated phrases, e.g. 'car, red truck, person'"),
    "keyframe_interval": (25, "Δ: frames between Recognizer runs (segment length)"),
    "recognizer.backend": ("detections", "detections | grounding_dino | owlv2 | sam3 | yolo_world"),
    "recognizer.preset": ("", "apply the paper's per-category row (person, car, truck, ...); explicit values win"),
    "recognizer.score_threshold": (_REC.score_threshold, "confidence filter"),
    "recognizer.nms_iou": (_REC.nms_iou, "spatial de-duplication: box NMS IoU"),
    "recognizer.max_detections": (_REC.max_detections, "candidates kept by score before the budget"),
    "recognizer.budget": (_REC.budget, "target budget N: prompts handed to the Segmenter"),
    "recognizer.max_latency_frames": (25, "a Recognizer result later than this many frames is discarded"),
    "recognizer.model": ("", "local path or hub id of the Recognizer model ('' = the backend's own)"),
    "segmenter.backend": ("flow", "flow (embedded CPU default) | sam2 | sam3"),
    "segmenter.model": ("", "local path or hub id of the Segmenter model ('' = the backend's own)"),
}
_LIA_DOC = {
    "enabled": "false = the paper's w/o-LIA ablation (a fresh id per segment and local id)",
    "tau_life": "min association score S (after lost decay) to match a track",
    "gamma": "centre gate: distance <= max(1, gamma * sqrt(max box area))",
    "rho_min": "area(box) / area(track box) gate, lower end",
    "rho_max": "area(box) / area(track box) gate, upper end",
    "t_lost": "segments a lost track stays matchable before it expires",
    "max_mask_area_ratio": "ValidBBox: a mask or box above this share of H*W is invalid",
    "lost_decay": "score decay per missed segment of a lost track",
    "active_bonus": "ranking bonus of active tracks (not used for the threshold)",
    "method": "lia (paper) | iou_first (Grounded-SAM-2 rule) | greedy_iou (ByteTrack-style) baselines",
    "camera_motion": "warp the bank by the estimated camera motion before gating (beyond the paper)",
    "motion_model": "constant-velocity Kalman prediction of lost tracks, gates widen (beyond the paper)",
    "motion_process_noise": "motion model: acceleration std, px/frame^2",
    "motion_measurement_noise": "motion model: box-centre measurement std, px",
    "gate_growth": "motion model: centre gate x (1 + gate_growth * missed segments) for lost tracks",
}
CORE_PARAMS.update({
    f"lia.{f.name}": (f.default, _LIA_DOC.get(f.name, "LIA (REFERENCE.md)")) for f in dataclasses.fields(LIAConfig)
})

NODE_PARAMS: dict[str, tuple[Any, str]] = {
    "image_topic": ("/camera/image_raw", "input images (Image, or CompressedImage on a .../compressed topic)"),
    "image_transport": ("auto", "auto (by topic name / recorded type) | raw | compressed"),
    "query_topic": ("/aerotrack/query", "std_msgs/String query input"),
    "image_qos.reliability": ("best_effort", "best_effort (sensor data) | reliable"),
    "image_qos.depth": (5, "image subscription queue depth"),
    "output_qos.reliability": ("reliable", "reliability of the published topics"),
    "output_qos.depth": (10, "depth of the published topics"),
    "publish_overlay": (True, "publish ~/overlay (rgb8)"),
    "overlay_max_rate": (5.0, "overlay rate limit, Hz"),
    "queue_size": (8, "frames waiting for processing; beyond it the oldest is dropped (counted)"),
    "auto_start": (True, "configure and activate on start-up"),
    "recognizer.threaded": ("auto", "auto | true | false: run the Recognizer in a worker thread"),
    "diagnostics_period": (1.0, "seconds between /diagnostics messages"),
    "max_image_pixels": (4096 * 4096, "images above this many pixels are rejected (counted)"),
    "no_image_warn_s": (5.0, "WARN when no image arrived for this long"),
}


@dataclass
class Settings:
    """Everything a pipeline needs, resolved from the flat parameter dict."""

    engine: EngineConfig
    recognizer: RecognizerConfig
    lia: LIAConfig
    recognizer_backend: str
    recognizer_params: dict[str, Any] = field(default_factory=dict)
    segmenter_backend: str = "flow"
    segmenter_params: dict[str, Any] = field(default_factory=dict)
    node: dict[str, Any] = field(default_factory=dict)
    values: dict[str, Any] = field(default_factory=dict)  # every resolved name → value


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in tree.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, name + "."))
        else:
            out[name] = v
    return out


def load_params_file(path: str | Path, node_name: str = NODE_NAME) -> dict[str, Any]:
    """Read a ROS 2 params file (``node: ros__parameters: ...``, ``/**`` too) or a plain YAML mapping."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"params file {str(p)!r} does not exist")
    if p.stat().st_size > MAX_PARAMS_FILE_BYTES:
        raise ValueError(f"params file {str(p)!r} is over {MAX_PARAMS_FILE_BYTES} bytes")
    try:
        doc = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"params file {str(p)!r} is not valid YAML: {exc}") from None
    if not isinstance(doc, Mapping):
        raise ValueError(f"params file {str(p)!r} must hold a mapping")
    sections = [v["ros__parameters"] for k, v in doc.items()
                if isinstance(v, Mapping) and "ros__parameters" in v and k.strip("/") in (node_name, "**")]
    if not sections and any(isinstance(v, Mapping) and "ros__parameters" in v for v in doc.values()):
        raise ValueError(f"params file {str(p)!r} has no section for node {node_name!r} or '/**'")
    out: dict[str, Any] = {}
    for s in sections or [doc]:
        out.update(flatten(s))
    return out


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``name:=value`` strings → dict; values parsed as YAML like ROS does (``0.5``, ``true``, ``"a, b"``)."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, raw = item.partition(":=")
        if not sep or not name.strip():
            raise ValueError(f"parameter override {item!r} must look like name:=value")
        try:
            value = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            value = raw
        out[name.strip()] = "" if value is None else value
    return out


def _coerce(name: str, value: Any, default: Any) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"parameter {name} must be true or false, got {value!r}")
    elif isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"parameter {name} must be an integer, got {value!r}")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"parameter {name} must be a number, got {value!r}")
        value = float(value)
    elif isinstance(default, str) and not isinstance(value, str):
        value = str(value)
    return value


def backend_fields(kind: str, name: str) -> dict[str, Any]:
    """Field name → default of the config dataclass of backend ``name`` (kind 'recognizer'/'segmenter')."""
    from aerotrack_ros.backends import RECOGNIZERS, SEGMENTERS, config_class, load_class

    cfg = config_class(load_class(RECOGNIZERS if kind == "recognizer" else SEGMENTERS, name, kind))
    return {f.name: (f.default if f.default is not dataclasses.MISSING else f.default_factory())  # type: ignore[misc]
            for f in dataclasses.fields(cfg)}


def known_params(rec_backend: str = "detections", seg_backend: str = "flow") -> dict[str, Any]:
    """Every accepted name → default, for the chosen backends."""
    out = {k: v[0] for k, v in {**CORE_PARAMS, **NODE_PARAMS}.items()}
    for kind, backend in (("recognizer", rec_backend), ("segmenter", seg_backend)):
        for f, d in backend_fields(kind, backend).items():
            out.setdefault(f"{kind}.{f}", d)
    return out


def resolve(params: Mapping[str, Any] | None = None) -> Settings:
    """Validate a flat parameter dict and build the configs (``ValueError`` naming a bad one)."""
    given = dict(params or {})
    rec_backend = str(given.get("recognizer.backend", CORE_PARAMS["recognizer.backend"][0]))
    seg_backend = str(given.get("segmenter.backend", CORE_PARAMS["segmenter.backend"][0]))
    known = known_params(rec_backend, seg_backend)
    for name in given:
        if name not in known:
            close = difflib.get_close_matches(name, list(known), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise ValueError(f"unknown parameter {name!r}{hint}")
    values = dict(known)
    preset = str(given.get("recognizer.preset", "") or "")
    if preset:
        if preset not in CATEGORY_PRESETS:
            raise ValueError(f"recognizer.preset {preset!r} is not one of {', '.join(CATEGORY_PRESETS)}")
        values.update({f"recognizer.{f.name}": getattr(CATEGORY_PRESETS[preset], f.name)
                       for f in dataclasses.fields(RecognizerConfig)})
    for name, value in given.items():
        values[name] = _coerce(name, value, known[name])
    engine = EngineConfig(query=values["query"], keyframe_interval=values["keyframe_interval"],
                          max_latency_frames=values["recognizer.max_latency_frames"])
    recognizer = RecognizerConfig(**{f.name: values[f"recognizer.{f.name}"] for f in dataclasses.fields(RecognizerConfig)})
    lia = LIAConfig(**{f.name: values[f"lia.{f.name}"] for f in dataclasses.fields(LIAConfig)})
    rec_fields = backend_fields("recognizer", rec_backend)
    seg_fields = backend_fields("segmenter", seg_backend)
    return Settings(
        engine=engine,
        recognizer=recognizer,
        lia=lia,
        recognizer_backend=rec_backend,
        recognizer_params={f: values[f"recognizer.{f}"] for f in rec_fields
                           if not (f == "model" and values["recognizer.model"] == "")},
        segmenter_backend=seg_backend,
        segmenter_params={f: values[f"segmenter.{f}"] for f in seg_fields
                          if not (f == "model" and values["segmenter.model"] == "")},
        node={k: values[k] for k in NODE_PARAMS},
        values=values,
    )
