"""Frames with 1,000 masks each evaluate (pycocotools' area() overflowed at >= 256 RLEs per call).

The scene is built so that every number has a closed form: 1,000 GT boxes of 5x5 px, one per 8x8
cell of a 200x320 image, each tracked by one prediction shifted by s px to the right (s = 0, 1, 2:
IoU 1, 20/30, 15/35) in every frame, plus nothing else. The expected HOTA family, Mask J and mAP
are computed below from those IoUs alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from aerotrack_ros.eval.boxmask import box_rle
from aerotrack_ros.eval.cli import main
from aerotrack_ros.eval.hota import ALPHAS

H, W, CELL, SIZE, FRAMES = 200, 320, 8, 5, 2
N = (H // CELL) * (W // CELL)  # 1,000 tracks
IOU = {0: 1.0, 1: 20 / 30, 2: 15 / 35}  # 5x5 box vs the same box shifted by s px
TOP = {0: 53, 1: 42, 2: 5}  # shifts of the 100 best-scored predictions (YouTube-VIS keeps 100 per video)
COUNTS = {0: 400, 1: 350, 2: 250}


def _scene() -> tuple[dict, list, np.ndarray]:
    # shift per prediction, in score order: the 100 kept first (53 x s0, 42 x s1, 5 x s2), then the rest
    order = [0] * TOP[0] + [1] * TOP[1] + [2] * TOP[2]
    order += [s for s in (0, 1, 2) for _ in range(COUNTS[s] - TOP[s])]
    cells = [(r * CELL, c * CELL) for r in range(H // CELL) for c in range(W // CELL)]
    gt = {"videos": [{"id": 1, "length": FRAMES, "width": W, "height": H}],
          "categories": [{"id": 1, "name": "car"}], "annotations": []}
    results = []
    for k, ((y, x), s) in enumerate(zip(cells, order)):
        gt["annotations"].append({"id": k + 1, "video_id": 1, "category_id": 1, "iscrowd": 0,
                                  "segmentations": [box_rle(x, y, SIZE, SIZE, H, W)] * FRAMES})
        results.append({"video_id": 1, "category_id": 1, "score": 1.0 - k / (2 * N),
                        "segmentations": [box_rle(x + s, y, SIZE, SIZE, H, W)] * FRAMES})
    return gt, results, np.array(order)


def _expected(shifts: np.ndarray) -> dict[str, float]:
    iou = np.array([IOU[s] for s in shifts])
    # HOTA: each GT box overlaps only its own prediction, so at every alpha the matches are the pairs
    # with IoU >= alpha, the same pairs in both frames (AssA = 1 where there is a match).
    det_a, ass_a, loc_a = [], [], []
    for a in ALPHAS:
        ok = iou >= a - np.finfo(float).eps
        tp = FRAMES * ok.sum()
        det_a.append(tp / (tp + 2 * FRAMES * (N - ok.sum())))
        ass_a.append(1.0 if tp else 0.0)
        loc_a.append(iou[ok].mean() if ok.any() else 1.0)
    det_a, ass_a = np.array(det_a), np.array(ass_a)
    # mAP: the 100 kept detections, score order; video IoU = per-frame IoU (same masks each frame).
    # At threshold t the TPs (IoU >= t) all rank above the FPs, so precision is 1 up to recall
    # n_t / 1000 and the 101-point AP counts the recall points r <= n_t / 1000.
    kept = iou[:100]
    aps = []
    for t in np.linspace(0.5, 0.95, 10):
        n_t = int((kept >= t).sum())
        aps.append(sum(1 for r in range(101) if r / 100 <= n_t / N) / 101)
    return {"HOTA": 100 * float(np.mean(np.sqrt(det_a * ass_a))), "DetA": 100 * float(det_a.mean()),
            "AssA": 100 * float(ass_a.mean()), "LocA": 100 * float(np.mean(loc_a)),
            "MaskJ": 100 * float(iou.mean()), "mAP": 100 * float(np.mean(aps))}


def test_thousand_masks_per_frame(tmp_path: Path) -> None:
    gt, results, shifts = _scene()
    assert len(gt["annotations"]) == N == 1000
    assert np.bincount(shifts).tolist() == [COUNTS[0], COUNTS[1], COUNTS[2]]
    g, r, out = tmp_path / "gt.json", tmp_path / "res.json", tmp_path / "m.json"
    g.write_text(json.dumps(gt))
    r.write_text(json.dumps(results))
    assert main(["--gt", str(g), "--results", str(r), "--json", str(out)]) == 0  # through the CLI
    row = json.loads(out.read_text())["per_category"]["car"]
    exp = _expected(shifts)
    assert exp["mAP"] == pytest.approx((4 * 10 + 6 * 6) / 101 * 10)  # 95 TPs at t <= 0.65, 53 above
    for key, value in exp.items():
        assert row[key] == pytest.approx(value, abs=1e-9), key
    assert row["gt_tracks"] == row["pred_tracks"] == 1000 and row["mask_j_pairs"] == 1000
