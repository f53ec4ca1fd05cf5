"""How a parameter value is converted (``coerce``): one rule for the parameter table, every back-end's
config fields, YAML files, ``-p name:=value``, the node and the Python API.

Imported by the parameter table (``aerotrack_ros.params``) and by the back-end registry
(``aerotrack_ros.backends``), which therefore do not import each other both ways.
"""

from __future__ import annotations

from typing import Any

import yaml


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
