"""Backend registry: names → "module:Class" strings, imported lazily so heavy deps load only when used.

Each backend class takes one config dataclass. The class names it via a ``config_cls`` attribute or,
failing that, the type hint of its first ``__init__`` parameter (``config``). To add a backend, add
one line to ``SEGMENTERS`` or ``RECOGNIZERS``.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import typing
from typing import Any

from aerotrack_ros.core.protocols import Recognizer, Segmenter

SEGMENTERS: dict[str, str] = {
    "flow": "aerotrack_ros.backends.flow_segmenter:FlowSegmenter",
    "sam2": "aerotrack_ros.backends.hf_sam2:Sam2Segmenter",
    "sam3": "aerotrack_ros.backends.hf_sam2:Sam3TrackerSegmenter",
}

RECOGNIZERS: dict[str, str] = {
    "detections": "aerotrack_ros.backends.detections:DetectionsRecognizer",
    "grounding_dino": "aerotrack_ros.backends.hf_recognizers:GroundingDinoRecognizer",
    "owlv2": "aerotrack_ros.backends.hf_recognizers:Owlv2Recognizer",
    "sam3": "aerotrack_ros.backends.hf_recognizers:Sam3Recognizer",
    "yolo_world": "aerotrack_ros.backends.yolo_world:YoloWorldRecognizer",
}


def config_from_params(cls: type, params: dict[str, Any]) -> Any:
    """Build dataclass ``cls`` from a flat dict; unknown keys raise ``ValueError`` naming them.

    Values are converted to the field's declared scalar type where that is lossless in intent
    (int → float, "true"/"false" → bool, number strings → numbers), so ROS params and YAML both work.
    """
    if not dataclasses.is_dataclass(cls):
        raise ValueError(f"{cls!r} is not a dataclass")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(params) - set(fields))
    if unknown:
        raise ValueError(f"unknown {cls.__name__} parameter(s) {unknown}; known: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {k: _coerce(k, v, hints.get(k)) for k, v in params.items()}
    return cls(**kwargs)


def _coerce(name: str, value: Any, hint: Any) -> Any:
    if hint is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
            return value.lower() in ("true", "1")
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise ValueError(f"parameter {name!r} must be a bool, got {value!r}")
    if hint in (int, float):
        if isinstance(value, bool):
            raise ValueError(f"parameter {name!r} must be a {hint.__name__}, got {value!r}")
        try:
            out = hint(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name!r} must be a {hint.__name__}, got {value!r}") from None
        if hint is int and isinstance(value, float) and out != value:
            raise ValueError(f"parameter {name!r} must be an int, got {value!r}")
        return out
    if hint is str and not isinstance(value, str):
        raise ValueError(f"parameter {name!r} must be a str, got {value!r}")
    return value


def load_class(registry: dict[str, str], name: str, kind: str) -> type:
    """Import the class registered under ``name`` (ValueError listing the known names)."""
    if name not in registry:
        raise ValueError(f"unknown {kind} {name!r}; known: {sorted(registry)}")
    module_name, _, attr = registry[name].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"{kind} {name!r} is unavailable: cannot import {module_name} ({exc})") from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        raise ValueError(f"{kind} {name!r}: {module_name} has no {attr}") from None


def config_class(cls: type) -> type:
    """The config dataclass a backend class takes (``config_cls`` or its ``__init__`` type hint)."""
    explicit = getattr(cls, "config_cls", None)
    if explicit is not None:
        return explicit
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    if params:
        hint = typing.get_type_hints(cls.__init__).get(params[0].name)
        for candidate in typing.get_args(hint) or (hint,):
            if dataclasses.is_dataclass(candidate):
                return candidate
    raise ValueError(f"{cls.__name__} does not declare a config dataclass")


def _make(registry: dict[str, str], name: str, params: dict[str, Any] | None, kind: str) -> Any:
    cls = load_class(registry, name, kind)
    return cls(config_from_params(config_class(cls), dict(params or {})))


def make_segmenter(name: str, params: dict[str, Any] | None = None) -> Segmenter:
    """Segmenter backend ``name`` built from flat ``params`` (its config fields)."""
    return _make(SEGMENTERS, name, params, "segmenter")


def make_recognizer(name: str, params: dict[str, Any] | None = None) -> Recognizer:
    """Recognizer backend ``name`` built from flat ``params`` (its config fields)."""
    return _make(RECOGNIZERS, name, params, "recognizer")
