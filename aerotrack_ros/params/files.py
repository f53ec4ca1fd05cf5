"""Where parameter values come from: ROS 2 params files (YAML), ``-p name:=value`` strings, and the ROS
name resolution of topic parameters."""

from __future__ import annotations

import logging
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

log = logging.getLogger("aerotrack_ros.params")

NODE_NAME = "aerotrack"
MAX_PARAMS_FILE_BYTES = 1 << 20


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
