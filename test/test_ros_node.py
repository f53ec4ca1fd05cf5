"""aerotrack-node, aerotrack-play and aerotrack-record as separate processes over real DDS."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from aerotrack_msgs.msg import InstanceArray
from aerotrack_msgs.srv import SetQuery
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Image
from std_msgs.msg import String
from test_embedded_pair import make_clip
from test_replay import N, write_bag
from test_ros_common import (
    Client,
    det_class,
    detections_bytes,
    diag_values,
    domain_env,
    image_bytes,
    spawn,
    stamp_ns,
    stop,
    wait_until,
)

from aerotrack_ros.bag import open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.types import Detection

NODE = "aerotrack_ros.ros.node"


def node_args(*params: str) -> list[str]:
    out = ["--ros-args"]
    for p in params:
        out += ["-p", p]
    return out


def per_frame_ids(msgs: list) -> list[set[tuple[int, str]]]:
    return [{(x.global_id, x.label) for x in m.instances} for m in msgs]


def test_node_play_record_equal_replay(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "in.mcap")
    params = ["query:=car", "keyframe_interval:=10"]
    domain, env = domain_env()
    node = spawn(NODE, node_args(*params, "image_qos.reliability:=reliable", "image_qos.depth:=200", "queue_size:=200",
                                 "recognizer.wait_s:=5.0", "diagnostics_period:=0.5"), env, tmp_path / "node.log")
    rec = spawn("aerotrack_ros.ros.record", ["-o", str(tmp_path / "rec.mcap"), "/aerotrack/instances",
                                             "/diagnostics"], env, tmp_path / "rec.log")
    client = Client(domain)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        live_diags = client.listen("/diagnostics", DiagnosticArray)
        wait_until(lambda: client.node.count_subscribers("/aerotrack/instances") >= 2
                   and client.node.count_publishers("/aerotrack/instances") >= 1, 30, "node and recorder")
        wait_until(lambda: len(live_diags) > 0, 10, "the node's diagnostics (node and client matched)")
        play = spawn("aerotrack_ros.ros.play", [str(bag), "--reliable", "--wait-subscribers", "20", "--settle", "5"], env,
                     tmp_path / "play.log")
        assert play.wait(60) == 0, (tmp_path / "play.log").read_text()
        assert f"/camera/image_raw={N}" in (tmp_path / "play.log").read_text()
        try:
            wait_until(lambda: len(got) >= N, 30, f"{N} instance arrays")
        except AssertionError:
            print(len(got), (tmp_path / "play.log").read_text(), (tmp_path / "node.log").read_text())
            raise
        time.sleep(0.5)
        assert stop(rec) == 0, (tmp_path / "rec.log").read_text()
    finally:
        client.close()
        code = stop(node)
        stop(rec)
    assert code == 0, (tmp_path / "node.log").read_text()
    assert len(got) == N  # one per input frame, nothing dropped (reliable QoS)
    stamps = [1_000_000_000 + i * 33_333_333 for i in range(N)]
    assert [stamp_ns(m.header) for m in got] == stamps
    assert {m.header.frame_id for m in got} == {"cam"}
    assert [m.keyframe for m in got] == [i % 10 == 0 for i in range(N)]
    # the recorder got the same messages, and diagnostics
    with open_bag(tmp_path / "rec.mcap") as r:
        recorded = [m.msg for m in r.messages(["/aerotrack/instances"])]
        diags = [m.msg for m in r.messages(["/diagnostics"])]
    assert per_frame_ids(recorded) == per_frame_ids(got)
    assert diags and diag_values(diags[-1])["frames_out"] == str(N)
    assert diag_values(diags[-1])["dropped_frames"] == "0"
    # the offline replay of the same bag gives the same ids, frame by frame
    assert replay_main([str(bag), "--output", str(tmp_path / "out.mcap"), "--ytvis", str(tmp_path / "r.json"),
                        "--no-progress", *[a for p in params for a in ("-p", p)]]) == 0
    with open_bag(tmp_path / "out.mcap") as r:
        offline = [m.msg for m in r.messages(["/aerotrack/instances"])]
    live = per_frame_ids(got)
    assert live == per_frame_ids(offline)
    assert len({g for s in live for g, _ in s}) == 6


@pytest.fixture(scope="module")
def clip() -> tuple[list, list]:
    return make_clip()


def test_query_topic_service_bad_inputs(tmp_path: Path, clip: tuple[list, list]) -> None:
    frames, truth = clip
    domain, env = domain_env()
    node = spawn(NODE, node_args("query:=car", "keyframe_interval:=5", "image_qos.reliability:=reliable",
                                 "image_qos.depth:=200", "queue_size:=200", "recognizer.wait_s:=2.0", "max_image_pixels:=100000",
                                 "diagnostics_period:=0.3"),
                 env, tmp_path / "node.log")
    client = Client(domain)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        img_pub = client.publisher("/camera/image_raw", Image)
        det_pub = client.publisher("/detections", client_det_class())
        q_pub = client.publisher("/aerotrack/query", String)
        srv = client.node.create_client(SetQuery, "/aerotrack/set_query")
        wait_until(lambda: img_pub.get_subscription_count() and det_pub.get_subscription_count()
                   and q_pub.get_subscription_count() and client.node.count_publishers("/aerotrack/instances"),
                   30, "node discovery")
        assert srv.wait_for_service(timeout_sec=10)
        sent = [0]

        def frame(i: int, labels: tuple[str, ...] = ("car", "truck")) -> None:
            stamp = 1_000_000_000 + i * 33_333_333
            dets = [Detection(tuple(map(float, b)), labels[k % len(labels)], 0.9) for k, b in enumerate(truth[i])]
            det_pub.publish(detections_bytes(dets, stamp))
            img_pub.publish(image_bytes(frames[i], stamp))
            sent[0] += 1
            wait_until(lambda: len(got) >= sent[0], 15, f"output of frame {i}")

        def call(query: str) -> object:
            fut = srv.call_async(SetQuery.Request(query=query))
            wait_until(fut.done, 10, "set_query reply")
            return fut.result()

        for i in range(5):  # segment 0: query "car" → only the detections labelled car
            frame(i)
        q_pub.publish(String(data="truck"))
        wait_until(lambda: diags and diag_values(diags[-1]).get("query") == "truck", 20, "the query staged")
        for i in range(5, 10):
            frame(i)
        reply = call("car, truck")
        assert reply.success and list(reply.phrases) == ["car", "truck"]
        bad = call(" , ")
        assert not bad.success and "no phrase" in bad.message
        for i in range(10, 15):
            frame(i)
        # bad inputs: each is skipped and counted, nothing is published for them
        n_ok = len(got)
        last = 1_000_000_000 + 14 * 33_333_333
        img = frames[15]
        img_pub.publish(image_bytes(img, last + 1, encoding="yuv422"))
        img_pub.publish(image_bytes(img, last + 2, step=100))
        img_pub.publish(image_bytes(img, last + 3, data=img.reshape(-1)[:0]))
        img_pub.publish(image_bytes(img, last + 4, data=img.reshape(-1)[:5000]))
        img_pub.publish(image_bytes(make_big(), last + 5))
        img_pub.publish(image_bytes(img, last))  # duplicate stamp of frame 14
        img_pub.publish(image_bytes(img, last - 1000))  # older than the previous image
        det_pub.publish(detections_bytes([Detection((1.0, 1.0, 9.0, 9.0), "car", 0.9)], 5))  # no such image
        q_pub.publish(String(data=""))
        q_pub.publish(String(data="x" * 5000))
        wait_until(lambda: diags and diag_values(diags[-1]).get("skipped.bad_query") == "2"
                   and int(diag_values(diags[-1])["skipped_inputs"]) >= 8, 20, "the bad inputs counted")
        for i in range(15, 20):  # the node keeps publishing
            frame(i)
        wait_until(lambda: diags and diag_values(diags[-1]).get("skipped.detections_unknown_stamp") == "1"
                   and diag_values(diags[-1])["frames_out"] == "20", 10,
                   "diagnostics counting the bad inputs")
        vals = diag_values(diags[-1])
    finally:
        client.close()
        code = stop(node)
    assert code == 0, (tmp_path / "node.log").read_text()
    assert n_ok == 15 and len(got) == 20
    assert [stamp_ns(m.header) for m in got] == [1_000_000_000 + i * 33_333_333 for i in range(20)]
    labels = [{x.label for x in m.instances} for m in got]
    assert all(s == {"car"} for s in labels[:5]), labels[:5]
    assert all(s == {"truck"} for s in labels[5:10]), labels[5:10]  # topic query at keyframe 5
    assert all(s == {"car", "truck"} for s in labels[10:15]), labels[10:15]  # service query at keyframe 10
    assert vals["skipped.size_mismatch"] == "2", vals  # step too small; data shorter than height * step
    for cause in ("unsupported_encoding", "empty_data", "too_large", "duplicate_stamp",
                  "out_of_order", "detections_unknown_stamp"):
        assert vals.get(f"skipped.{cause}") == "1", (cause, vals)
    assert vals["skipped.bad_query"] == "2"
    assert vals["frames_in"] == "27" and vals["frames_out"] == "20" and vals["dropped_frames"] == "0"
    assert float(vals["rss_mb"]) > 10 and vals["state"] == "active" and vals["query"] == "car, truck"


def make_big() -> np.ndarray:
    """400x300 = 120000 pixels, over max_image_pixels=100000."""
    return np.zeros((300, 400, 3), np.uint8)


def client_det_class() -> type:
    return det_class()
