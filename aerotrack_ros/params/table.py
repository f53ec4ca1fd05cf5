"""The parameter table: every name with its default, one-line meaning and accepted values.

Entries backed by a config dataclass (``EngineConfig``, ``RecognizerConfig``, ``LIAConfig``, the frame
path's ``FrameOptions``) are built from its fields: the dataclass holds the default and the rule
(``aerotrack_ros.core.fields``); this file adds only the meaning. ``RETIRED``: parameters on their way
out (one mechanism for the node, the CLIs' ``-p``, YAML files and the Python API).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

from aerotrack_ros.core.engine import EngineConfig
from aerotrack_ros.core.fields import Rule, check_value, rule_of
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.core.recognizer import RecognizerConfig
from aerotrack_ros.frame_options import FrameOptions
from aerotrack_ros.geo.config import GEO_PARAMS


class Param(NamedTuple):
    """One entry of the parameter table: default, one-line meaning, and the accepted values.

    ``lo``/``hi``: numeric bounds (inclusive; ``lo`` exclusive when ``lo_open``); ``choices``: accepted
    strings (any case when ``nocase``). The node turns these into ROS parameter descriptors (ranges),
    every CLI checks them (``check_range``).
    """

    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    lo_open: bool = False
    nocase: bool = False

    @property
    def rule(self) -> Rule:
        return Rule(self.lo, self.hi, self.choices, self.lo_open, self.nocase)


def default_of(f: dataclasses.Field) -> Any:
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]


def param_name(f: dataclasses.Field, prefix: str) -> str:
    """The parameter of dataclass field ``f``: its rule's ``name``, else ``prefix`` + the field name."""
    r = rule_of(f)
    return r.name if r is not None and r.name else prefix + f.name


def from_dataclass(cls: type, prefix: str, docs: dict[str, str]) -> dict[str, Param]:
    """The table entries of dataclass ``cls``: parameter name → the field's default and rule, with the
    meaning from ``docs`` (keyed by field name)."""
    out: dict[str, Param] = {}
    for f in dataclasses.fields(cls):
        r = rule_of(f) or Rule()
        doc = docs.get(f.name) or f"{cls.__name__}.{f.name}"
        out[param_name(f, prefix)] = Param(default_of(f), doc, r.lo, r.hi, r.choices, r.lo_open, r.nocase)
    return out


def build(cls: type, prefix: str, values: dict[str, Any]) -> Any:
    """Dataclass ``cls`` from the resolved parameter values (its ``__post_init__`` checks them)."""
    return cls(**{f.name: values[param_name(f, prefix)] for f in dataclasses.fields(cls)})


def check_range(name: str, value: Any, param: Param) -> None:
    """``ValueError`` naming ``name`` when ``value`` is outside the entry's bounds or choices (the same
    check and message as the dataclasses' ``__post_init__``)."""
    kind = type(param.default) if isinstance(param.default, (bool, int, float, str)) else None
    check_value(name, value, param.rule, kind)


_ENGINE_DOC = {
    "query": "comma-separated phrases, e.g. 'car, red truck, person'",
    "keyframe_interval": "Δ: frames between Recognizer runs (segment length)",
    "max_latency_frames": "a Recognizer result later than this many frames is discarded",
    "recognizer_timeout_s": "a Recognizer call running longer is abandoned, the keyframe counted as failed "
                            "(0 = no limit)",
}
_RECOGNIZER_DOC = {
    "score_threshold": "confidence filter (at its default: the back-end's threshold)",
    "nms_iou": "spatial de-duplication: box NMS IoU",
    "max_detections": "candidates kept by score before the budget",
    "budget": "target budget N: prompts handed to the Segmenter",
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
_FRAME_DOC = {
    "max_image_pixels": "images above this many pixels are rejected before decoding (counted)",
    "publish_overlay": "publish ~/overlay (rgb8)",
    "overlay_max_rate": "overlay rate limit, Hz (0 = every frame)",
    "stamp_jump_s": "an image stamp this many seconds older than the previous one starts a new stream (looped "
                    "bag, clock reset); smaller steps back are skipped as out of order",
    "overlay_jpeg_quality": "JPEG quality of ~/overlay/compressed (1-100)",
    "annotations_simplify_px": "~/annotations outlines: at most this many px off the exact mask outline "
                               "(Douglas-Peucker; 0 = exact, larger = fewer points)",
}

_ENGINE = from_dataclass(EngineConfig, "", _ENGINE_DOC)
CORE_PARAMS: dict[str, Param] = {
    "query": _ENGINE["query"],
    "keyframe_interval": _ENGINE["keyframe_interval"],
    "recognizer.backend": Param("detections", "detections | grounding_dino | owlv2 | sam3 | yolo_world"),
    "recognizer.preset": Param("", "the paper's per-category row (person, car, ...): N, max dets, back-end thresholds"),
    **from_dataclass(RecognizerConfig, "recognizer.", _RECOGNIZER_DOC),
    "recognizer.max_latency_frames": _ENGINE["recognizer.max_latency_frames"],
    "recognizer.timeout_s": _ENGINE["recognizer.timeout_s"],
    "recognizer.model": Param("", "local path or hub id of the Recognizer model ('' = the backend's own)"),
    "segmenter.backend": Param("flow", "flow (embedded CPU default) | sam2 | sam3"),
    "segmenter.model": Param("", "local path or hub id of the Segmenter model ('' = the backend's own)"),
    **from_dataclass(LIAConfig, "lia.", _LIA_DOC),
}
# lia.profile: a named default for the beyond-the-paper switches; parameters set to other than the table's default win
# over it (a value equal to the default counts as unset: config/aerotrack.yaml lists every parameter at its default).
# "paper" = the paper's exact LIA (≡ the released code); "uav" = robust camera motion + motion model with the
# paper's gate radius around the prediction (gate_growth 0: a widened gate cost HOTA on UAVDT M0101, docs/lia_study.md).
LIA_PROFILES: dict[str, dict[str, Any]] = {
    "paper": {"lia.camera_motion": False, "lia.motion_model": False},
    "uav": {"lia.camera_motion": True, "lia.motion_model": True, "lia.gate_growth": 0.0},
}
CORE_PARAMS["lia.profile"] = Param("paper", "paper (the paper's exact LIA) | uav (+ robust camera motion and motion "
                                   "model); lia.camera_motion / lia.motion_model set to true win (uav without one "
                                   "of them: lia.profile paper with the other set to true)",
                                   choices=tuple(LIA_PROFILES))

_RELIABILITY = ("best_effort", "reliable")
_FRAME = from_dataclass(FrameOptions, "", _FRAME_DOC)
NODE_PARAMS: dict[str, Param] = {
    "image_topic": Param("camera/image_raw", "input images (Image, or CompressedImage on a .../compressed topic); "
                                             "relative names resolve in the node's namespace"),
    "image_transport": Param("auto", "image_topic is the image_transport base: auto (CompressedImage when the name ends "
                                     "in /compressed or it is advertised / recorded so) | raw | compressed (reads "
                                     "<image_topic>/compressed)",
                             choices=("auto", "raw", "compressed"), nocase=True),
    "query_topic": Param("~/query", "std_msgs/String query input (~ = the node's name)"),
    "image_qos.reliability": Param("best_effort", "best_effort (sensor data) | reliable", choices=_RELIABILITY,
                                   nocase=True),
    "image_qos.depth": Param(5, "image subscription queue depth", 1, 10_000),
    "output_qos.reliability": Param("reliable", "reliability of the published topics", choices=_RELIABILITY,
                                    nocase=True),
    "output_qos.depth": Param(10, "depth of the published topics", 1, 10_000),
    "publish_overlay": _FRAME["publish_overlay"],
    "overlay_max_rate": _FRAME["overlay_max_rate"],
    "overlay_jpeg_quality": _FRAME["overlay_jpeg_quality"],
    "annotations_simplify_px": _FRAME["annotations_simplify_px"],
    "camera_info_topic": Param("camera/camera_info", "sensor_msgs/CameraInfo input, re-published as ~/camera_info "
                                                     "with each processed image's header ('' = none); relative"),
    "queue_size": Param(8, "frames waiting for processing; beyond it the oldest is dropped (counted)", 1, 10_000),
    "auto_start": Param(True, "configure and activate on start-up"),
    "recognizer.threaded": Param("auto", "auto | true | false: run the Recognizer in a worker thread",
                                 choices=("auto", "true", "false"), nocase=True),
    "diagnostics_period": Param(1.0, "seconds between /diagnostics messages", 0.01, 3600.0),
    "max_image_pixels": _FRAME["max_image_pixels"],
    "no_image_warn_s": Param(5.0, "WARN when no image arrived for this long (0 = never)", 0.0, 86_400.0),
    "stamp_jump_s": _FRAME["stamp_jump_s"],
    "hardware_id": Param("", "diagnostics hardware_id ('' = the node's fully qualified name)"),
}
NODE_PARAMS.update({k: Param(*v) for k, v in GEO_PARAMS.items()})  # geo.*: aerotrack_ros/geo/config.py


class Retired(NamedTuple):
    """A parameter on its way out, accepted for one release. ``instead``: what to use, or what happens now
    (the WARN and the descriptor say it); ``example``: the WARN's example (``{image_topic}``: the resolved
    image topic); ``removed``: the value is ignored, ``default`` is its former default (a deprecated
    parameter keeps its table entry, which still applies). A value other than the default logs one WARN."""

    instead: str
    example: str = ""
    removed: bool = False
    default: Any = None


def _qos(what: str, side: str, policy: str) -> Retired:
    example = f"-p qos_overrides.{{image_topic}}.{side}.{policy}:=..." if what == "image" else ""
    return Retired(f"use qos_overrides.<{what} topic>.{side}.{policy} instead (rclpy's standard per-topic QoS; "
                   "the topic's fully qualified name)", example)


RETIRED: dict[str, Retired] = {
    "image_qos.reliability": _qos("image", "subscription", "reliability"),
    "image_qos.depth": _qos("image", "subscription", "depth"),
    "output_qos.reliability": _qos("output", "publisher", "reliability"),
    "output_qos.depth": _qos("output", "publisher", "depth"),
    "threads": Retired("the frame path is serial (threads did not pay on 2 cores: GIL-bound)", removed=True,
                       default=1),
}


def retired_for(seg_cls: type | None = None, rec_cls: type | None = None) -> dict[str, Retired]:
    """``RETIRED`` plus the chosen back-ends' ``removed_fields`` (former config fields, now fixed)."""
    out = dict(RETIRED)
    for kind, cls in (("recognizer", rec_cls), ("segmenter", seg_cls)):
        for f, value in getattr(cls, "removed_fields", {}).items():
            out[f"{kind}.{f}"] = Retired(f"fixed at {value!r} in the {getattr(cls, '__name__', kind)}",
                                         removed=True, default=value)
    return out


def retired_warning(name: str, value: Any, entry: Retired, image_topic: str = "/camera/image_raw") -> str:
    """The one WARN text of a retired parameter set to ``value`` (``image_topic``: the resolved image topic
    the QoS examples name)."""
    if entry.removed:
        return (f"parameter {name}:={value!r} was removed and is ignored (still accepted for one release, then "
                f"refused): {entry.instead}; delete it from your parameters")
    example = f", e.g. {entry.example.format(image_topic=image_topic)}" if entry.example else ""
    return f"parameter {name} is deprecated (accepted for one release): {entry.instead}{example}"


def retired_doc(entry: Retired) -> str:
    """The note a retired parameter's description carries (node descriptors, ``--help``)."""
    return f"removed, ignored: {entry.instead}" if entry.removed else f"deprecated: {entry.instead}"
