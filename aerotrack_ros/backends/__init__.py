"""Backend registry: names → "module:Class" strings, imported lazily so heavy deps load only when used.

Every backend class names its config dataclass in one class attribute, ``Config``; the class is built
as ``cls(cls.Config(**fields))`` from the ``recognizer.*`` / ``segmenter.*`` parameters, converted by
the same rule as every other parameter (``aerotrack_ros.values.coerce``). Optional class attributes:

- ``threshold_field``: the config field holding the back-end's own score threshold (recognizers); the
  engine's score filter follows it (``aerotrack_ros.params.resolve``);
- ``preset_fields``: config field → column of ``backends.presets.CategoryPreset`` set by
  ``recognizer.preset``;
- ``removed_fields``: former config field → the value now fixed in the code; the parameter table
  (``aerotrack_ros.params``) still accepts them for one release, with a WARN.

The parameter table imports this registry; this package never imports the table.

To add a backend, add one line to ``SEGMENTERS`` or ``RECOGNIZERS``.
"""

from __future__ import annotations

import dataclasses
import importlib
import typing
from typing import Any

from aerotrack_ros.core.protocols import Recognizer, Segmenter
from aerotrack_ros.values import coerce

SEGMENTERS: dict[str, str] = {
    "flow": "aerotrack_ros.backends.flow_segmenter:FlowSegmenter",
    "sam2": "aerotrack_ros.backends.hf_sam2:Sam2Segmenter",
    "sam3": "aerotrack_ros.backends.hf_sam2:Sam3TrackerSegmenter",
    "sam3_video": "aerotrack_ros.backends.hf_sam3_video:Sam3VideoSegmenter",
}

RECOGNIZERS: dict[str, str] = {
    "detections": "aerotrack_ros.backends.detections:DetectionsRecognizer",
    "grounding_dino": "aerotrack_ros.backends.hf_recognizers:GroundingDinoRecognizer",
    "owlv2": "aerotrack_ros.backends.hf_recognizers:Owlv2Recognizer",
    "sam3": "aerotrack_ros.backends.hf_recognizers:Sam3Recognizer",
    "yolo_world": "aerotrack_ros.backends.yolo_world:YoloWorldRecognizer",
}


def config_from_params(cls: type, params: dict[str, Any]) -> Any:
    """Build dataclass ``cls`` from a flat dict; unknown keys and bad values raise ``ValueError`` naming them.

    Values are converted by ``aerotrack_ros.values.coerce`` from each field's declared type.
    """
    if not dataclasses.is_dataclass(cls):
        raise ValueError(f"{cls!r} is not a dataclass")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(params) - set(fields))
    if unknown:
        raise ValueError(f"unknown {cls.__name__} parameter(s) {unknown}; known: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    return cls(**{k: coerce(k, v, hints.get(k)) for k, v in params.items()})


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
    """The config dataclass backend class ``cls`` declares as ``cls.Config`` (``ValueError`` if none)."""
    config = getattr(cls, "Config", None)
    if not (isinstance(config, type) and dataclasses.is_dataclass(config)):
        raise ValueError(f"{cls.__name__} does not declare its config dataclass as the class attribute Config")
    return config


def _make(registry: dict[str, str], name: str, params: dict[str, Any] | None, kind: str) -> Any:
    cls = load_class(registry, name, kind)
    return cls(config_from_params(config_class(cls), dict(params or {})))


def make_segmenter(name: str, params: dict[str, Any] | None = None) -> Segmenter:
    """Segmenter backend ``name`` built from flat ``params`` (its config fields)."""
    return _make(SEGMENTERS, name, params, "segmenter")


def make_recognizer(name: str, params: dict[str, Any] | None = None) -> Recognizer:
    """Recognizer backend ``name`` built from flat ``params`` (its config fields)."""
    return _make(RECOGNIZERS, name, params, "recognizer")
