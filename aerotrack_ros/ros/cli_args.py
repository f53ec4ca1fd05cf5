"""``aerotrack-node`` command line: ``--help``, and a check of ``--ros-args`` before rclpy sees them.

rclpy reports a missing params file or a ``-p`` without ``:=`` as a traceback from ``rclpy.init``;
here the same mistakes end in one line naming the argument, and unknown parameter names or
out-of-range values are refused before the node starts (the same table as every other CLI).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from aerotrack_ros.params import (
    CORE_PARAMS,
    NODE_NAME,
    NODE_PARAMS,
    RETIRED,
    load_params_file,
    parse_overrides,
    resolve,
    retired_doc,
    unknown_hint,
)

__all__ = ["ArgsError", "RosArgs", "check_params", "is_ros_param", "own_params", "parse_ros_args", "unknown_hint",
           "usage", "wants_help"]

TOPICS_HELP = """\
topics (relative names resolve in the node's namespace; shown at the root namespace):
  in   camera/image_raw         sensor_msgs/Image, or CompressedImage on .../compressed (image_topic;
                                image_transport:=compressed reads camera/image_raw/compressed)
  in   ~/query                  std_msgs/String, comma-separated phrases (query_topic)
  in   detections               vision_msgs/Detection2DArray or aerotrack_msgs/DetectionArray
                                (recognizer.detections_topic, recognizer.backend detections)
  in   (none by default)        vision_msgs/LabelInfo, transient-local: class ids -> names
                                (recognizer.label_info_topic; or recognizer.class_names)
  out  ~/instances              aerotrack_msgs/InstanceArray, one per processed image
  out  ~/label_image            sensor_msgs/Image mono16 (built only while subscribed)
  out  ~/overlay                sensor_msgs/Image rgb8, rate-limited (built only while subscribed)
  out  /diagnostics             diagnostic_msgs/DiagnosticArray
  srv  ~/set_query              aerotrack_msgs/SetQuery
  in   /clock                   rosgraph_msgs/Clock, with use_sim_time:=true (aerotrack-play --clock)
namespaces: -r __ns:=/uav1 puts every relative name above under /uav1; -r from:=to remaps one
"""


@dataclass
class RosArgs:
    """What ``--ros-args`` asks of this node: parameters (from -p and params files), namespace, name."""

    params: dict[str, Any] = field(default_factory=dict)
    namespace: str = "/"
    node_name: str = NODE_NAME


_VALUE_FLAGS = ("-p", "--param", "--params-file", "-r", "--remap", "--log-level", "-e", "--enclave",
                "--log-config-file", "--log-file-name")
_FLAGS = ("--enable-rosout-logs", "--disable-rosout-logs", "--enable-stdout-logs", "--disable-stdout-logs",
          "--enable-external-lib-logs", "--disable-external-lib-logs")


# Parameters every rclpy node declares itself (or on demand): accepted on the command line, in params
# files and at run time, and left to rclpy (``use_sim_time`` switches the node's clock to /clock).
ROS_PARAMS = ("use_sim_time", "start_type_description_service")
ROS_PARAM_PREFIXES = ("qos_overrides.",)


def is_ros_param(name: str) -> bool:
    return name in ROS_PARAMS or name.startswith(ROS_PARAM_PREFIXES)


def own_params(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` without the standard ROS ones (those are not in the pipeline's table)."""
    return {k: v for k, v in params.items() if not is_ros_param(k)}


class ArgsError(ValueError):
    """A bad command line (one line, names the argument)."""


def usage(doc: str) -> str:
    lines = [doc.strip(), "", "parameters (name, default: meaning):"]
    for name, p in {**CORE_PARAMS, **NODE_PARAMS}.items():
        note = f" ({retired_doc(RETIRED[name])})" if name in RETIRED else ""
        lines.append(f"  {name} = {p.default!r}: {p.doc}{note}")
    lines += [f"  {name} = {r.default!r}: {retired_doc(r)}" for name, r in RETIRED.items() if r.removed]
    lines += ["  recognizer.<field>, segmenter.<field>: the chosen back-end's own fields",
              "  use_sim_time = False: (standard ROS parameter) the node's clock follows /clock", "", TOPICS_HELP]
    return "\n".join(lines)


def wants_help(argv: list[str]) -> bool:
    """``-h``/``--help`` outside the ``--ros-args`` blocks."""
    return any(a in ("-h", "--help") for a in _user_args(argv))


def _user_args(argv: list[str]) -> list[str]:
    out, inside = [], False
    for a in argv:
        if a == "--ros-args":
            inside = True
        elif a == "--" and inside:
            inside = False
        elif not inside:
            out.append(a)
    return out


def parse_ros_args(argv: list[str]) -> RosArgs:
    """Collect ``-p``/``--param`` values, ``--params-file`` contents and ``-r __ns:=``/``__node:=`` remaps.

    ``ArgsError`` (one line) for a missing value, a ``-p`` without ``:=``, an unreadable params file,
    or an argument this node does not take.
    """
    out = RosArgs()
    files: list[str] = []
    overrides: list[str] = []
    extra = _user_args(argv)
    if extra:
        raise ArgsError(f"unexpected argument {extra[0]!r}; parameters go after --ros-args as -p name:=value "
                        "(see aerotrack-node --help)")
    i, inside = 0, False
    while i < len(argv):
        a = argv[i]
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a in _VALUE_FLAGS:
            if i + 1 >= len(argv) or argv[i + 1].startswith("--"):
                raise ArgsError(f"{a} needs a value" + (" (name:=value)" if a in ("-p", "--param") else ""))
            value = argv[i + 1]
            if a in ("-p", "--param"):
                name, sep, _ = value.partition(":=")
                if not sep or not name:
                    raise ArgsError(f"parameter {value!r} must look like name:=value")
                if name.count(":") == 1 and not name.startswith(":"):  # node:name:=value, for another node
                    node, _, bare = name.partition(":")
                    if node != out.node_name:
                        i += 2
                        continue
                    value = bare + value[len(name):]
                _check_yaml(value)
                overrides.append(value)
            elif a == "--params-file":
                files.append(value)
            elif a in ("-r", "--remap"):
                src, sep, dst = value.partition(":=")
                if not sep:
                    raise ArgsError(f"remap {value!r} must look like from:=to")
                if src == "__ns":
                    out.namespace = dst if dst.startswith("/") else "/" + dst
                elif src == "__node" or src == "__name":
                    out.node_name = dst
            i += 2
            continue
        elif inside and a not in _FLAGS:
            raise ArgsError(f"unknown ROS argument {a!r} (see aerotrack-node --help)")
        i += 1
    fq = (out.namespace.rstrip("/") + "/" + out.node_name) if out.namespace != "/" else "/" + out.node_name
    for f in files:
        out.params.update(load_params_file(f, node_name=out.node_name, fq_name=fq))
    try:
        out.params.update(parse_overrides(overrides))
    except ValueError as exc:
        raise ArgsError(str(exc)) from None
    return out


def _check_yaml(item: str) -> None:
    """rcl parses a ``-p`` value as YAML and fails with a traceback otherwise: refuse it here, in one line."""
    import yaml

    name, _, raw = item.partition(":=")
    try:
        yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ArgsError(f"parameter {name}: value {raw!r} is not valid YAML, as ROS needs for -p; "
                        f"quote it: -p '{name}:=\"{raw}\"'") from None


def check_params(params: dict[str, Any]) -> None:
    """Refuse unknown names (with a suggestion) and bad values, as every CLI does (one line).

    The standard ROS parameters (``use_sim_time``, ...) are accepted; a non-boolean ``use_sim_time``
    is refused here rather than by rclpy's traceback.
    """
    if "use_sim_time" in params and not isinstance(params["use_sim_time"], bool):
        raise ArgsError(f"parameter use_sim_time must be true or false, got {params['use_sim_time']!r}")
    try:
        resolve(own_params(params))
    except ValueError as exc:
        raise ArgsError(str(exc)) from None
