"""Declarative rules of the config dataclasses' fields: type, bounds and choices, written once per field.

A field declared with :func:`spec` carries a :class:`Rule` in its metadata. The dataclass's
``__post_init__`` calls :func:`check_fields` (Python API users get checked values), and the parameter
table (``aerotrack_ros.params``) reads the same rules for its ranges, the CLIs' checks and the node's
ROS parameter descriptors. One message for a bad value wherever it is given, e.g.
``parameter keyframe_interval must be an integer in [1, 100000], got 0``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from dataclasses import dataclass
from typing import Any

RULE = "aerotrack_rule"


@dataclass(frozen=True)
class Rule:
    """``lo`` / ``hi``: bounds (inclusive, ``lo`` exclusive when ``lo_open``); ``choices``: accepted strings
    (compared lower-cased when ``nocase``); ``name``: the parameter name when it is not prefix + field name;
    ``finite``: refuse inf / nan for float fields without bounds."""

    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    lo_open: bool = False
    nocase: bool = False
    name: str = ""
    finite: bool = True


def spec(default: Any = dataclasses.MISSING, *, lo: float | None = None, hi: float | None = None,
         choices: tuple[str, ...] = (), lo_open: bool = False, nocase: bool = False, name: str = "",
         finite: bool = True, default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its rule (``dataclasses.field`` plus the metadata the checks read)."""
    rule = Rule(lo, hi, tuple(choices), lo_open, nocase, name, finite)
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata={RULE: rule})
    return dataclasses.field(default=default, metadata={RULE: rule})


def rule_of(f: dataclasses.Field) -> Rule | None:
    return f.metadata.get(RULE)


@functools.cache
def kinds(cls: type) -> dict[str, Any]:
    """Field name → its type (``int``, ``float``, ``bool``, ``str`` or a generic such as ``list[str]``)."""
    return typing.get_type_hints(cls)


def describe(rule: Rule, kind: Any) -> str:
    """What the rule accepts, e.g. ``an integer in [1, 100000]``, ``a number > 0``, ``one of a, b``."""
    if rule.choices:
        return "one of " + ", ".join(rule.choices)
    what = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(kind, "a value")
    lo, hi = rule.lo, rule.hi
    if lo is not None and hi is not None:
        return f"{what} in {'(' if rule.lo_open else '['}{lo:g}, {hi:g}]"
    if lo is not None:
        return f"{what} {'>' if rule.lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{what} <= {hi:g}"
    return f"a finite {what[2:]}" if kind is float and rule.finite else what


def _type_ok(value: Any, kind: Any) -> bool:
    if kind is bool:
        return isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is str:
        return isinstance(value, str)
    return True


def check_value(name: str, value: Any, rule: Rule, kind: Any) -> None:
    """``ValueError`` naming parameter ``name`` when ``value`` has the wrong type or breaks the rule."""
    ok = _type_ok(value, kind)
    if ok and rule.choices:
        ok = (str(value).lower() if rule.nocase else value) in rule.choices
    elif ok and kind in (int, float):
        lo = -math.inf if rule.lo is None else rule.lo
        hi = math.inf if rule.hi is None else rule.hi
        ok = (lo < value if rule.lo_open else lo <= value) and value <= hi
        if ok and kind is float and rule.finite:
            ok = math.isfinite(value)
    if not ok:
        raise ValueError(f"parameter {name} must be {describe(rule, kind)}, got {value!r}")


def check_fields(obj: Any, prefix: str = "") -> None:
    """Check every field of dataclass instance ``obj`` that carries a rule (parameter ``prefix`` + name)."""
    hints = kinds(type(obj))
    for f in dataclasses.fields(obj):
        rule = rule_of(f)
        if rule is not None:
            check_value(rule.name or prefix + f.name, getattr(obj, f.name), rule, hints.get(f.name))
