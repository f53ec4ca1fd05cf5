"""One parameter table for config YAML, ``-p name:=value`` on the CLIs, the node and the Python API.

Names are the ROS parameter names of docs/interfaces.md (dotted; nested YAML is flattened).
Backend-specific names are the fields of the chosen backend's config dataclass, prefixed with
``recognizer.`` or ``segmenter.`` (e.g. ``recognizer.model``, ``segmenter.flow_preset``).

- ``table.py``: the entries (defaults and rules from the config dataclasses), retired parameters;
- ``files.py``: params files, ``-p`` strings, topic name resolution;
- ``resolve.py``: a flat dict → ``Settings`` (presets, profiles, checks, WARNs);
- ``aerotrack_ros.values.coerce``: the one conversion rule (shared with the back-end registry).
"""

from aerotrack_ros.params.files import (
    MAX_PARAMS_FILE_BYTES,
    NODE_NAME,
    flatten,
    load_params_file,
    parse_overrides,
    resolve_topic,
)
from aerotrack_ros.params.resolve import (
    SCORE,
    Settings,
    backend_class,
    backend_fields,
    known_params,
    param_kinds,
    resolve,
    retired_params,
    unknown_hint,
)
from aerotrack_ros.params.table import (
    CORE_PARAMS,
    LIA_PROFILES,
    NODE_PARAMS,
    RETIRED,
    Param,
    Retired,
    check_range,
    retired_doc,
    retired_warning,
)
from aerotrack_ros.values import coerce

__all__ = [
    "CORE_PARAMS", "LIA_PROFILES", "MAX_PARAMS_FILE_BYTES", "NODE_NAME", "NODE_PARAMS", "RETIRED", "SCORE", "Param",
    "Retired", "Settings", "backend_class", "backend_fields", "check_range", "coerce", "flatten", "known_params",
    "load_params_file", "param_kinds", "parse_overrides", "resolve", "resolve_topic", "retired_doc",
    "retired_params", "retired_warning", "unknown_hint",
]
