"""A standard detector feeding the embedded ``detections`` back-end (issue 20, item 1).

isaac_ros_yolov8 and the like publish ``vision_msgs/Detection2DArray`` with ``class_id`` = the class index
as text ("2") and their class map as a transient-local ``vision_msgs/LabelInfo``. A bag recorded from
such a detector: replay (the CLI) with ``recognizer.label_info_topic`` / ``recognizer.class_names`` /
``recognizer.label_aliases`` gives the tracks a string-labelled bag gives; the live node fed the same bag
over DDS by aerotrack-play gives the same tracks as the replay; unmatched detections are counted and named.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
from aerotrack_msgs.msg import InstanceArray
from diagnostic_msgs.msg import DiagnosticArray
from test_embedded_pair import make_clip
from test_replay import N, write_bag
from test_ros_common import Client, diag_values, domain_env, spawn, stamp_ns, stop, wait_until
from test_ros_node import NODE, node_args, per_frame_ids

from aerotrack_ros.bag import BagWriter, make_detections_msg, make_image_msg, open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.types import Detection
from aerotrack_ros.ros.msgtypes import LABEL_INFO_TYPE, rclpy_class

COCO = ["person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck"]
LABELS = "/detector/label_info"
KF = 10  # keyframe_interval: keyframes 0, 10, ..., 50 of the N = 60 frames
PERSON_BOX = (2.0, 2.0, 9.0, 12.0)  # one "person" (class 0) per frame: matches no phrase of the query


def write_detector_bag(path: Path, label_info: bool = True) -> Path:
    """Images, numeric-id detections (the first object a truck "7", the others cars "2", one person "0"),
    and the detector's LabelInfo recorded before the first image."""
    frames, truth = make_clip()
    with BagWriter(path) as w:
        ts, t = w.typestore, w.typestore.types
        w.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        w.add_topic("/detections", "vision_msgs/msg/Detection2DArray")
        if label_info:
            w.add_topic(LABELS, LABEL_INFO_TYPE)
            w.write(LABELS, 500_000_000, t[LABEL_INFO_TYPE](
                header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                frame_id="cam"),
                class_map=[t["vision_msgs/msg/VisionClass"](class_id=i, class_name=n) for i, n in enumerate(COCO)],
                threshold=0.5))
        for i in range(N):
            stamp = 1_000_000_000 + i * 33_333_333
            w.write("/camera/image_raw", stamp, make_image_msg(ts, frames[i], stamp, "cam"))
            dets = [Detection(tuple(float(v) for v in b), "7" if k == 0 else "2", 0.9) for k, b in enumerate(truth[i])]
            dets.append(Detection(PERSON_BOX, "0", 0.8))
            w.write("/detections", stamp + 1000, make_detections_msg(ts, dets, stamp))
    return path


def ids(path: Path) -> list[set[int]]:
    """Per frame, the global ids of /aerotrack/instances (phrases aside)."""
    with open_bag(path) as r:
        return [{x.global_id for x in m.msg.instances} for m in r.messages(["/aerotrack/instances"])]


def replay(tmp_path: Path, bag: Path, name: str, *params: str) -> tuple[int, Path, dict[str, str]]:
    out = tmp_path / f"{name}.mcap"
    code = replay_main([str(bag), "--output", str(out), "--ytvis", str(tmp_path / f"{name}.json"), "--no-progress",
                        "-p", f"keyframe_interval:={KF}", *[a for p in params for a in ("-p", p)]])
    with open_bag(out) as r:
        diags = [m.msg for m in r.messages(["/diagnostics"])]
    return code, out, diag_values(diags[-1])


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> list[set[int]]:
    """The tracks of the same clip with string labels ("car"): what a class map must reproduce."""
    tmp = tmp_path_factory.mktemp("ref")
    code, out, _ = replay(tmp, write_bag(tmp / "in.mcap"), "ref", "query:=car")
    assert code == 0
    got = ids(out)
    assert len({g for s in got for g in s}) == 6
    return got


VEHICLE = ["query:=vehicle", "recognizer.label_aliases:=car:vehicle, truck:vehicle"]


def test_replay_label_info_wins_over_class_names_and_aliases_merge(tmp_path: Path, reference: list) -> None:
    bag = write_detector_bag(tmp_path / "det.mcap")
    wrong = "recognizer.class_names:=[a, b, c, d, e, f, g, h]"  # LabelInfo wins: these names are never used
    code, out, diag = replay(tmp_path, bag, "li", *VEHICLE, f"recognizer.label_info_topic:={LABELS}", wrong)
    assert code == 0
    assert ids(out) == reference
    assert json.loads((tmp_path / "li.json").read_text())[0]["label"] == "vehicle"
    keyframes = int(diag["keyframes"])
    assert keyframes == N // KF and diag["unmatched_detections"] == str(keyframes)  # the person, once per keyframe


def test_replay_class_names_without_label_info(tmp_path: Path, reference: list) -> None:
    bag = write_detector_bag(tmp_path / "det.mcap", label_info=False)
    code, out, diag = replay(tmp_path, bag, "cn", *VEHICLE, f"recognizer.class_names:=[{', '.join(COCO)}]")
    assert code == 0 and ids(out) == reference and diag["unmatched_detections"] == str(N // KF)
    # a label that is already a phrase matches without any map; "Car" matches case-insensitively
    code, out, _ = replay(tmp_path, bag, "cn2", "query:=Car, truck", f"recognizer.class_names:=[{', '.join(COCO)}]")
    assert code == 0 and ids(out) == reference


def test_replay_unmapped_ids_are_counted_and_named(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    bag = write_detector_bag(tmp_path / "det.mcap", label_info=False)
    with caplog.at_level(logging.WARNING):
        _, out, diag = replay(tmp_path, bag, "none", "query:=car")
    assert all(not s for s in ids(out))  # nothing matched "car"
    per_frame = len(make_clip()[1][0]) + 1
    assert diag["unmatched_detections"] == str(per_frame * N // KF)
    text = " ".join(r.getMessage() for r in caplog.records if "matched no query phrase" in r.getMessage())
    assert "'2'" in text and "'7'" in text and "recognizer.class_names" in text and "recognizer.label_aliases" in text


def test_replay_refuses_a_bad_alias(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_detector_bag(tmp_path / "det.mcap", label_info=False)
    assert replay_main([str(bag), "--output", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "o.json"),
                        "-p", "query:=car", "-p", "recognizer.label_aliases:=car-vehicle"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "recognizer.label_aliases" in err[0] and "label:phrase" in err[0]


@pytest.mark.skipif(rclpy_class(LABEL_INFO_TYPE) is None, reason="vision_msgs/LabelInfo not built (scripts/build_vision_msgs.sh)")
def test_live_detector_with_label_info_equals_replay(tmp_path: Path) -> None:
    """aerotrack-play publishes the recorded detector (LabelInfo latched, transient-local) to the node."""
    bag = write_detector_bag(tmp_path / "det.mcap")
    params = [*VEHICLE, f"recognizer.label_info_topic:={LABELS}", f"keyframe_interval:={KF}"]
    domain, env = domain_env()
    qos = "qos_overrides./camera/image_raw.subscription"
    node = spawn(NODE, node_args(*params, f"{qos}.reliability:=reliable", f"{qos}.depth:=200", "queue_size:=200",
                                 "recognizer.wait_s:=5.0", "diagnostics_period:=0.2"), env, tmp_path / "node.log")
    client = Client(domain)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        wait_until(lambda: client.node.count_subscribers(LABELS) >= 1 and len(diags) > 0, 30, "the node")
        play = spawn("aerotrack_ros.ros.play", [str(bag), "--reliable", "--wait-subscribers", "20", "--settle", "3"],
                     env, tmp_path / "play.log")
        assert play.wait(90) == 0, (tmp_path / "play.log").read_text()
        wait_until(lambda: len(got) >= N, 60, f"{N} instance arrays")
        wait_until(lambda: diag_values(diags[-1]).get("frames_out") == str(N), 20, "the last frame's diagnostics")
        last = diag_values(diags[-1])
    finally:
        client.close()
        code = stop(node)
    log = (tmp_path / "node.log").read_text()
    assert code == 0, log
    assert [stamp_ns(m.header) for m in got] == [1_000_000_000 + i * 33_333_333 for i in range(N)]
    assert "class map from /detector/label_info: 8 classes" in log
    assert last["unmatched_detections"] == str(N // KF)
    assert "matched no query phrase" in log and "'person'" in log and "recognizer.label_aliases" in log
    code, out, _ = replay(tmp_path, bag, "offline", *params)
    assert code == 0
    with open_bag(out) as r:
        offline = [m.msg for m in r.messages(["/aerotrack/instances"])]
    assert per_frame_ids(got) == per_frame_ids(offline)
    assert len({g for s in per_frame_ids(got) for g, _ in s}) == 6


def test_batch_gives_the_replays_tracks(tmp_path: Path) -> None:
    """aerotrack-batch (serial: no Ray needed) with the same parameters writes the replay's YouTube-VIS."""
    from aerotrack_ros.batch.cli import main as batch_main

    bag = write_detector_bag(tmp_path / "det.mcap")
    params = [*VEHICLE, f"recognizer.label_info_topic:={LABELS}", f"keyframe_interval:={KF}"]
    code, _, _ = replay(tmp_path, bag, "replayed", *params[:-1])
    assert code == 0
    assert batch_main([str(bag), "--out", str(tmp_path / "batch"), "--serial", "--no-progress",
                       *[a for p in params for a in ("-p", p)]]) == 0
    got = json.loads((tmp_path / "batch" / "det.json").read_text())
    assert got == json.loads((tmp_path / "replayed.json").read_text()) and {r["label"] for r in got} == {"vehicle"}
