"""Two drones on one DDS domain: ``aerotrack-node -r __ns:=/uavN`` fed by ``aerotrack-play --namespace``.

Each drone has its own bag (own frame count, stamps, detector labels, query), its own output, its
own diagnostics status and hardware_id, and its own section of one shared params file. The second
drone also remaps its camera and detector topics (``-r camera/image_raw:=front/image``): the node's
graph look-ups (compressed auto-detection from the advertised type, detections type) must use the
remapped, namespaced names.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from aerotrack_msgs.msg import InstanceArray
from diagnostic_msgs.msg import DiagnosticArray
from test_embedded_pair import make_clip
from test_ros_common import (
    Client,
    det_class,
    detections_bytes,
    diag_values,
    domain_env,
    jpeg_bytes,
    spawn,
    stamp_ns,
    stop,
    wait_until,
)

from aerotrack_ros.bag import (
    BagWriter,
    make_compressed_msg,
    make_detections_msg,
    make_image_msg,
    make_string_msg,
)
from aerotrack_ros.core.types import Detection
from aerotrack_ros.ros.play import main as play_main
from aerotrack_ros.ros.play import topic_names

NODE, PLAY = "aerotrack_ros.ros.node", "aerotrack_ros.ros.play"
DT = 33_333_333


def write_drone_bag(path: Path, n: int, label: str, stamp0: int, compressed: bool = False) -> list[int]:
    """A drone's bag: images, its detector's boxes labelled ``label``, and the query ``label``."""
    frames, truth = make_clip()
    stamps = [stamp0 + i * DT for i in range(n)]
    with BagWriter(path) as w:
        ts = w.typestore
        img_topic = "/camera/image_raw/compressed" if compressed else "/camera/image_raw"
        w.add_topic(img_topic, "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image")
        w.add_topic("/detections", "vision_msgs/msg/Detection2DArray")
        w.add_topic("/aerotrack/query", "std_msgs/msg/String")
        w.write("/aerotrack/query", stamp0 - 1_000_000, make_string_msg(ts, label))
        for i, stamp in enumerate(stamps):
            make = make_compressed_msg if compressed else make_image_msg
            w.write(img_topic, stamp, make(ts, frames[i], stamp, "cam"))
            dets = [Detection(tuple(float(v) for v in b), label, 0.9) for b in truth[i]]
            w.write("/detections", stamp + 1000, make_detections_msg(ts, dets, stamp))
    return stamps


FLEET_YAML = """\
/**:
  ros__parameters:
    keyframe_interval: 5
    queue_size: 1000
    diagnostics_period: 0.3
    image_qos: {reliability: reliable, depth: 100}
    recognizer: {wait_s: 5.0}
/uav1/aerotrack:
  ros__parameters:
    keyframe_interval: 7
    hardware_id: uav1-jetson
"""


def get_param(client: Client, node: str, name: str) -> object:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    cli = client.node.create_client(GetParameters, f"{node}/get_parameters")
    assert cli.wait_for_service(timeout_sec=20), f"{node}/get_parameters"
    fut = cli.call_async(GetParameters.Request(names=[name]))
    wait_until(fut.done, 20, f"{node} get_parameters")
    return parameter_value_to_python(fut.result().values[0])


def test_two_namespaced_nodes_keep_to_their_own_drone(tmp_path: Path) -> None:
    n1, n2 = 20, 30
    s1 = write_drone_bag(tmp_path / "uav1.mcap", n1, "car", 1_000_000_000)
    s2 = write_drone_bag(tmp_path / "uav2.mcap", n2, "person", 50_000_000_000, compressed=True)
    cfg = tmp_path / "fleet.yaml"
    cfg.write_text(FLEET_YAML)
    domain, env = domain_env()
    client = Client(domain)
    procs = []
    logs = {k: tmp_path / f"{k}.log" for k in ("node1", "node2", "play1", "play2")}
    try:
        got1 = client.listen("/uav1/aerotrack/instances", InstanceArray)
        got2 = client.listen("/uav2/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        # drone 2's camera and detector are up first, under names its node reaches only through remaps
        play2 = spawn(PLAY, [str(tmp_path / "uav2.mcap"), "--namespace", "/uav2", "--reliable",
                             "--remap", "/camera/image_raw/compressed:=front/image",
                             "--remap", "/detections:=yolo/detections", "--convert-detections",
                             "--wait-subscribers", "90", "--settle", "5"], env, logs["play2"])
        procs.append(play2)
        wait_until(lambda: client.node.count_publishers("/uav2/front/image") > 0
                   and client.node.count_publishers("/uav2/yolo/detections") > 0, 30, "drone 2's player")
        node1 = spawn(NODE, ["--ros-args", "--params-file", str(cfg), "-r", "__ns:=/uav1"], env, logs["node1"])
        node2 = spawn(NODE, ["--ros-args", "--params-file", str(cfg), "-r", "__ns:=/uav2",
                             "-r", "camera/image_raw:=front/image", "-r", "detections:=yolo/detections",
                             "-p", "hardware_id:=uav2-orin"], env, logs["node2"])
        procs += [node1, node2]
        wait_until(lambda: client.node.count_publishers("/uav1/aerotrack/instances") > 0
                   and client.node.count_publishers("/uav2/aerotrack/instances") > 0, 40, "both nodes")
        play1 = spawn(PLAY, [str(tmp_path / "uav1.mcap"), "--namespace", "uav1", "--reliable",
                             "--wait-subscribers", "30", "--settle", "5"], env, logs["play1"])
        procs.append(play1)
        try:
            assert play1.wait(120) == 0 and play2.wait(120) == 0
            wait_until(lambda: len(got1) >= n1 and len(got2) >= n2, 60, "both outputs")
        except AssertionError:
            print({k: v.read_text() for k, v in logs.items()})
            raise

        def drone_diag(ns: str) -> dict[str, str]:
            for m in reversed(diags):
                if m.status[0].name == f"{ns}/aerotrack: pipeline":
                    return {**diag_values(m), "hardware_id": m.status[0].hardware_id}
            return {}

        wait_until(lambda: drone_diag("/uav1").get("frames_out") == str(n1)
                   and drone_diag("/uav2").get("frames_out") == str(n2), 20, "each drone's diagnostics")
        d1, d2 = drone_diag("/uav1"), drone_diag("/uav2")
        k1, k2 = get_param(client, "/uav1/aerotrack", "keyframe_interval"), get_param(client, "/uav2/aerotrack",
                                                                                       "keyframe_interval")
        subs = {t: [i.topic_type for i in client.node.get_subscriptions_info_by_topic(t)]
                for t in ("/uav2/front/image", "/uav2/yolo/detections")}
    finally:
        for p in reversed(procs):
            stop(p)
        client.close()
    for p in procs[1:3]:
        assert p.returncode == 0, logs["node1"].read_text() + logs["node2"].read_text()
    assert "/uav2/front/image=30" in logs["play2"].read_text() and "/uav1/camera/image_raw=20" in logs["play1"].read_text()
    # each output: its own bag's frames (count and stamps), its own query's label only
    assert [stamp_ns(m.header) for m in got1] == s1 and [stamp_ns(m.header) for m in got2] == s2
    labels1 = {x.label for m in got1 for x in m.instances}
    labels2 = {x.label for m in got2 for x in m.instances}
    assert labels1 == {"car"} and labels2 == {"person"}
    # the /uav1/aerotrack section of the shared file applies to uav1 only (Δ = 7), uav2 keeps /** (Δ = 5)
    assert (k1, k2) == (7, 5)
    assert [m.keyframe for m in got1] == [i % 7 == 0 for i in range(n1)]
    assert [m.keyframe for m in got2] == [i % 5 == 0 for i in range(n2)]
    assert (d1["hardware_id"], d2["hardware_id"]) == ("uav1-jetson", "uav2-orin")
    assert d1["query"] == "car" and d2["query"] == "person" and d1["dropped_frames"] == d2["dropped_frames"] == "0"
    # drone 2's node found the compressed camera and the DetectionArray detector behind its remaps
    assert "sensor_msgs/msg/CompressedImage" in subs["/uav2/front/image"]
    assert "aerotrack_msgs/msg/DetectionArray" in subs["/uav2/yolo/detections"]


def test_remapped_camera_that_comes_up_later_is_followed_in_its_namespace() -> None:
    """In-process node with ``-r __ns:=/uav7 -r camera/image_raw:=front/image``: nothing is advertised at
    activation, so it subscribes Image; a CompressedImage camera appearing on the remapped, namespaced
    name makes it re-subscribe with that type (watchdog, about a second), and frames flow."""
    import threading

    import rclpy
    from sensor_msgs.msg import CompressedImage

    from aerotrack_ros.ros.node import run_node

    frames, truth = make_clip()
    domain, _ = domain_env()
    ctx = rclpy.Context()
    rclpy.init(args=["aerotrack-node", "--ros-args", "-r", "__ns:=/uav7", "-r", "camera/image_raw:=front/image"],
               context=ctx, domain_id=domain)
    client = Client(domain)
    ev = threading.Event()
    params = {"query": "car", "keyframe_interval": 4, "image_qos.reliability": "reliable", "image_qos.depth": 50,
              "diagnostics_period": 0.2, "publish_overlay": False}
    t = threading.Thread(target=run_node, args=(params,), kwargs={"stop": ev, "context": ctx}, daemon=True)
    t.start()

    def sub_types(topic: str) -> list[str]:
        return [i.topic_type for i in client.node.get_subscriptions_info_by_topic(topic)]

    try:
        got = client.listen("/uav7/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        wait_until(lambda: sub_types("/uav7/front/image") == ["sensor_msgs/msg/Image"], 20, "the Image subscription")
        img_pub = client.publisher("/uav7/front/image", CompressedImage)
        det_pub = client.publisher("/uav7/detections", det_class())
        wait_until(lambda: sub_types("/uav7/front/image") == ["sensor_msgs/msg/CompressedImage"], 20,
                   "the switch to CompressedImage")
        wait_until(lambda: img_pub.get_subscription_count() and det_pub.get_subscription_count(), 20, "discovery")
        stamps = [7_000_000_000 + i * DT for i in range(6)]
        for i, stamp in enumerate(stamps):
            det_pub.publish(detections_bytes([Detection(tuple(map(float, b)), "car", 0.9) for b in truth[i]], stamp))
            img_pub.publish(jpeg_bytes(frames[i], stamp))
            wait_until(lambda i=i: len(got) == i + 1, 20, f"output {i}")
        wait_until(lambda: any(m.status[0].name == "/uav7/aerotrack: pipeline" for m in diags), 10, "diagnostics")
        status = next(m.status[0] for m in reversed(diags) if m.status[0].name == "/uav7/aerotrack: pipeline")
    finally:
        ev.set()
        t.join(15)
        client.close()
        rclpy.try_shutdown(context=ctx)
    assert not t.is_alive()
    assert [stamp_ns(m.header) for m in got] == stamps and all(m.instances for m in got)
    assert status.hardware_id == "/uav7/aerotrack"  # default hardware_id: the fully qualified name


def test_play_topic_names() -> None:
    rec = ["/camera/image_raw", "/detections", "/aerotrack/query"]
    assert topic_names(rec) == {t: t for t in rec}
    assert topic_names(rec, "uav1/", ["/detections:=yolo/out", "/aerotrack/query:=/ground/query"]) == {
        "/camera/image_raw": "/uav1/camera/image_raw", "/detections": "/uav1/yolo/out",
        "/aerotrack/query": "/ground/query"}
    for ns, remaps, word in [("/a b", [], "--namespace"), ("/", ["/detections=x"], "FROM:=TO"),
                             ("/", ["/nope:=x"], "no topic /nope"), ("/", ["/detections:=a//b"], "topic")]:
        with pytest.raises(ValueError, match=word):
            topic_names(rec, ns, remaps)


def test_play_bad_namespace_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert play_main(["whatever.mcap", "--namespace", "/uav 1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("aerotrack-play: error: --namespace '/uav 1'") and "\n" not in err
