"""YouTube-VIS mAP, Mask J and GT-track weighting on hand-computed cases."""

from __future__ import annotations

import pytest

from aerotrack_ros.eval import evaluate
from aerotrack_ros.eval.boxmask import box_rle

H, W = 20, 40


def _segs(boxes: list) -> list:
    """Per-frame (x, y, w, h) box or None → RLE list."""
    return [None if b is None else box_rle(*b, H, W) for b in boxes]


def _gt(tracks: list[tuple[int, list]], n_frames: int, cats: tuple[str, ...] = ("car",), videos: int = 1) -> dict:
    """tracks: (category_id, boxes) in video 1 unless boxes is (video_id, boxes)."""
    anns = []
    for i, (cat, boxes) in enumerate(tracks):
        vid, boxes = boxes if isinstance(boxes, tuple) else (1, boxes)
        anns.append({"id": 10 + i, "video_id": vid, "category_id": cat, "segmentations": _segs(boxes)})
    return {"videos": [{"id": v, "length": n_frames, "width": W, "height": H} for v in range(1, videos + 1)],
            "categories": [{"id": k + 1, "name": n} for k, n in enumerate(cats)], "annotations": anns}


def _pred(cat: int, score: float, boxes: list, vid: int = 1) -> dict:
    return {"video_id": vid, "category_id": cat, "score": score, "segmentations": _segs(boxes)}


BOX = (0, 0, 10, 10)  # area 100
SHIFT4 = (4, 0, 10, 10)  # vs BOX: intersection 60, union 140


def test_perfect_is_100() -> None:
    gt = _gt([(1, [BOX, BOX, None]), (1, [None, (20, 5, 8, 8), (21, 5, 8, 8)])], 3)
    res = [_pred(1, 0.9, [BOX, BOX, None]), _pred(1, 0.8, [None, (20, 5, 8, 8), (21, 5, 8, 8)])]
    row = evaluate(gt, res)["per_category"]["car"]
    assert (row["mAP"], row["AP50"], row["AP75"]) == pytest.approx((100.0, 100.0, 100.0))


def test_video_iou_sums_over_frames_not_mean_of_frames() -> None:
    # frame 0: 60/140, frame 1: 100/100 → video IoU 160/240 = 0.667 (mean of frame IoUs would be 0.714)
    # matched at IoU thresholds 0.50, 0.55, 0.60, 0.65 → 4 of 10 thresholds with AP 1 → mAP 40
    gt = _gt([(1, [BOX, BOX])], 2)
    row = evaluate(gt, [_pred(1, 0.9, [SHIFT4, BOX])])["per_category"]["car"]
    assert row["mAP"] == pytest.approx(40.0)
    assert row["AP50"] == pytest.approx(100.0) and row["AP75"] == 0.0


def test_prediction_only_frames_enter_the_union() -> None:
    # GT 1 frame (100 px); prediction matches it and adds 2 frames alone → IoU 100 / 300 < 0.5 → AP 0
    gt = _gt([(1, [BOX, None, None])], 3)
    row = evaluate(gt, [_pred(1, 0.9, [BOX, BOX, BOX])])["per_category"]["car"]
    assert row["mAP"] == 0.0
    # ... one extra frame: 100 / 200 = 0.5 → matched at 0.50 only → mAP 10
    row = evaluate(gt, [_pred(1, 0.9, [BOX, BOX, None])])["per_category"]["car"]
    assert row["mAP"] == pytest.approx(10.0)


def test_duplicates_count_as_false_positives() -> None:
    # shifted duplicate with the higher score takes the GT at thresholds <= 0.65 (AP 1 there: TP first);
    # above 0.667 it is a FP ranked before the exact TP → precision 0.5 at recall 1 → AP 0.5 on 6 thresholds
    gt = _gt([(1, [BOX, BOX])], 2)
    res = [_pred(1, 0.9, [SHIFT4, BOX]), _pred(1, 0.8, [BOX, BOX])]
    assert evaluate(gt, res)["per_category"]["car"]["mAP"] == pytest.approx((4 * 1.0 + 6 * 0.5) * 10)
    # exact duplicates: the second copy is a FP after full recall → no AP loss
    res = [_pred(1, 0.9, [BOX, BOX]), _pred(1, 0.8, [BOX, BOX])]
    assert evaluate(gt, res)["per_category"]["car"]["mAP"] == pytest.approx(100.0)


def test_score_order_matters() -> None:
    gt = _gt([(1, [BOX, BOX]), (1, [(20, 5, 8, 8)] * 2)], 2)
    fp = [(30, 10, 6, 6)] * 2
    tps = [_pred(1, 0.7, [BOX, BOX]), _pred(1, 0.6, [(20, 5, 8, 8)] * 2)]
    # FP ranked first: precisions 0, 1/2, 2/3 → interpolated 2/3 at every recall point
    assert evaluate(gt, [_pred(1, 0.9, fp), *tps])["per_category"]["car"]["mAP"] == pytest.approx(200 / 3)
    # FP ranked last: precision 1 up to recall 1
    assert evaluate(gt, [_pred(1, 0.1, fp), *tps])["per_category"]["car"]["mAP"] == pytest.approx(100.0)


def test_ranking_pools_videos() -> None:
    # video 1: TP score 0.5; video 2: FP score 0.9 and TP score 0.4 → pooled order FP, TP, TP → 2/3
    gt = _gt([(1, (1, [BOX])), (1, (2, [BOX]))], 1, videos=2)
    res = [_pred(1, 0.5, [BOX], 1), _pred(1, 0.9, [(30, 10, 6, 6)], 2), _pred(1, 0.4, [BOX], 2)]
    assert evaluate(gt, res)["per_category"]["car"]["mAP"] == pytest.approx(200 / 3)


def test_max_100_detections_per_video() -> None:
    gt = _gt([(1, [BOX])], 1)
    fps = [_pred(1, 0.9, [(30, 10, 6, 6)]) for _ in range(100)]
    assert evaluate(gt, [*fps, _pred(1, 0.5, [BOX])])["per_category"]["car"]["mAP"] == 0.0  # 101st is cut
    assert evaluate(gt, [*fps[:99], _pred(1, 0.5, [BOX])])["per_category"]["car"]["mAP"] == pytest.approx(1.0)


def test_missing_category_and_gt_less_category() -> None:
    gt = _gt([(1, [BOX]), (2, [(20, 5, 8, 8)])], 1, cats=("car", "bus", "boat"))
    res = [_pred(1, 0.9, [BOX]), _pred(3, 0.9, [(30, 10, 6, 6)])]
    per = evaluate(gt, res)["per_category"]
    assert per["car"]["mAP"] == pytest.approx(100.0)
    # GT but no prediction: AP 0, Mask J undefined (no matched pair, as the released compute_mask_j_score)
    assert per["bus"]["mAP"] == 0.0 and per["bus"]["MaskJ"] is None and per["bus"]["mask_j_pairs"] == 0
    assert per["boat"]["mAP"] is None and per["boat"]["gt_tracks"] == 0  # no GT: undefined, weight 0


def test_overall_weights_categories_by_gt_tracks() -> None:
    # car: 3 GT tracks tracked perfectly; bus: 1 GT track missed → overall = (3*100 + 1*0) / 4
    car = [[(0, 0, 6, 6)], [(10, 0, 6, 6)], [(20, 0, 6, 6)]]
    gt = _gt([(1, b) for b in car] + [(2, [(30, 10, 6, 6)])], 1, cats=("car", "bus"))
    res = [_pred(1, 0.9, b) for b in car]
    m = evaluate(gt, res)
    assert m["per_category"]["car"]["gt_tracks"] == 3 and m["per_category"]["bus"]["gt_tracks"] == 1
    for key in ("HOTA", "DetA", "AssA", "mAP", "MaskJ", "IDF1"):
        assert m["per_category"]["car"][key] == pytest.approx(100.0), key
        # Mask J of bus is undefined (no matched pair) and so left out of the weighting, as evaluate.py
        assert m["overall"][key] == pytest.approx(100.0 if key == "MaskJ" else 75.0), key
    assert m["overall"]["gt_tracks"] == 4


def test_crowd_gt_tracks_do_not_weight_overall() -> None:
    # car: 1 GT track found + 2 crowd tracks; bus: 1 GT track missed → weights car 1, bus 1 (not 3, 1)
    gt = _gt([(1, [(0, 0, 6, 6)]), (1, [(10, 0, 6, 6)]), (1, [(20, 0, 6, 6)]), (2, [(30, 10, 6, 6)])], 1,
             cats=("car", "bus"))
    gt["annotations"][1]["iscrowd"] = gt["annotations"][2]["iscrowd"] = 1
    m = evaluate(gt, [_pred(1, 0.9, [(0, 0, 6, 6)])])
    car = m["per_category"]["car"]
    assert (car["gt_tracks"], car["crowd_gt_tracks"], m["overall"]["gt_tracks"]) == (1, 2, 2)
    assert car["mAP"] == pytest.approx(100.0) and car["MaskJ"] == pytest.approx(100.0)
    assert m["overall"]["mAP"] == pytest.approx(50.0)


def test_mask_j_counts_missing_frames_as_zero() -> None:
    # track A: IoU 60/140 on frame 0, no prediction on frame 1 → J = (3/7 + 0) / 2; track B perfect: J = 1
    gt = _gt([(1, [BOX, BOX]), (1, [(20, 5, 8, 8)] * 2)], 2)
    res = [_pred(1, 0.9, [SHIFT4, None]), _pred(1, 0.8, [(20, 5, 8, 8)] * 2)]
    row = evaluate(gt, res)["per_category"]["car"]
    assert row["MaskJ"] == pytest.approx(100 * ((3 / 7) / 2 + 1.0) / 2)


def test_crowd_gt_matches_are_ignored() -> None:
    # dets on a crowd GT region are neither TP nor FP, a crowd region may absorb several dets, and an
    # unmatched crowd GT does not lower recall (YTVOSeval's gtIg / dtIg)
    crowd = (20, 5, 8, 8)
    gt = _gt([(1, [BOX]), (1, [crowd])], 1)
    gt["annotations"][1]["iscrowd"] = 1
    res = [_pred(1, 0.9, [crowd]), _pred(1, 0.85, [crowd]), _pred(1, 0.5, [BOX])]
    assert evaluate(gt, res)["per_category"]["car"]["mAP"] == pytest.approx(100.0)
    assert evaluate(gt, res[2:])["per_category"]["car"]["mAP"] == pytest.approx(100.0)
    gt["annotations"][1]["iscrowd"] = 0  # a normal GT: the duplicate is a FP ranked before the last TP
    assert evaluate(gt, res)["per_category"]["car"]["mAP"] == pytest.approx((51 * 1.0 + 50 * 2 / 3) / 101 * 100)
    assert evaluate(gt, res[2:])["per_category"]["car"]["mAP"] == pytest.approx(51 / 101 * 100)
