"""launch/aerotrack.launch.py, checked without launch / launch_ros (not installable from pip).

A stub ``launch`` / ``launch_ros`` package is put into ``sys.modules`` for each test: it records the
actions and substitutions the file builds. The test then does what ``ros2 launch`` and launch_ros
would do with them — argument defaults filled in, the OpaqueFunction run, the LifecycleNode's
parameter dict written as launch_ros writes it (a params file keyed by the fully qualified node
name, values read as YAML), ``-r __ns:= / __node:=`` — and hands the resulting ``--ros-args`` to the
node's own command-line parser (``parse_ros_args``) and, once, to a real ``aerotrack-node`` process.
What is not covered here: launch_ros itself (process start-up, lifecycle events), which needs a ROS
install with launch_ros (docs/node.md, "Launch file").
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml
from test_ros_common import Client, domain_env, spawn, stop, wait_until

from aerotrack_ros.params import known_params
from aerotrack_ros.ros.cli_args import check_params, is_ros_param, parse_ros_args
from aerotrack_ros.ros.msgtypes import vision_msgs_installed

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / "launch" / "aerotrack.launch.py"


class Recorder:
    """Every stub object built by the launch file, by class name."""

    def __init__(self) -> None:
        self.built: dict[str, list[Any]] = {}

    def cls(self, name: str) -> type:
        rec = self

        class Stub:
            def __init__(self, *args: Any, **kwargs: Any) -> None:
                self.args, self.kwargs = args, kwargs
                rec.built.setdefault(name, []).append(self)

        Stub.__name__ = name
        return Stub


class Context:
    """What launch hands an OpaqueFunction: the launch configurations (argument values)."""

    def __init__(self, values: dict[str, str]) -> None:
        self.launch_configurations = values


def install_stubs(monkeypatch: pytest.MonkeyPatch) -> Recorder:
    rec = Recorder()

    class LaunchConfiguration:
        def __init__(self, name: str) -> None:
            self.name = name
            rec.built.setdefault("LaunchConfiguration", []).append(self)

        def perform(self, context: Context) -> str:
            return context.launch_configurations[self.name]

    launch = types.ModuleType("launch")
    launch.LaunchDescription = rec.cls("LaunchDescription")  # type: ignore[attr-defined]
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = rec.cls("DeclareLaunchArgument")  # type: ignore[attr-defined]
    actions.OpaqueFunction = rec.cls("OpaqueFunction")  # type: ignore[attr-defined]
    subs = types.ModuleType("launch.substitutions")
    subs.LaunchConfiguration = LaunchConfiguration  # type: ignore[attr-defined]
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.LifecycleNode = rec.cls("LifecycleNode")  # type: ignore[attr-defined]
    for name, mod in {"launch": launch, "launch.actions": actions, "launch.substitutions": subs,
                      "launch_ros": launch_ros, "launch_ros.actions": ros_actions}.items():
        monkeypatch.setitem(sys.modules, name, mod)
    return rec


def load_launch(monkeypatch: pytest.MonkeyPatch) -> tuple[Any, Recorder]:
    rec = install_stubs(monkeypatch)
    spec = importlib.util.spec_from_file_location("aerotrack_launch_under_test", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod, rec


def ros2_launch(monkeypatch: pytest.MonkeyPatch, **given: str) -> tuple[Any, Recorder]:
    """``ros2 launch aerotrack_ros aerotrack.launch.py k:=v ...``: → (the LifecycleNode stub, recorder)."""
    mod, rec = load_launch(monkeypatch)
    mod.generate_launch_description()
    declared = {a.args[0]: a.kwargs["default_value"] for a in rec.built["DeclareLaunchArgument"]}
    unknown = set(given) - set(declared)
    assert not unknown, f"not declared by the launch file: {unknown}"
    (opaque,) = rec.built["OpaqueFunction"]
    actions = opaque.kwargs["function"](Context({**declared, **given}))
    (node,) = actions
    return node, rec


def node_command_line(node: Any, tmp_path: Path) -> list[str]:
    """The ``--ros-args`` launch_ros gives the node (Node._perform_substitutions in launch_ros 0.26)."""
    kw = node.kwargs
    ns = "/" + str(kw["namespace"]).strip("/") if str(kw["namespace"]).strip("/") else ""
    fq = f"{ns}/{kw['name']}"
    out = ["--ros-args", "-r", f"__node:={kw['name']}"] + (["-r", f"__ns:={ns}"] if ns else [])
    for i, p in enumerate(kw["parameters"]):
        if isinstance(p, dict):  # launch_ros: a temporary params file keyed by the node's full name
            f = tmp_path / f"launch_params_{i}.yaml"
            f.write_text(yaml.dump({fq: {"ros__parameters": {k: yaml.safe_load(v) for k, v in p.items()}}}))
            p = str(f)
        out += ["--params-file", str(p)]
    for frm, to in kw.get("remappings") or []:
        out += ["-r", f"{frm}:={to}"]
    return out + list(kw.get("ros_arguments") or [])


def test_the_file_declares_a_lifecycle_node_with_known_parameters(monkeypatch: pytest.MonkeyPatch) -> None:
    mod, rec = load_launch(monkeypatch)
    mod.generate_launch_description()
    declared = {a.args[0] for a in rec.built["DeclareLaunchArgument"]}
    assert {"params_file", "namespace", "use_sim_time", "managed", "query", "image_topic"} <= declared
    known = known_params("detections", "flow")
    for arg, (param, _doc) in mod.OVERRIDES.items():
        assert param in known or is_ros_param(param), (arg, param)
    node, _ = ros2_launch(monkeypatch)
    assert type(node).__name__ == "LifecycleNode"
    assert node.kwargs["package"] == "aerotrack_ros" and node.kwargs["name"] == "aerotrack"
    assert "aerotrack-node = aerotrack_ros.ros.node:main" in (ROOT / "setup.cfg").read_text()
    assert node.kwargs["executable"] == "aerotrack-node"
    assert Path(node.kwargs["parameters"][0]) == ROOT / "config" / "aerotrack.yaml"  # source checkout default


def test_arguments_override_the_params_file_only_when_given(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    f = tmp_path / "mine.yaml"
    f.write_text("/**:\n  ros__parameters:\n    image_topic: front/image\n    query: person\n    keyframe_interval: 9\n")
    node, _ = ros2_launch(monkeypatch, params_file=str(f))
    assert node.kwargs["parameters"] == [str(f)]  # nothing given: no override at all
    got = parse_ros_args(node_command_line(node, tmp_path)).params
    assert (got["image_topic"], got["query"], got["keyframe_interval"]) == ("front/image", "person", 9)
    assert "auto_start" not in got and "use_sim_time" not in got

    node, _ = ros2_launch(monkeypatch, params_file=str(f), query="car, truck", keyframe_interval="4")
    got = parse_ros_args(node_command_line(node, tmp_path)).params
    assert (got["query"], got["keyframe_interval"], got["image_topic"]) == ("car, truck", 4, "front/image")
    check_params(got)


def test_namespace_sim_time_and_managed(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    f = tmp_path / "fleet.yaml"
    f.write_text("/**:\n  ros__parameters:\n    keyframe_interval: 25\n"
                 "/uav1/aerotrack:\n  ros__parameters:\n    keyframe_interval: 7\n")
    node, _ = ros2_launch(monkeypatch, params_file=str(f), namespace="uav1", use_sim_time="true", managed="true",
                          detections_topic="yolo/detections")
    assert node.kwargs["namespace"] == "uav1"
    ros = parse_ros_args(node_command_line(node, tmp_path))
    assert ros.namespace == "/uav1" and ros.node_name == "aerotrack"
    assert ros.params["keyframe_interval"] == 7  # the drone's own section applies
    assert ros.params["use_sim_time"] is True and ros.params["auto_start"] is False
    assert ros.params["recognizer.detections_topic"] == "yolo/detections"
    check_params(ros.params)  # use_sim_time is accepted (rclpy's own parameter)
    node, _ = ros2_launch(monkeypatch, params_file=str(f), namespace="uav2")
    assert parse_ros_args(node_command_line(node, tmp_path)).params["keyframe_interval"] == 25
    with pytest.raises(ValueError, match="managed must be true or false"):
        ros2_launch(monkeypatch, managed="maybe")


def test_the_launched_command_line_starts_the_node(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The command line launch_ros would run, given to a real aerotrack-node: parameters come back."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    node, _ = ros2_launch(monkeypatch, namespace="uav3", query="person", keyframe_interval="4", use_sim_time="true",
                          hardware_id="jetson-3")
    domain, env = domain_env()
    proc = spawn("aerotrack_ros.ros.node", node_command_line(node, tmp_path), env, tmp_path / "node.log")
    client = Client(domain)
    try:
        cli = client.node.create_client(GetParameters, "/uav3/aerotrack/get_parameters")
        assert cli.wait_for_service(timeout_sec=30), (tmp_path / "node.log").read_text()
        names = ["query", "keyframe_interval", "use_sim_time", "image_topic", "hardware_id", "auto_start"]
        fut = cli.call_async(GetParameters.Request(names=names))
        wait_until(fut.done, 20, "get_parameters reply")
        values = fut.result().values
    finally:
        client.close()
        code = stop(proc)
    assert code == 0, (tmp_path / "node.log").read_text()
    got = dict(zip(names, (parameter_value_to_python(v) for v in values), strict=True))
    assert got == {"query": "person", "keyframe_interval": 4, "use_sim_time": True, "image_topic": "camera/image_raw",
                   "hardware_id": "jetson-3", "auto_start": True}


def test_remapping_arguments_and_log_level_reach_the_node(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """``image:= detections:= camera_info:=`` remap the inputs (as yolo_bringup's arguments do); the
    node's graph shows the remapped subscriptions; ``log_level`` becomes ``--log-level``."""
    node, _ = ros2_launch(monkeypatch, image="/front/image_raw", detections="/yolo/detections",
                          camera_info="/front/camera_info", log_level="debug")
    cmd = node_command_line(node, tmp_path)
    assert cmd[-2:] == ["--log-level", "debug"]
    with pytest.raises(ValueError, match="log_level must be one of"):
        ros2_launch(monkeypatch, log_level="loud")
    plain, _ = ros2_launch(monkeypatch)
    assert plain.kwargs["remappings"] == [] and plain.kwargs["ros_arguments"] == ["--log-level", "info"]
    domain, env = domain_env()
    proc = spawn("aerotrack_ros.ros.node", cmd, env, tmp_path / "node.log")
    client = Client(domain)
    want = {"/front/image_raw": ["sensor_msgs/msg/Image"], "/yolo/detections": ["vision_msgs/msg/Detection2DArray"],
            "/front/camera_info": ["sensor_msgs/msg/CameraInfo"]}

    def subs() -> dict[str, list[str]]:
        try:
            return dict(client.node.get_subscriber_names_and_types_by_node("aerotrack", "/"))
        except Exception:  # noqa: BLE001 - the node is not discovered yet
            return {}
    try:
        if not vision_msgs_installed():
            want["/yolo/detections"] = ["aerotrack_msgs/msg/DetectionArray"]
        wait_until(lambda: all(subs().get(t) == ty for t, ty in want.items()), 30, "the remapped subscriptions")
        assert "/camera/image_raw" not in subs() and "/detections" not in subs()
    finally:
        client.close()
        code = stop(proc)
    assert code == 0, (tmp_path / "node.log").read_text()
