"""The mask-quality harness (benchmarks/quality_harness.py) on a UAVDT render: it runs exactly what
aerotrack-replay runs (the shared bag input, aerotrack_ros.bag_input), recorded queries included."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from test_sim_uavdt import FRAMES, generate, write_mot

from aerotrack_ros.bag import (
    BagWriter,
    detections_from_msg,
    image_to_rgb,
    make_detections_msg,
    make_image_msg,
    make_string_msg,
    open_bag,
    stamp_to_ns,
)
from aerotrack_ros.bag.names import DETECTIONS_TYPE, IMAGE_TYPE, STRING_TYPE, gt_beside
from aerotrack_ros.cli.replay import main as replay_main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from quality_harness import measure


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("uavdt")
    bag, _ = generate(tmp, write_mot(tmp / "M9999_gt_whole.txt"), "scene", "--smooth", "1", "--camera", "static")
    return bag


def cli_results(tmp_path: Path, bag: Path) -> list[dict]:
    out = tmp_path / f"{bag.stem}.json"
    assert replay_main([str(bag), "--output", str(tmp_path / "o.mcap"), "--ytvis", str(out), "--no-progress"]) == 0
    return json.loads(out.read_text())


def test_replay_reads_the_bag_and_the_ideal_segmenter_scores_100(tmp_path: Path, scene: Path) -> None:
    cli = cli_results(tmp_path, scene)
    assert cli and all(len(t["segmentations"]) == FRAMES for t in cli)
    r = measure(scene, gt_beside(scene))
    assert r["results"] == cli  # the harness runs exactly what aerotrack-replay runs
    assert r["scripted_replays_ours"] is True
    # no misses, no jitter, every target present from frame 0: the oracle is perfect, ours is not
    assert r["metrics"]["ideal"]["all"]["HOTA"] == pytest.approx(100.0)
    assert r["metrics"]["ideal"]["all"]["LocA"] == pytest.approx(100.0)
    assert r["metrics"]["gt_masks"]["all"]["HOTA"] == pytest.approx(100.0)
    ours = r["metrics"]["ours"]["all"]
    assert 0 < ours["HOTA"] < 100 and ours["LocA"] < 100
    assert r["ratio_ours_ideal"]["all"]["HOTA"] == pytest.approx(ours["HOTA"] / 100.0, abs=1e-4)
    seg = r["segments"]
    assert seg["all"]["pairs"] == 8 == seg["small"]["pairs"] + seg["large"]["pairs"]  # 4 targets x 2 keyframes
    assert seg["small"]["pairs"] == 2  # the ~77 px car, at both keyframes
    assert 0.3 < seg["all"]["keyframe_iou_mean"] < 1.0
    assert len(seg["all"]["by_age"]["iou_alive"]) == 25 and seg["all"]["by_age"]["survival"][0] == 1.0
    assert set(r["metrics"]["ideal"]) >= {"all", "small", "large"}


def with_queries(src: Path, out: Path, first: str, later: str, after_image: int) -> Path:
    """``src`` with its query replaced by ``first`` and a second query ``later`` recorded after image
    ``after_image`` (0-based)."""
    with open_bag(src) as r, BagWriter(out) as w:
        ts = w.typestore
        for topic, ty in (("/aerotrack/query", STRING_TYPE), ("/camera/image_raw", IMAGE_TYPE),
                          ("/detections", DETECTIONS_TYPE)):
            w.add_topic(topic, ty)
        n = 0
        for m in r.messages(["/aerotrack/query", "/camera/image_raw", "/detections"]):
            if m.topic == "/aerotrack/query":
                w.write(m.topic, m.log_time_ns, make_string_msg(ts, first))
            elif m.topic == "/detections":
                stamp, dets = detections_from_msg(m.msg)
                w.write(m.topic, m.log_time_ns, make_detections_msg(ts, dets, stamp))
            else:
                h = m.msg.header
                w.write(m.topic, m.log_time_ns, make_image_msg(ts, image_to_rgb(m.msg), stamp_to_ns(h.stamp), h.frame_id))
                if n == after_image:
                    w.write("/aerotrack/query", m.log_time_ns + 1, make_string_msg(ts, later))
                n += 1
    gt_beside(out).write_text(gt_beside(src).read_text())
    return out


def test_a_recorded_query_change_applies_where_replay_applies_it(tmp_path: Path, scene: Path) -> None:
    """"car, truck" recorded after image 28: replay stages it on image 29, after the last keyframe (25) of
    the 40 frames, so no truck is ever tracked. The harness once staged a query as soon as it read it, 8
    images early (image 21: the keyframe at 25 tracked the truck); now it stages as replay does, and the
    scripted runs apply it at the same frame."""
    bag = with_queries(scene, tmp_path / "late_truck.mcap", "car", "car, truck", after_image=28)
    cli = cli_results(tmp_path, bag)
    assert cli and {t["category_id"] for t in cli} == {1}  # phrases in query order: car 1, truck 2
    r = measure(bag, gt_beside(bag))
    assert r["results"] == cli
    assert r["scripted_replays_ours"] is True
