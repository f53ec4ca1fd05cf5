"""Ground-station outputs of the live node (in-process, real DDS): the same bytes as replay's, a stock
vision_msgs subscriber, the track lifecycle, CameraInfo passthrough, outputs built only for subscribers."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from aerotrack_msgs.msg import Track, TrackArray
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, CompressedImage
from test_ground_replay import _camera_info, replay
from test_ros_common import RELIABLE, Client, diag_values, domain_env, wait_until

from aerotrack_ros.bag import open_bag
from aerotrack_ros.bag.names import VISION_DETECTIONS
from aerotrack_ros.messages import typestore
from aerotrack_ros.ros.msgtypes import rclpy_class
from aerotrack_ros.ros.node import AeroTrackNode

vmsg = pytest.importorskip("vision_msgs.msg", reason="vision_msgs not importable (scripts/build_vision_msgs.sh)")
fmsg = pytest.importorskip("foxglove_msgs.msg", reason="foxglove_msgs not importable (scripts/build_vision_msgs.sh)")
if not hasattr(Track, "STATE_RECOVERED"):
    pytest.skip("aerotrack_msgs predates Track (scripts/build_msgs.sh)", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "occlusion"
N = 101  # frames 0-100: ids are issued, lost, recovered and retired
QUERY = "person, car, truck, bus, bicycle, motorcycle, tricycle, boat"
RAW = ("instances", "detections", "tracks", "annotations", "overlay/compressed")  # compared byte for byte


def test_node_emits_replays_bytes_to_stock_subscribers(tmp_path: Path) -> None:
    code, out = replay(tmp_path, BAG, f"query:={QUERY}", frames=N)
    assert code == 0
    with open_bag(out) as r:
        offline = {k: [bytes(m.data) for m in r.messages([f"/aerotrack/{k}"], decode=False)] for k in RAW}
    with open_bag(BAG) as r:
        recorded = [(m.topic, bytes(m.data)) for m in r.messages(["/camera/image_raw/compressed", "/detections"],
                                                                 decode=False)]
    images = [d for t, d in recorded if t == "/camera/image_raw/compressed"][:N]
    dets = [d for t, d in recorded if t == "/detections"][:N]
    domain, _ = domain_env()
    client = Client(domain)
    stop = threading.Event()
    params = {"query": QUERY, "image_topic": "camera/image_raw/compressed", "image_qos.reliability": "reliable",
              "image_qos.depth": 200, "queue_size": 200, "recognizer.wait_s": 5.0, "diagnostics_period": 0.2}
    node = AeroTrackNode(params, context=client.context)
    executor = SingleThreadedExecutor(context=client.context)
    executor.add_node(node)

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.02)

    spinner = threading.Thread(target=spin, daemon=True)
    try:
        raw: dict[str, list[bytes]] = {k: [] for k in RAW}
        lock = threading.Lock()
        for key in RAW:
            def keep(data: bytes, key: str = key) -> None:
                with lock:
                    raw[key].append(data)
            cls = rclpy_class({"instances": "aerotrack_msgs/msg/InstanceArray", "detections": VISION_DETECTIONS,
                               "tracks": "aerotrack_msgs/msg/TrackArray",
                               "annotations": "foxglove_msgs/msg/ImageAnnotations",
                               "overlay/compressed": "sensor_msgs/msg/CompressedImage"}[key])
            client.node.create_subscription(cls, f"/aerotrack/{key}", keep, RELIABLE, raw=True)
        stock = client.listen("/aerotrack/detections", vmsg.Detection2DArray)  # a plain vision_msgs subscriber
        infos = client.listen("/aerotrack/camera_info", CameraInfo)
        diags = client.listen("/diagnostics", DiagnosticArray)
        spinner.start()
        img_pub = client.publisher("/camera/image_raw/compressed", CompressedImage)
        det_pub = client.publisher("/detections", vmsg.Detection2DArray)
        info_pub = client.publisher("/camera/camera_info", CameraInfo)
        wait_until(lambda: img_pub.get_subscription_count() and det_pub.get_subscription_count()
                   and info_pub.get_subscription_count(), 30, "discovery")
        # the node's side of every match (it builds an output only while its publisher has a subscriber)
        wait_until(lambda: all(node._pubs[k].get_subscription_count() > 0 for k in RAW)
                   and all(s.get_publisher_count() > 0 for s in node._subs[:1] + [node._det_sub, node._camera_info_sub]),
                   30, "the node matching this client")
        info = typestore().serialize_cdr(_camera_info(typestore(), 5, 500.0), "sensor_msgs/msg/CameraInfo")
        info_pub.publish(bytes(info))
        for i in range(N):  # lock-step: the next frame after the previous one's output (nothing can drop)
            det_pub.publish(dets[i])
            img_pub.publish(images[i])
            wait_until(lambda i=i: len(raw["tracks"]) == i + 1, 30, f"frame {i}'s outputs")
        wait_until(lambda: len(raw["instances"]) == len(stock) == N and len(raw["overlay/compressed"])
                   == len(offline["overlay/compressed"]), 30, "every output")
        wait_until(lambda: diags and diag_values(diags[-1]).get("frames_out") == str(N), 30, "final diagnostics")
        vals = diag_values(diags[-1])
    finally:
        stop.set()
        if spinner.is_alive():
            spinner.join(10)
        node.shutdown()
        executor.shutdown()
        node.destroy_node()
        client.close()
    assert vals["dropped_frames"] == "0" and vals["skipped_inputs"] == "0", vals
    for key in RAW:
        assert raw[key] == offline[key], key  # the same bytes as replay, message for message
    # a stock vision_msgs subscriber: ids = the instance ids, frame by frame
    from aerotrack_msgs.msg import InstanceArray

    insts = [deserialize_message(b, InstanceArray) for b in raw["instances"]]
    assert [[d.id for d in m.detections] for m in stock] == [[str(i.global_id) for i in m.instances] for m in insts]
    assert sum(len(m.detections) for m in stock) > 300
    assert all(m.header == im.header for m, im in zip(stock, insts))
    # the track lifecycle through the node
    tracks = [deserialize_message(b, TrackArray) for b in raw["tracks"]]
    states: dict[int, list[int]] = {}
    for m in tracks:
        for t in m.tracks:
            if not states.get(t.global_id) or states[t.global_id][-1] != t.state:
                states.setdefault(t.global_id, []).append(t.state)
    life = [Track.STATE_NEW, Track.STATE_ACTIVE, Track.STATE_LOST, Track.STATE_RECOVERED, Track.STATE_ACTIVE]
    assert any(s[:5] == life for s in states.values()), states
    assert any(s == [Track.STATE_NEW, Track.STATE_ACTIVE, Track.STATE_LOST, Track.STATE_ENDED] for s in states.values())
    # CameraInfo: re-published with each processed image's header, from when it arrived
    stamps = [m.header.stamp for m in insts]
    assert infos and [m.header.stamp for m in infos] == stamps[len(stamps) - len(infos):]
    assert all(m.header.frame_id == insts[0].header.frame_id and m.k[0] == 500.0 for m in infos)
    # built only what was subscribed: no label image, no raw overlay
    assert vals["built.tracks"] == vals["built.annotations"] == str(N)
    assert vals["built.overlay/compressed"] == str(len(offline["overlay/compressed"]))
    assert "built.label_image" not in vals and "built.overlay" not in vals
