"""Bounded work: NMS of many candidates keeps memory O(n) and gives exactly the result of the full NMS, then
the top ``max_detections`` (the released code's order); a frame with 10,000 detections replays."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from test_embedded_pair import make_clip

from aerotrack_ros.bag import BagWriter, make_detections_msg, make_image_msg, open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.boxes import box_iou_matrix
from aerotrack_ros.core.recognizer import RecognizerConfig, nms, postprocess
from aerotrack_ros.core.types import Detection


def full_nms(boxes: np.ndarray, scores: np.ndarray, thr: float) -> np.ndarray:
    """The earlier implementation (n × n IoU matrix first), as the reference."""
    order = np.argsort(-scores, kind="stable")
    if len(order) == 0:
        return order
    iou = box_iou_matrix(boxes[order], boxes[order])
    suppressed = np.zeros(len(order), dtype=bool)
    keep = []
    for i in range(len(order)):
        if not suppressed[i]:
            keep.append(i)
            suppressed |= iou[i] > thr
    return order[np.asarray(keep, dtype=np.int64)]


def candidates(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 300, (n, 2))
    wh = rng.uniform(2, 60, (n, 2))
    scores = np.round(rng.uniform(0, 1, n), 2)  # many ties: the stable order must match too
    return np.hstack([xy, xy + wh]), scores


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("thr", [0.0, 0.25, 0.5, 0.9])
def test_lazy_nms_equals_the_full_matrix_nms(seed: int, thr: float) -> None:
    boxes, scores = candidates(400, seed)
    ref = full_nms(boxes, scores, thr)
    assert np.array_equal(nms(boxes, scores, thr), ref)
    for k in (0, 1, 7, 80, 10_000):
        assert np.array_equal(nms(boxes, scores, thr, k), ref[:k])


def test_postprocess_of_20000_candidates_is_bounded_and_unchanged() -> None:
    boxes, scores = candidates(20_000, 1)
    cands = [Detection(tuple(map(float, b)), "car", float(s)) for b, s in zip(boxes, scores)]
    cfg = RecognizerConfig(score_threshold=0.1, nms_iou=0.25, max_detections=80, budget=60)
    tracemalloc.start()
    prompts, rejected = postprocess(cands, cfg, (400, 400))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 64 * 2**20, f"{peak / 2**20:.0f} MiB"  # the n x n matrix alone would be 3.2 GB
    assert rejected == 0 and len(prompts) == 60
    assert [p.score for p in prompts] == sorted((p.score for p in prompts), reverse=True)
    # no two prompts overlap above nms_iou
    b = np.array([p.box for p in prompts])
    iou = box_iou_matrix(b, b)
    assert (iou[np.triu_indices(len(b), 1)] <= 0.25).all()


def test_a_frame_with_10000_detections_replays(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    frames, _ = make_clip()
    boxes, scores = candidates(10_000, 2)
    dets = [Detection(tuple(map(float, b)), "car", float(s)) for b, s in zip(boxes, scores)]
    bag = tmp_path / "many.mcap"
    with BagWriter(bag) as w:
        ts = w.typestore
        w.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        w.add_topic("/detections", "vision_msgs/msg/Detection2DArray")
        for i in range(1):
            stamp = 1_000_000_000 + i * 33_333_333
            w.write("/camera/image_raw", stamp, make_image_msg(ts, frames[i], stamp, "cam"))
            w.write("/detections", stamp + 1, make_detections_msg(ts, dets, stamp))
    out = tmp_path / "o.mcap"
    code = replay_main([str(bag), "-o", str(out), "--ytvis", str(tmp_path / "r.json"), "--no-progress",
                        "-p", "query:=car", "-p", "recognizer.budget:=25"])
    assert code == 0, capsys.readouterr().err
    with open_bag(out) as r:
        det_msgs = [m.msg for m in r.messages(["/aerotrack/detections"])]
    assert det_msgs and len(det_msgs[0].detections) == 25
