"""aerotrack-replay on bags written by the test: outputs, one result per frame, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_embedded_pair import make_clip

from aerotrack_ros import rle
from aerotrack_ros.bag import (
    BagWriter,
    make_compressed_msg,
    make_detections_msg,
    make_image_msg,
    make_string_msg,
    open_bag,
)
from aerotrack_ros.cli.replay import main
from aerotrack_ros.core.types import Detection

N = 60


def write_bag(path: Path, n: int = N, compressed: bool = False, query: str | None = "car",
              det_offset_ns: int = 0, sizes: list[tuple[int, int]] | None = None, fmt: str = "mcap") -> Path:
    frames, truth = make_clip()
    with BagWriter(path, fmt=fmt) as w:
        ts = w.typestore
        topic = "/camera/image_raw/compressed" if compressed else "/camera/image_raw"
        w.add_topic(topic, "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image")
        w.add_topic("/detections", "vision_msgs/msg/Detection2DArray")
        if query is not None:
            w.add_topic("/aerotrack/query", "std_msgs/msg/String")
            w.write("/aerotrack/query", 999_000_000, make_string_msg(ts, query))
        for i in range(n):
            stamp = 1_000_000_000 + i * 33_333_333
            img = frames[i]
            if sizes is not None:
                img = np.zeros((*sizes[i % len(sizes)], 3), np.uint8)
            msg = make_compressed_msg(ts, img, stamp, "cam") if compressed else make_image_msg(ts, img, stamp, "cam")
            w.write(topic, stamp, msg)
            dets = [Detection(tuple(float(v) for v in b), "car", 0.9) for b in truth[i]]
            w.write("/detections", stamp + 1000, make_detections_msg(ts, dets, stamp + det_offset_ns))
    return path


def run(tmp_path: Path, bag: Path, *extra: str) -> int:
    return main([str(bag), "--output", str(tmp_path / "out.mcap"), "--ytvis", str(tmp_path / "r.json"),
                 "--no-progress", *extra])


@pytest.mark.parametrize("compressed", [False, True])
def test_replay_writes_every_topic_and_one_result_per_frame(tmp_path: Path, compressed: bool) -> None:
    bag = write_bag(tmp_path / "in.mcap", compressed=compressed)
    assert run(tmp_path, bag, "-p", "keyframe_interval:=10", "--overlay", str(tmp_path / "o.mp4")) == 0
    with open_bag(tmp_path / "out.mcap") as r:
        msgs = list(r.messages(["/aerotrack/instances", "/aerotrack/label_image"]))
        inst = [m.msg for m in msgs if m.topic == "/aerotrack/instances"]
        labels = [m.msg for m in msgs if m.topic == "/aerotrack/label_image"]
        assert r.message_count("/aerotrack/overlay") >= 2 and r.message_count("/diagnostics") >= 1
    assert len(inst) == len(labels) == N
    stamps = [1_000_000_000 + i * 33_333_333 for i in range(N)]
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in inst] == stamps
    assert {m.header.frame_id for m in inst} == {"cam"}
    assert [m.keyframe for m in inst] == [i % 10 == 0 for i in range(N)]
    # label image pixels equal the instance ids, and decoded RLE masks agree with it
    lab = np.frombuffer(labels[-1].data.tobytes(), np.uint16).reshape(labels[-1].height, labels[-1].width)
    for x in inst[-1].instances:
        m = rle.decode({"size": [x.mask_height, x.mask_width], "counts": x.mask_counts})
        assert (lab[m] == x.global_id).mean() > 0.9
    ids = {x.global_id for m in inst for x in m.instances}
    assert len(ids) == 6  # six objects, one global id each over six segments
    res = json.loads((tmp_path / "r.json").read_text())
    assert len(res) == 6 and all(len(t["segmentations"]) == N for t in res)
    assert all(t["category_id"] == 1 and t["label"] == "car" and 0 < t["score"] <= 0.9 for t in res)
    assert (tmp_path / "o.mp4").stat().st_size > 10_000


def test_replay_rosbag2_directory_and_query_param(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bagdir", fmt="rosbag2", query=None, n=30)
    assert run(tmp_path, bag) == 2  # no query anywhere → clear error
    assert run(tmp_path, bag, "-p", "query:=car, person", "-p", "lia.enabled:=false") == 0
    res = json.loads((tmp_path / "r.json").read_text())
    assert {t["category_id"] for t in res} == {1} and len(res) == 12  # w/o LIA: new ids per segment


def test_replay_bad_inputs(tmp_path: Path, capsys) -> None:
    assert run(tmp_path, tmp_path / "missing.mcap") == 2
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap at all" * 10)
    assert run(tmp_path, tmp_path / "junk.mcap") == 2
    bag = write_bag(tmp_path / "in.mcap", n=20)
    assert run(tmp_path, bag, "-p", "image_topic:=/nope") == 2
    err = capsys.readouterr().err
    assert "/camera/image_raw" in err and "not in the bag" in err
    assert run(tmp_path, bag, "-p", "lia.tau_life:=3") == 2
    assert "tau_life" in capsys.readouterr().err
    assert run(tmp_path, bag, "-p", "lia.bogus:=1") == 2


def test_replay_changing_size_drops_and_reports(tmp_path: Path, capsys) -> None:
    bag = write_bag(tmp_path / "in.mcap", n=12, sizes=[(240, 320)] * 5 + [(100, 100)])
    assert run(tmp_path, bag) == 4
    assert "size changed" in capsys.readouterr().err
    res = json.loads((tmp_path / "r.json").read_text())
    with open_bag(tmp_path / "out.mcap") as r:
        assert r.message_count("/aerotrack/instances") == 10  # 2 of 12 frames dropped, counted
    assert all(len(t["segmentations"]) == 12 for t in res)


def test_replay_unmatched_detection_stamps(tmp_path: Path, capsys) -> None:
    bag = write_bag(tmp_path / "in.mcap", n=10, det_offset_ns=7)
    assert run(tmp_path, bag) == 5
    assert "matches an image stamp" in capsys.readouterr().err


def test_replay_truncated_bag_keeps_frames_before_the_damage(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "in.mcap", n=40)
    data = bag.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    assert run(tmp_path, tmp_path / "cut.mcap") == 3
    res = json.loads((tmp_path / "r.json").read_text())
    with open_bag(tmp_path / "out.mcap") as r:
        n_out = r.message_count("/aerotrack/instances")
    assert 5 <= n_out < 40 and all(len(t["segmentations"]) == n_out for t in res)
