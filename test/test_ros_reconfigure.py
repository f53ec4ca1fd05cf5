"""The node as the ros2 CLI sees it (issue 20, items 2, 3, 6): the reconfigure cycle through
rcl_interfaces/DescribeParameters + SetParameters + ListParameters and lifecycle_msgs ChangeState /
GetState, image_transport naming and qos_overrides through graph queries, all from an rclpy client in
another process (the node runs as ``aerotrack-node``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from aerotrack_msgs.msg import InstanceArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.srv import DescribeParameters, ListParameters, SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import CompressedImage, Image
from test_embedded_pair import make_clip
from test_ros_common import Client, domain_env, image_bytes, jpeg_bytes, spawn, stop, wait_until
from test_ros_node import NODE, node_args

FQ = "/aerotrack"
DT = 33_333_333


class Ros2Cli:
    """What ``ros2 param`` / ``ros2 lifecycle`` / ``ros2 node info`` call, on node ``/aerotrack``."""

    def __init__(self, client: Client) -> None:
        self.client = client
        n = client.node
        self._srv = {k: n.create_client(t, f"{FQ}/{k}") for k, t in (
            ("set_parameters", SetParameters), ("describe_parameters", DescribeParameters),
            ("list_parameters", ListParameters), ("change_state", ChangeState), ("get_state", GetState))}
        for name, srv in self._srv.items():
            assert srv.wait_for_service(timeout_sec=30), name

    def _call(self, name: str, request: Any) -> Any:
        fut = self._srv[name].call_async(request)
        wait_until(fut.done, 60, name)
        return fut.result()

    def set(self, name: str, value: Any) -> Any:
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self._call("set_parameters", req).results[0]

    def describe(self, name: str) -> Any:
        return self._call("describe_parameters", DescribeParameters.Request(names=[name])).descriptors[0]

    def names(self, prefix: str) -> set[str]:
        res = self._call("list_parameters", ListParameters.Request(prefixes=[prefix], depth=0)).result
        return set(res.names)

    def transition(self, label: str) -> bool:
        ids = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP}
        return bool(self._call("change_state", ChangeState.Request(transition=Transition(id=ids[label]))).success)

    def state(self) -> str:
        return str(self._call("get_state", GetState.Request()).current_state.label)

    def subscriptions(self) -> dict[str, list[str]]:
        """``ros2 node info``'s Subscribers (graph; the node is discovered asynchronously)."""
        return dict(self.client.node.get_subscriber_names_and_types_by_node("aerotrack", "/"))


@pytest.fixture()
def running(tmp_path: Path) -> Any:
    domain, env = domain_env()
    node = spawn(NODE, node_args("query:=car", "keyframe_interval:=5", "recognizer.wait_s:=0.0",
                                 "image_qos.reliability:=reliable", "image_qos.depth:=200", "queue_size:=200",
                                 "qos_overrides./aerotrack/tracks.publisher.reliability:=best_effort"), env, tmp_path / "node.log")
    client = Client(domain)
    try:
        yield Ros2Cli(client), client, tmp_path / "node.log"
    finally:
        client.close()
        assert stop(node) == 0, (tmp_path / "node.log").read_text()


def send_frames(client: Client, topic: str, cls: type, n: int, got: list, stamp0: int) -> None:
    frames, _ = make_clip()
    pub = client.publisher(topic, cls)
    wait_until(lambda: pub.get_subscription_count() > 0, 30, f"the node's subscription to {topic}")
    start = len(got)
    for i in range(n):
        data = jpeg_bytes(frames[i], stamp0 + i * DT) if cls is CompressedImage else image_bytes(frames[i], stamp0 + i * DT)
        pub.publish(data)
        wait_until(lambda i=i: len(got) >= start + i + 1, 30, f"output {i} on {topic}")


def test_reconfigure_cycle_transport_and_qos(running: Any) -> None:
    cli, client, log = running
    got = client.listen("/aerotrack/instances", InstanceArray)
    wait_until(lambda: cli.state() == "active", 30, "auto_start")
    # describe: no read_only, says when it applies
    d = cli.describe("keyframe_interval")
    assert not d.read_only and "applies at configure" in d.description
    assert d.integer_range[0].from_value == 1
    q = cli.describe("query")
    assert not q.read_only and "applies from the next frame" in q.description
    assert "runtime" in cli.describe("recognizer.class_names").description
    # graph: raw Image on the base topic (auto), QoS from the deprecated image_qos.* (a WARN names the replacement)
    wait_until(lambda: cli.subscriptions().get("/camera/image_raw") == ["sensor_msgs/msg/Image"], 30, "node info")
    sub = client.node.get_subscriptions_info_by_topic("/camera/image_raw")[0]
    assert sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE  # (DDS does not tell a remote depth)
    # rclpy's standard qos_overrides.<topic>.publisher.<policy> (start-up only, by rclpy's design)
    pubs = {t: client.node.get_publishers_info_by_topic(t)[0].qos_profile.reliability
            for t in ("/aerotrack/tracks", "/aerotrack/instances")}
    assert pubs == {"/aerotrack/tracks": ReliabilityPolicy.BEST_EFFORT, "/aerotrack/instances": ReliabilityPolicy.RELIABLE}
    assert "qos_overrides./camera/image_raw.subscription.depth" in cli.names("qos_overrides")
    assert "image_qos.reliability is deprecated" in log.read_text()
    assert "qos_overrides./camera/image_raw.subscription.reliability" in log.read_text()
    # active: structural refused naming the cycle; runtime accepted
    r = cli.set("keyframe_interval", 10)
    assert not r.successful and "Reconfigure cycle" in r.reason and "deactivate" in r.reason, r.reason
    assert cli.set("query", "car, truck").successful
    # the class-name map and aliases are runtime too; the back-end's own check refuses a bad alias
    assert cli.set("recognizer.class_names", ["person", "bicycle", "car"]).successful
    assert cli.set("recognizer.label_aliases", "truck:car").successful
    r = cli.set("recognizer.label_aliases", "truck-car")
    assert not r.successful and "recognizer.label_aliases" in r.reason and "label:phrase" in r.reason
    send_frames(client, "/camera/image_raw", Image, 6, got, 1_000_000_000)
    assert [m.keyframe for m in got] == [i % 5 == 0 for i in range(6)]
    # inactive: still refused (cleanup first)
    assert cli.transition("deactivate") and cli.state() == "inactive"
    r = cli.set("keyframe_interval", 10)
    assert not r.successful and "cleanup" in r.reason
    assert cli.transition("cleanup") and cli.state() == "unconfigured"
    # unconfigured: settable, applied at configure
    for name, value in (("keyframe_interval", 10), ("image_transport", "compressed")):
        r = cli.set(name, value)
        assert r.successful, r.reason
    assert not cli.set("keyframe_interval", 0).successful  # still range-checked
    # another back-end: its fields are declared at configure (a missing model fails it: stays unconfigured)
    assert cli.set("recognizer.backend", "grounding_dino").successful
    assert cli.set("recognizer.model", "/nonexistent/model").successful
    assert "recognizer.detections_topic" in cli.names("recognizer")
    assert not cli.transition("configure") and cli.state() == "unconfigured"
    names = cli.names("recognizer")
    assert "recognizer.box_threshold" in names and "recognizer.detections_topic" not in names
    assert cli.set("recognizer.backend", "detections").successful and cli.set("recognizer.model", "").successful
    assert cli.transition("configure") and cli.state() == "inactive"
    names = cli.names("recognizer")
    assert "recognizer.detections_topic" in names and "recognizer.box_threshold" not in names
    assert cli.transition("activate") and cli.state() == "active"
    # image_transport:=compressed subscribes <image_topic>/compressed (CompressedImage), as image_transport
    wait_until(lambda: cli.subscriptions().get("/camera/image_raw/compressed") == ["sensor_msgs/msg/CompressedImage"]
               and "/camera/image_raw" not in cli.subscriptions(), 30, "the compressed subscription in node info")
    n0 = len(got)
    send_frames(client, "/camera/image_raw/compressed", CompressedImage, 11, got, 5_000_000_000)
    assert [m.keyframe for m in got[n0:]] == [i % 10 == 0 for i in range(11)]  # keyframe_interval 10 applied


def test_replay_applies_the_same_transport_rule(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A bag recorded from a compressed camera (``/camera/image_raw/compressed``): image_transport
    compressed reads it from the base name; raw refuses it in one line; auto takes either name."""
    from test_replay import N, write_bag

    from aerotrack_ros.bag import open_bag
    from aerotrack_ros.cli.replay import main as replay_main

    bag = write_bag(tmp_path / "in.mcap", compressed=True)

    def run(name: str, *params: str) -> int:
        return replay_main([str(bag), "--output", str(tmp_path / f"{name}.mcap"), "--ytvis",
                            str(tmp_path / f"{name}.json"), "--no-progress", *[a for p in params for a in ("-p", p)]])

    assert run("compressed", "image_transport:=compressed") == 0
    assert run("auto_base") == 0
    assert run("auto_full", "image_topic:=/camera/image_raw/compressed") == 0
    with open_bag(tmp_path / "compressed.mcap") as r:
        assert r.message_count("/aerotrack/instances") == N
    capsys.readouterr()
    assert run("raw", "image_transport:=raw", "image_topic:=/camera/image_raw/compressed") != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "recorded as sensor_msgs/msg/CompressedImage" in err[0] and "image_transport" in err[0]
    assert run("raw2", "image_transport:=compressed", "image_topic:=/camera/image_raw/compressed") != 0
    assert "not in the bag" in capsys.readouterr().err
