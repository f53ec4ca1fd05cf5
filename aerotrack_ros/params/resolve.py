"""Resolution of a flat parameter dict into the configs a pipeline needs (``resolve``): known names for
the chosen back-ends, conversion, range checks, ``recognizer.preset``, ``lia.profile``, one score
threshold, and the WARNs of retired parameters."""

from __future__ import annotations

import dataclasses
import difflib
import logging
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from aerotrack_ros.backends import RECOGNIZERS, SEGMENTERS, config_class, load_class
from aerotrack_ros.backends.presets import CATEGORY_PRESETS, DEFAULT_SCORE_COLUMN, ENGINE_FIELDS
from aerotrack_ros.core.engine import EngineConfig
from aerotrack_ros.core.fields import Rule, check_value, rule_of
from aerotrack_ros.core.fields import kinds as field_kinds
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.core.recognizer import RecognizerConfig
from aerotrack_ros.params.files import resolve_topic
from aerotrack_ros.params.table import (
    CORE_PARAMS,
    LIA_PROFILES,
    NODE_PARAMS,
    Retired,
    build,
    check_range,
    default_of,
    retired_for,
    retired_warning,
)
from aerotrack_ros.values import coerce

log = logging.getLogger("aerotrack_ros.params")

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
    warnings: list[str] = field(default_factory=list)  # retired parameters set (their WARN texts)

    def summary(self) -> str:
        """One line: the back-ends and the effective thresholds, budgets and presets (logged at start-up)."""
        preset = self.values.get("recognizer.preset") or "none"
        parts = ", ".join(f"{k}={v}" for k, v in self.effective.items())
        return (f"recognizer {self.recognizer_backend} + segmenter {self.segmenter_backend}, preset {preset}: "
                f"{parts}")


def backend_class(kind: str, name: str) -> type:
    """The class of backend ``name`` (kind 'recognizer' / 'segmenter'); ``ValueError`` for an unknown one."""
    return load_class(RECOGNIZERS if kind == "recognizer" else SEGMENTERS, name, kind)


def backend_fields(kind: str, name: str) -> dict[str, Any]:
    """Field name → default of the config dataclass of backend ``name`` (kind 'recognizer'/'segmenter')."""
    return {f.name: default_of(f) for f in dataclasses.fields(config_class(backend_class(kind, name)))}


def _backend_kinds(kind: str, name: str) -> dict[str, Any]:
    return typing.get_type_hints(config_class(backend_class(kind, name)))


def backend_rules(rec_backend: str = "detections", seg_backend: str = "flow") -> dict[str, tuple[Rule, Any]]:
    """``recognizer.<field>`` / ``segmenter.<field>`` → (its rule, its type) for the chosen back-ends."""
    out: dict[str, tuple[Rule, Any]] = {}
    for kind, backend in (("recognizer", rec_backend), ("segmenter", seg_backend)):
        cfg = config_class(backend_class(kind, backend))
        hints = field_kinds(cfg)
        for f in dataclasses.fields(cfg):
            r = rule_of(f)
            if r is not None:
                out[r.name or f"{kind}.{f.name}"] = (r, hints.get(f.name))
    return out


def retired_params(rec_backend: str = "detections", seg_backend: str = "flow") -> dict[str, Retired]:
    """The retired parameters for the chosen back-ends (``RETIRED`` and their ``removed_fields``)."""
    return retired_for(backend_class("segmenter", seg_backend), backend_class("recognizer", rec_backend))


def known_params(rec_backend: str = "detections", seg_backend: str = "flow") -> dict[str, Any]:
    """Every accepted name → default, for the chosen backends (removed parameters too, for one release)."""
    out = {k: v.default for k, v in {**CORE_PARAMS, **NODE_PARAMS}.items()}
    for kind, backend in (("recognizer", rec_backend), ("segmenter", seg_backend)):
        for f, d in backend_fields(kind, backend).items():
            out.setdefault(f"{kind}.{f}", d)
    for name, entry in retired_params(rec_backend, seg_backend).items():
        if entry.removed:
            out.setdefault(name, entry.default)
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


def unknown_hint(name: str, known: list[str]) -> str:
    """``; did you mean a, b?`` with the known names closest to ``name`` ('' when none is close)."""
    close = difflib.get_close_matches(name, known, n=3)
    return f"; did you mean {', '.join(close)}?" if close else ""


def _kind(default: Any) -> type | None:
    return type(default) if isinstance(default, (bool, int, float, str)) else None


SCORE = "recognizer.score_threshold"


def _apply_preset(values: dict[str, Any], is_set: Any, kinds: dict[str, Any], rec_cls: type, seg_cls: type,
                  sources: dict[str, str]) -> None:
    """``recognizer.preset``: the row's engine columns and each chosen back-end's own columns."""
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
_warned: set[str] = set()


def _retired_warnings(given: Mapping[str, Any], values: dict[str, Any], known: dict[str, Any],
                      retired: dict[str, Retired]) -> list[str]:
    """One WARN text per retired parameter given with a value other than its default."""
    image_topic = resolve_topic(str(values["image_topic"]))  # at the root namespace, as replay resolves
    return [retired_warning(n, values[n], retired[n], image_topic) for n in sorted(given)
            if n in retired and values[n] != known[n]]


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
            raise ValueError(f"unknown parameter {name!r}{unknown_hint(name, list(known))}")
    kinds = param_kinds(rec_backend, seg_backend)
    values = dict(known)
    table = {**CORE_PARAMS, **NODE_PARAMS}
    rules = backend_rules(rec_backend, seg_backend)
    for name, value in given.items():
        values[name] = coerce(name, value, kinds.get(name))
        if name in table:
            check_range(name, values[name], table[name])
        elif name in rules:  # a back-end's field, by its config's rule (before it is followed anywhere)
            check_value(name, values[name], *rules[name])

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
    warnings = _retired_warnings(given, values, known, retired_params(rec_backend, seg_backend))
    engine = build(EngineConfig, "", values)
    recognizer = build(RecognizerConfig, "recognizer.", values)
    lia = build(LIAConfig, "lia.", values)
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
        warnings=warnings,
    )
    for text in warnings:
        if text not in _warned:  # once per process: resolve runs again on every parameter change
            _warned.add(text)
            log.warning("%s", text)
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
