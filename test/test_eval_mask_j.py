"""Mask J and the overall weighting against a plain-Python transcription of the paper's released code.

``_released`` restates ``compute_mask_j_score`` (metrics.py), ``compute_per_category_stats`` and the
GT-track-weighted overall of ``evaluate.py``'s summary table, on decoded masks with numpy IoU and a
brute-force assignment: no code shared with aerotrack_ros.eval.
"""

from __future__ import annotations

import itertools
import random

import numpy as np
import pytest

from aerotrack_ros import rle
from aerotrack_ros.eval import evaluate
from aerotrack_ros.eval.synth import SynthConfig, make_synthetic


def _iou(a: np.ndarray | None, b: np.ndarray | None) -> float:
    if a is None or b is None:
        return 0.0
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def _track_mean_iou(gt_masks: list, pred_masks: list) -> float:
    """_track_mean_iou: mean IoU over the frames where GT has a mask; no prediction there, or a GT
    frame past the prediction's length, counts 0."""
    vals = []
    for f, g in enumerate(gt_masks):
        if g is None:
            continue
        vals.append(_iou(g, pred_masks[f]) if f < len(pred_masks) and pred_masks[f] is not None else 0.0)
    return sum(vals) / len(vals) if vals else 0.0


def _best_assignment(mat: list[list[float]]) -> list[tuple[int, int]]:
    """Maximum-total one-to-one matching of min(G, P) pairs, by enumeration (small cases only)."""
    n_g, n_p = len(mat), len(mat[0])
    best, best_pairs = -1.0, []
    if n_g <= n_p:
        for cols in itertools.permutations(range(n_p), n_g):
            total = sum(mat[r][c] for r, c in enumerate(cols))
            if total > best + 1e-12:
                best, best_pairs = total, list(enumerate(cols))
    else:
        for rows in itertools.permutations(range(n_g), n_p):
            total = sum(mat[r][c] for c, r in enumerate(rows))
            if total > best + 1e-12:
                best, best_pairs = total, [(r, c) for c, r in enumerate(rows)]
    return best_pairs


def _released_pairs(gt: dict, results: list) -> dict[int, list[float]]:
    """compute_mask_j_score's cat_j: category id → J of every matched pair (all videos)."""
    dec = {id(a): [None if s is None else rle.decode(s) for s in a["segmentations"]]
           for a in [*gt["annotations"], *results]}
    gt_groups: dict = {}
    for a in gt["annotations"]:
        if a.get("iscrowd", 0) == 1:
            continue
        gt_groups.setdefault((a["video_id"], a["category_id"]), []).append(a)
    pred_groups: dict = {}
    for p in results:
        pred_groups.setdefault((p["video_id"], p["category_id"]), []).append(p)
    cat_j: dict[int, list[float]] = {}
    for key in set(gt_groups) | set(pred_groups):
        gts, preds = gt_groups.get(key, []), pred_groups.get(key, [])
        cat_j.setdefault(key[1], [])
        if not gts or not preds:
            continue
        mat = [[_track_mean_iou(dec[id(g)], dec[id(p)]) for p in preds] for g in gts]
        cat_j[key[1]].extend(mat[r][c] for r, c in _best_assignment(mat))
    return cat_j


def _released(gt: dict, results: list) -> tuple[dict[int, float | None], float | None, dict[int, int]]:
    """(per-category J in %, overall weighted J in %, non-crowd GT tracks per category)."""
    cat_j = _released_pairs(gt, results)
    per_cat = {c: (100.0 * sum(v) / len(v) if v else None) for c, v in cat_j.items()}
    gt_counts: dict[int, int] = {}
    for a in gt["annotations"]:
        if a.get("iscrowd", 0) == 0:
            gt_counts[a["category_id"]] = gt_counts.get(a["category_id"], 0) + 1
    pred_counts: dict[int, int] = {}
    for p in results:
        pred_counts[p["category_id"]] = pred_counts.get(p["category_id"], 0) + 1
    total, weight = 0.0, 0
    for c in sorted(x["id"] for x in gt["categories"]):
        n_gt = gt_counts.get(c, 0)
        if n_gt == 0 and pred_counts.get(c, 0) == 0:
            continue
        if per_cat.get(c) is not None:
            total += per_cat[c] * n_gt
            weight += n_gt
    return per_cat, (total / weight if weight else None), gt_counts


def _case(seed: int) -> tuple[dict, list]:
    rng = random.Random(seed)
    cfg = SynthConfig(n_videos=rng.randint(1, 3), length=rng.randint(6, 14), n_gt=rng.randint(2, 5),
                      n_fp=rng.randint(0, 3), n_categories=rng.randint(1, 3), p_fragment=0.1,
                      n_switches=rng.randint(0, 2), p_miss=0.2, p_wrong_category=0.15)
    gt, results = make_synthetic(cfg, seed=seed)
    for a in gt["annotations"]:
        if rng.random() < 0.2:
            a["iscrowd"] = 1
    # a few predictions far from everything: matched pairs with J = 0 when they take a spare GT track
    for _ in range(rng.randint(0, 2)):
        vid = rng.randint(1, cfg.n_videos)
        far = rle.encode(np.pad(np.ones((2, 2), bool), ((0, cfg.height - 2), (cfg.width - 2, 0))))
        results.append({"video_id": vid, "category_id": rng.randint(1, cfg.n_categories), "score": 0.01,
                        "segmentations": [far if t % 2 else None for t in range(cfg.length)]})
    if rng.random() < 0.3:  # a category with GT and no prediction at all
        drop = rng.randint(1, cfg.n_categories)
        results = [r for r in results if r["category_id"] != drop]
    gt["categories"].append({"id": cfg.n_categories + 1, "name": "empty"})  # neither GT nor predictions
    return gt, results


@pytest.mark.parametrize("seed", range(12))
def test_mask_j_matches_released_transcription(seed: int) -> None:
    gt, results = _case(seed)
    per_cat, overall, gt_counts = _released(gt, results)
    mine = evaluate(gt, results)
    for c in gt["categories"]:
        row = mine["per_category"][c["name"]]
        assert row["gt_tracks"] == gt_counts.get(c["id"], 0), c["name"]
        expected = per_cat.get(c["id"])
        if expected is None:
            assert row["MaskJ"] is None, c["name"]
        else:
            assert row["MaskJ"] == pytest.approx(expected, abs=1e-9), c["name"]
    if overall is None:
        assert mine["overall"]["MaskJ"] is None
    else:
        assert mine["overall"]["MaskJ"] == pytest.approx(overall, abs=1e-9)


def test_cases_exercise_zero_pairs_crowd_and_missing_categories() -> None:
    """The random cases above really contain what the old code got wrong (not a degenerate suite)."""
    zero_pairs = crowd = undefined = 0
    for seed in range(12):
        gt, results = _case(seed)
        crowd += sum(a.get("iscrowd", 0) for a in gt["annotations"])
        pairs = _released_pairs(gt, results)
        zero_pairs += sum(v == 0.0 for vals in pairs.values() for v in vals)
        undefined += sum(not vals for vals in pairs.values())
        mine = evaluate(gt, results)
        assert sum(r["mask_j_pairs"] for r in mine["per_category"].values()) == sum(map(len, pairs.values()))
    assert crowd > 0 and undefined > 0 and zero_pairs > 0


def test_zero_j_pair_counts() -> None:
    """One GT track, two predictions, the better one matched; and a GT track left with only a far
    prediction is matched to it with J = 0, which halves the category's Mask J (the old code dropped it)."""
    h, w = 20, 20
    box = np.zeros((h, w), bool)
    box[2:8, 2:8] = True
    other = np.zeros((h, w), bool)
    other[12:18, 12:18] = True
    far = np.zeros((h, w), bool)
    far[0:2, 18:20] = True
    seg = [rle.encode(box)] * 2
    gt = {"videos": [{"id": 1, "length": 2, "width": w, "height": h}], "categories": [{"id": 1, "name": "car"}],
          "annotations": [{"id": 1, "video_id": 1, "category_id": 1, "segmentations": seg},
                          {"id": 2, "video_id": 1, "category_id": 1, "segmentations": [rle.encode(other)] * 2}]}
    res = [{"video_id": 1, "category_id": 1, "score": 0.9, "segmentations": seg},
           {"video_id": 1, "category_id": 1, "score": 0.5, "segmentations": [rle.encode(far), None]}]
    row = evaluate(gt, res)["per_category"]["car"]
    assert row["mask_j_pairs"] == 2
    assert row["MaskJ"] == pytest.approx(50.0)
    assert _released(gt, res)[0][1] == pytest.approx(50.0)
