"""One parameter table for config YAML, ``-p name:=value`` on the CLIs, the node and the Python API.

Names are the ROS parameter names of CONTRACTS.md §2 (dotted; nested YAML is flattened).
Backend-specific names are the fields of the chosen backend's config dataclass, prefixed with
``recognizer.`` or ``segmenter.`` (e.g. ``recognizer.model``, ``segmenter.flow_preset``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from aerotrack_ros.core.engine import EngineConfig
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.core.recognizer import CATEGORY_PRESETS, RecognizerConfig

NODE_NAME = "aerotrack"
MAX_PARAMS_FILE_BYTES = 1 << 20


class Param(NamedTuple):
    """One entry of the parameter table: default, one-line meaning, and the accepted values.

    ``lo``/``hi``: inclusive numeric bounds; ``choices``: accepted strings. The node turns these into
    ROS parameter descriptors (ranges), every CLI checks them.
    """

    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()


_REC = RecognizerConfig()
_BIG = 2**31 - 1
CORE_PARAMS: dict[str, Param] = {
    "query": Param("", "comma-separated phrases, e.g. 'car, red truck, person'"),
    "keyframe_interval": Param(25, "Δ: frames between Recognizer runs (segment length)", 1, 100_000),
    "recognizer.backend": Param("detections", "detections | grounding_dino | owlv2 | sam3 | yolo_world"),
    "recognizer.preset": Param("", "apply the paper's per-category row (person, car, truck, ...); explicit values win"),
    "recognizer.score_threshold": Param(_REC.score_threshold, "confidence filter", 0.0, 1.0),
    "recognizer.nms_iou": Param(_REC.nms_iou, "spatial de-duplication: box NMS IoU", 0.0, 1.0),
    "recognizer.max_detections": Param(_REC.max_detections, "candidates kept by score before the budget", 0, _BIG),
    "recognizer.budget": Param(_REC.budget, "target budget N: prompts handed to the Segmenter", 0, _BIG),
    "recognizer.max_latency_frames": Param(25, "a Recognizer result later than this many frames is discarded",
                                           0, 100_000),
    "recognizer.timeout_s": Param(30.0, "a Recognizer call running longer is abandoned, the keyframe counted "
                                        "as failed (0 = no limit)", 0.0, 86_400.0),
    "recognizer.model": Param("", "local path or hub id of the Recognizer model ('' = the backend's own)"),
    "segmenter.backend": Param("flow", "flow (embedded CPU default) | sam2 | sam3"),
    "segmenter.model": Param("", "local path or hub id of the Segmenter model ('' = the backend's own)"),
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
    f"lia.{f.name}": Param(f.default, _LIA_DOC.get(f.name, "LIA")) for f in dataclasses.fields(LIAConfig)
})

NODE_PARAMS: dict[str, Param] = {
    "image_topic": Param("camera/image_raw", "input images (Image, or CompressedImage on a .../compressed topic); "
                                             "relative names resolve in the node's namespace"),
    "image_transport": Param("auto", "auto (by topic name / recorded type) | raw | compressed",
                             choices=("auto", "raw", "compressed")),
    "query_topic": Param("~/query", "std_msgs/String query input (~ = the node's name)"),
    "image_qos.reliability": Param("best_effort", "best_effort (sensor data) | reliable",
                                   choices=("best_effort", "reliable")),
    "image_qos.depth": Param(5, "image subscription queue depth", 1, 10_000),
    "output_qos.reliability": Param("reliable", "reliability of the published topics",
                                    choices=("best_effort", "reliable")),
    "output_qos.depth": Param(10, "depth of the published topics", 1, 10_000),
    "publish_overlay": Param(True, "publish ~/overlay (rgb8)"),
    "overlay_max_rate": Param(5.0, "overlay rate limit, Hz (0 = every frame)", 0.0, 1000.0),
    "queue_size": Param(8, "frames waiting for processing; beyond it the oldest is dropped (counted)", 1, 10_000),
    "auto_start": Param(True, "configure and activate on start-up"),
    "recognizer.threaded": Param("auto", "auto | true | false: run the Recognizer in a worker thread",
                                 choices=("auto", "true", "false")),
    "diagnostics_period": Param(1.0, "seconds between /diagnostics messages", 0.01, 3600.0),
    "max_image_pixels": Param(4096 * 4096, "images above this many pixels are rejected before decoding (counted)",
                              1, 2**30),
    "no_image_warn_s": Param(5.0, "WARN when no image arrived for this long (0 = never)", 0.0, 86_400.0),
    "stamp_jump_s": Param(1.0, "an image stamp this many seconds older than the previous one starts a new "
                               "stream (looped bag, clock reset); smaller steps back are skipped as out of order",
                          0.001, 1e9),
    "threads": Param(0, "frame path threads: 1 = serial; n > 1 = decode (n - 1 threads), engine and encode/publish "
                        "pipelined, and OpenCV's thread count; 0 = auto (CPU count, at most 4)", 0, 64),
    "hardware_id": Param("", "diagnostics hardware_id ('' = the node's fully qualified name)"),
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


def _key_matches(key: str, fq_name: str) -> bool:
    """A params-file key (node name with ROS wildcards ``*`` / ``**``) against a fully qualified node name,
    as rcl matches them (a key without a leading '/' is taken from the root)."""
    key = "/" + key.strip().lstrip("/")
    pattern = re.escape(key).replace(r"/\*\*", "(?:/[^/]+)*").replace(r"\*", "[^/]+")
    return re.fullmatch(pattern, fq_name) is not None


def load_params_file(path: str | Path, node_name: str = NODE_NAME, fq_name: str | None = None) -> dict[str, Any]:
    """Read a ROS 2 params file (sections keyed by node name, ``/ns/name``, ``/**``) or a plain YAML mapping.

    Only the sections that rcl would apply to the node ``fq_name`` (default ``/<node_name>``) are read,
    in file order (later sections win).
    """
    fq = fq_name or f"/{node_name}"
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"params file {str(p)!r} does not exist")
    if p.stat().st_size > MAX_PARAMS_FILE_BYTES:
        raise ValueError(f"params file {str(p)!r} is over {MAX_PARAMS_FILE_BYTES} bytes")
    try:
        doc = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        reason = " ".join(str(exc).split())
        raise ValueError(f"params file {str(p)!r} is not valid YAML: {reason}") from None
    except UnicodeDecodeError:
        raise ValueError(f"params file {str(p)!r} is not a text file") from None
    if not isinstance(doc, Mapping):
        raise ValueError(f"params file {str(p)!r} must hold a mapping")
    ros_style = any(isinstance(v, Mapping) and "ros__parameters" in v for v in doc.values())
    sections = [v["ros__parameters"] for k, v in doc.items()
                if isinstance(v, Mapping) and "ros__parameters" in v and _key_matches(str(k), fq)]
    if ros_style and not sections:
        raise ValueError(f"params file {str(p)!r} has no section for node {fq!r} (use the key '/**' to "
                         "apply a section to every node name and namespace)")
    out: dict[str, Any] = {}
    for s in sections if ros_style else [doc]:
        if not isinstance(s, Mapping):
            raise ValueError(f"params file {str(p)!r}: ros__parameters must hold a mapping")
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


def resolve_topic(name: str, namespace: str = "/", node_name: str = NODE_NAME) -> str:
    """ROS name resolution of a topic parameter: ``~/x`` → ``<ns>/<node>/x``, ``x`` → ``<ns>/x``, ``/x`` kept
    (replay resolves at the root namespace, as a node started without a namespace)."""
    ns = "/" + namespace.strip("/")
    base = ns.rstrip("/")
    if name.startswith("/"):
        return name
    if name == "~" or name.startswith("~/"):
        return f"{base}/{node_name}{name[1:]}"
    return f"{base}/{name}"


def check_range(name: str, value: Any, param: Param) -> None:
    """``ValueError`` naming ``name`` when ``value`` is outside the entry's bounds or choices."""
    if param.choices and str(value).lower() not in param.choices:
        raise ValueError(f"parameter {name} must be one of {', '.join(param.choices)}, got {value!r}")
    if param.lo is None and param.hi is None or isinstance(value, (bool, str)):
        return
    lo = -math.inf if param.lo is None else param.lo
    hi = math.inf if param.hi is None else param.hi
    if not lo <= value <= hi:
        kind = "an integer" if isinstance(param.default, int) else "a number"
        raise ValueError(f"parameter {name} must be {kind} in [{lo:g}, {hi:g}], got {value!r}")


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
    out = {k: v.default for k, v in {**CORE_PARAMS, **NODE_PARAMS}.items()}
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
    table = {**CORE_PARAMS, **NODE_PARAMS}
    for name, value in given.items():
        values[name] = _coerce(name, value, known[name])
        if name in table:
            check_range(name, values[name], table[name])
    engine = EngineConfig(query=values["query"], keyframe_interval=values["keyframe_interval"],
                          max_latency_frames=values["recognizer.max_latency_frames"],
                          recognizer_timeout_s=values["recognizer.timeout_s"])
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
