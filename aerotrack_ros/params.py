"""One parameter table for config YAML, ``-p name:=value`` on the CLIs, the node and the Python API.

Names are the ROS parameter names of docs/interfaces.md (dotted; nested YAML is flattened).
Backend-specific names are the fields of the chosen backend's config dataclass, prefixed with
``recognizer.`` or ``segmenter.`` (e.g. ``recognizer.model``, ``segmenter.flow_preset``).
"""

from __future__ import annotations

import dataclasses
import difflib
import logging
import math
import re
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from aerotrack_ros.core.engine import EngineConfig
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.core.recognizer import RecognizerConfig
from aerotrack_ros.geo.config import GEO_PARAMS

log = logging.getLogger(__name__)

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
    "recognizer.preset": Param("", "the paper's per-category row (person, car, ...): N, max dets, back-end thresholds"),
    "recognizer.score_threshold": Param(_REC.score_threshold,
                                        "confidence filter (at its default: the back-end's threshold)", 0.0, 1.0),
    "recognizer.nms_iou": Param(_REC.nms_iou, "spatial de-duplication: box NMS IoU", 0.0, 1.0),
    "recognizer.max_detections": Param(_REC.max_detections, "candidates kept by score before the budget", 1, _BIG),
    "recognizer.budget": Param(_REC.budget, "target budget N: prompts handed to the Segmenter", 1, _BIG),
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
# lia.profile: a named default for the beyond-the-paper switches; parameters set explicitly win over it.
# "paper" = the paper's exact LIA (≡ the released code); "uav" = robust camera motion + motion model with the
# paper's gate radius around the prediction (gate_growth 0: a widened gate cost HOTA on UAVDT M0101, docs/lia_study.md).
LIA_PROFILES: dict[str, dict[str, Any]] = {
    "paper": {"lia.camera_motion": False, "lia.motion_model": False},
    "uav": {"lia.camera_motion": True, "lia.motion_model": True, "lia.gate_growth": 0.0},
}
CORE_PARAMS["lia.profile"] = Param("paper", "paper (the paper's exact LIA) | uav (+ robust camera motion and motion "
                                   "model); lia.camera_motion / lia.motion_model set explicitly win",
                                   choices=tuple(LIA_PROFILES))

NODE_PARAMS: dict[str, Param] = {
    "image_topic": Param("camera/image_raw", "input images (Image, or CompressedImage on a .../compressed topic); "
                                             "relative names resolve in the node's namespace"),
    "image_transport": Param("auto", "image_topic is the image_transport base: auto (CompressedImage when the name ends "
                                     "in /compressed or it is advertised / recorded so) | raw | compressed (reads "
                                     "<image_topic>/compressed)",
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
    "overlay_jpeg_quality": Param(80, "JPEG quality of ~/overlay/compressed (1-100)", 1, 100),
    "annotations_simplify_px": Param(0.5, "~/annotations outlines: at most this many px off the exact mask outline "
                                          "(Douglas-Peucker; 0 = exact, larger = fewer points)", 0.0, 100.0),
    "camera_info_topic": Param("camera/camera_info", "sensor_msgs/CameraInfo input, re-published as ~/camera_info "
                                                     "with each processed image's header ('' = none); relative"),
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
    "threads": Param(1, "deprecated, ignored (the frame path is serial); any value but 1 logs a WARN; "
                        "removed in the next release", 0, 64),
    "hardware_id": Param("", "diagnostics hardware_id ('' = the node's fully qualified name)"),
}
NODE_PARAMS.update({k: Param(*v) for k, v in GEO_PARAMS.items()})  # geo.*: aerotrack_ros/geo/config.py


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
    effective: dict[str, str] = field(default_factory=dict)  # thresholds / budgets in force, with their source

    def summary(self) -> str:
        """One line: the back-ends and the effective thresholds, budgets and presets (logged at start-up)."""
        preset = self.values.get("recognizer.preset") or "none"
        parts = ", ".join(f"{k}={v}" for k, v in self.effective.items())
        return (f"recognizer {self.recognizer_backend} + segmenter {self.segmenter_backend}, preset {preset}: "
                f"{parts}")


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
    if p.is_dir():
        raise ValueError(f"params file {str(p)!r} is a directory, not a YAML file")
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
    if ros_style and not sections:  # as rcl: such a file sets nothing for this node (a fleet file's other drones)
        log.warning("params file %r has no section for node %r (the key '/**' applies a section to every node "
                    "name and namespace); nothing set from it", str(p), fq)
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


def coerce(name: str, value: Any, kind: Any) -> Any:
    """Convert ``value`` for a parameter of type ``kind`` (bool, int, float, str; anything else: unchanged).

    One rule for the parameter table, every back-end's config fields, YAML files, ``-p name:=value``, the
    node and the Python API (values normally arrive already YAML-parsed, as ROS 2 parses them):

    - a *string* given to a bool / int / float parameter is read once as a YAML scalar, as ROS 2 launch
      files do with substituted values: ``"true"`` → ``True``, ``"0.5"`` → ``0.5``, ``"3"`` → ``3``
      (and ``"1e-3"`` → ``0.001`` for float parameters, as ROS 2 reads it);
    - bool parameters then take only true / false (an int such as 1 is refused);
    - int parameters take integers and integral floats (``6.0`` → ``6``; ``2.5`` and booleans are refused);
    - float parameters take integers and floats (``1`` → ``1.0``), not booleans;
    - str parameters take strings; a number is written as text and a bool as ``true`` / ``false``.

    Raises ``ValueError`` naming the parameter otherwise.
    """
    if kind not in (bool, int, float, str):
        return value
    if isinstance(value, str) and kind is not str:
        try:
            parsed = yaml.safe_load(value) if value.strip() else value
        except yaml.YAMLError:
            parsed = value
        if isinstance(parsed, (bool, int, float)):
            value = parsed
        elif kind is float:  # YAML 1.1 reads "1e-3" as text; ROS 2 reads it as a double
            try:
                value = float(value)
            except ValueError:
                pass
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"parameter {name} must be true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"parameter {name} must be an integer, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"parameter {name} must be a number, got {value!r}")
        return float(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return str(value)
    if not isinstance(value, str):
        raise ValueError(f"parameter {name} must be a string, got {value!r}")
    return value


def _kind(default: Any) -> type | None:
    return type(default) if isinstance(default, (bool, int, float, str)) else None


def backend_class(kind: str, name: str) -> type:
    """The class of backend ``name`` (kind 'recognizer' / 'segmenter'); ``ValueError`` for an unknown one."""
    from aerotrack_ros.backends import RECOGNIZERS, SEGMENTERS, load_class

    return load_class(RECOGNIZERS if kind == "recognizer" else SEGMENTERS, name, kind)


def backend_fields(kind: str, name: str) -> dict[str, Any]:
    """Field name → default of the config dataclass of backend ``name`` (kind 'recognizer'/'segmenter')."""
    from aerotrack_ros.backends import config_class

    cfg = config_class(backend_class(kind, name))
    return {f.name: (f.default if f.default is not dataclasses.MISSING else f.default_factory())  # type: ignore[misc]
            for f in dataclasses.fields(cfg)}


def _backend_kinds(kind: str, name: str) -> dict[str, Any]:
    from aerotrack_ros.backends import config_class

    return typing.get_type_hints(config_class(backend_class(kind, name)))


def known_params(rec_backend: str = "detections", seg_backend: str = "flow") -> dict[str, Any]:
    """Every accepted name → default, for the chosen backends."""
    out = {k: v.default for k, v in {**CORE_PARAMS, **NODE_PARAMS}.items()}
    for kind, backend in (("recognizer", rec_backend), ("segmenter", seg_backend)):
        for f, d in backend_fields(kind, backend).items():
            out.setdefault(f"{kind}.{f}", d)
    return out


def param_kinds(rec_backend: str = "detections", seg_backend: str = "flow") -> dict[str, type | None]:
    """Every accepted name → the type ``coerce`` converts its values to (back-end fields: their type hints)."""
    out = {k: _kind(v) for k, v in known_params(rec_backend, seg_backend).items()}
    out.update({f"lia.{k}": v for k, v in typing.get_type_hints(LIAConfig).items()})
    for kind, backend in (("recognizer", rec_backend), ("segmenter", seg_backend)):
        for f, hint in _backend_kinds(kind, backend).items():
            if f"{kind}.{f}" not in CORE_PARAMS and f"{kind}.{f}" not in NODE_PARAMS:
                out[f"{kind}.{f}"] = hint
    return out


SCORE = "recognizer.score_threshold"


def _apply_preset(values: dict[str, Any], is_set: Any, kinds: dict[str, Any], rec_cls: type, seg_cls: type,
                  sources: dict[str, str]) -> None:
    """``recognizer.preset``: the row's engine columns and each chosen back-end's own columns."""
    from aerotrack_ros.backends.presets import CATEGORY_PRESETS, DEFAULT_SCORE_COLUMN, ENGINE_FIELDS

    name = values["recognizer.preset"]
    if name not in CATEGORY_PRESETS:
        raise ValueError(f"recognizer.preset {name!r} is not one of {', '.join(CATEGORY_PRESETS)}")
    row = CATEGORY_PRESETS[name]
    targets = {f"recognizer.{f}": getattr(row, col) for f, col in ENGINE_FIELDS.items()}
    targets.update({f"recognizer.{f}": getattr(row, col) for f, col in getattr(rec_cls, "preset_fields", {}).items()})
    targets.update({f"segmenter.{f}": getattr(row, col) for f, col in getattr(seg_cls, "preset_fields", {}).items()})
    threshold = getattr(rec_cls, "threshold_field", None)
    if threshold is None:
        targets[SCORE] = getattr(row, DEFAULT_SCORE_COLUMN)
    elif is_set(SCORE):  # an explicit score_threshold wins over the preset's back-end threshold
        targets.pop(f"recognizer.{threshold}", None)
    for key, value in targets.items():
        if key in values and not is_set(key):
            values[key] = coerce(key, value, kinds.get(key))
            sources[key] = f"preset {name}"


def _follow_engine(values: dict[str, Any], is_set: Any, kinds: dict[str, Any], seg_cls: type,
                   sources: dict[str, str]) -> None:
    """A segmenter field on an engine column (SAM3 video's object cap on the budget N) follows its value."""
    from aerotrack_ros.backends.presets import ENGINE_FIELDS

    for f, col in getattr(seg_cls, "preset_fields", {}).items():
        key, engine_key = f"segmenter.{f}", f"recognizer.{col}"
        if col in ENGINE_FIELDS.values() and key in values and not is_set(key):
            values[key] = coerce(key, values[engine_key], kinds.get(key))
            sources[key] = engine_key


def _one_threshold(values: dict[str, Any], is_set: Any, rec_cls: type, sources: dict[str, str]) -> None:
    """The engine's score filter and the back-end's own threshold become one number (explicit values win)."""
    threshold = getattr(rec_cls, "threshold_field", None)
    if threshold is None:
        return
    key = f"recognizer.{threshold}"
    if not is_set(key) and key not in sources and is_set(SCORE):
        values[key] = float(values[SCORE])
        sources[key] = SCORE
    if not is_set(SCORE):
        values[SCORE] = float(values[key])
        sources[SCORE] = key
    elif values[SCORE] > values[key]:
        log.warning("%s=%s cuts above %s=%s: the back-end's candidates between the two are dropped",
                    SCORE, values[SCORE], key, values[key])


_last_summary: list[str] = [""]


def resolve(params: Mapping[str, Any] | None = None) -> Settings:
    """Validate a flat parameter dict and build the configs (``ValueError`` naming a bad one).

    A parameter counts as *set* when it is given with a value other than its default; ``recognizer.preset``
    fills only parameters that are not set, so a full params file (every name at its default) still takes
    the preset. ``recognizer.score_threshold`` not set follows the Recognizer back-end's own threshold
    (``threshold_field``), and a set ``score_threshold`` becomes that threshold when it is not set itself.
    """
    given = dict(params or {})
    rec_backend = str(given.get("recognizer.backend", CORE_PARAMS["recognizer.backend"][0]))
    seg_backend = str(given.get("segmenter.backend", CORE_PARAMS["segmenter.backend"][0]))
    known = known_params(rec_backend, seg_backend)
    for name in given:
        if name not in known:
            close = difflib.get_close_matches(name, list(known), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise ValueError(f"unknown parameter {name!r}{hint}")
    kinds = param_kinds(rec_backend, seg_backend)
    values = dict(known)
    table = {**CORE_PARAMS, **NODE_PARAMS}
    for name, value in given.items():
        values[name] = coerce(name, value, kinds.get(name))
        if name in table:
            check_range(name, values[name], table[name])

    def is_set(name: str) -> bool:
        return name in given and values[name] != known[name]

    rec_cls, seg_cls = backend_class("recognizer", rec_backend), backend_class("segmenter", seg_backend)
    sources: dict[str, str] = {k: "set" for k in given if is_set(k)}
    if values["recognizer.preset"]:
        _apply_preset(values, is_set, kinds, rec_cls, seg_cls, sources)
    for name, value in LIA_PROFILES[values["lia.profile"]].items():  # the profile fills what is not set
        if not is_set(name):
            values[name] = value
    _one_threshold(values, is_set, rec_cls, sources)
    _follow_engine(values, is_set, kinds, seg_cls, sources)
    engine = EngineConfig(query=values["query"], keyframe_interval=values["keyframe_interval"],
                          max_latency_frames=values["recognizer.max_latency_frames"],
                          recognizer_timeout_s=values["recognizer.timeout_s"])
    recognizer = RecognizerConfig(**{f.name: values[f"recognizer.{f.name}"] for f in dataclasses.fields(RecognizerConfig)})
    lia = LIAConfig(**{f.name: values[f"lia.{f.name}"] for f in dataclasses.fields(LIAConfig)})
    rec_fields = backend_fields("recognizer", rec_backend)
    seg_fields = backend_fields("segmenter", seg_backend)
    settings = Settings(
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
        effective=_effective(values, rec_cls, seg_cls, sources),
    )
    summary = settings.summary()
    if summary != _last_summary[0]:  # resolve runs again on every parameter change; log what changed only
        _last_summary[0] = summary
        log.info("%s", summary)
    return settings


def _effective(values: dict[str, Any], rec_cls: type, seg_cls: type, sources: dict[str, str]) -> dict[str, str]:
    """The thresholds / budgets in force, each with where it came from (set, preset NAME, default, or the
    parameter it follows)."""
    names = ["recognizer.score_threshold", "recognizer.nms_iou", "recognizer.max_detections", "recognizer.budget"]
    for cls, kind in ((rec_cls, "recognizer"), (seg_cls, "segmenter")):
        extra = list(getattr(cls, "preset_fields", {}))
        threshold = getattr(cls, "threshold_field", None)
        if threshold and threshold not in extra:
            extra.insert(0, threshold)
        names += [f"{kind}.{f}" for f in extra]
    return {n: f"{values[n]} ({sources.get(n, 'default')})" for n in names if n in values}
