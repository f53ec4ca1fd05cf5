"""HOTA family and IDF1 against TrackEval (the oracle) on randomised YouTube-VIS cases."""

from __future__ import annotations

import numpy as np
import pytest

from aerotrack_ros import rle
from aerotrack_ros.eval import evaluate
from aerotrack_ros.eval.synth import SynthConfig, make_synthetic

trackeval = pytest.importorskip("trackeval")
FIELDS = ("HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA")


def _dense(segs: list) -> list:
    return [None if s is None else rle.decode(s) for s in segs]


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def _oracle_data(gt: dict, results: list, vid: int, cat: int) -> dict:
    """TrackEval's data dict for one (video, category), built from decoded masks with numpy IoU."""
    length = next(v["length"] for v in gt["videos"] if v["id"] == vid)
    g_tracks = [_dense(a["segmentations"]) for a in gt["annotations"]
                if a["video_id"] == vid and a["category_id"] == cat]
    preds = [r for r in results if r["video_id"] == vid and r["category_id"] == cat]
    order = np.argsort([-r["score"] for r in preds], kind="mergesort")  # tracker tracks ordered by score
    p_tracks = [_dense(preds[i]["segmentations"]) for i in order]
    g_seen = [i for i, tr in enumerate(g_tracks) if any(m is not None for m in tr)]
    p_seen = [i for i, tr in enumerate(p_tracks) if any(m is not None for m in tr)]
    g_map = {i: k for k, i in enumerate(g_seen)}
    p_map = {i: k for k, i in enumerate(p_seen)}
    data = {"gt_ids": [], "tracker_ids": [], "similarity_scores": [], "num_timesteps": length,
            "num_gt_ids": len(g_seen), "num_tracker_ids": len(p_seen), "num_gt_dets": 0, "num_tracker_dets": 0}
    for t in range(length):
        gi = [i for i, tr in enumerate(g_tracks) if tr[t] is not None]
        pi = [i for i, tr in enumerate(p_tracks) if tr[t] is not None]
        data["gt_ids"].append(np.array([g_map[i] for i in gi], dtype=int))
        data["tracker_ids"].append(np.array([p_map[i] for i in pi], dtype=int))
        sim = np.array([[_iou(g_tracks[i][t], p_tracks[j][t]) for j in pi] for i in gi]).reshape(len(gi), len(pi))
        data["similarity_scores"].append(sim)
        data["num_gt_dets"] += len(gi)
        data["num_tracker_dets"] += len(pi)
    return data


def _oracle(gt: dict, results: list) -> dict[int, tuple[dict, dict]]:
    hota, ident, clear = trackeval.metrics.HOTA(), trackeval.metrics.Identity(), trackeval.metrics.CLEAR()
    out = {}
    for c in [c["id"] for c in gt["categories"]]:
        seqs = {v["id"]: _oracle_data(gt, results, v["id"], c) for v in gt["videos"]}
        h = {k: hota.eval_sequence(d) for k, d in seqs.items()}
        i = {k: ident.eval_sequence(d) for k, d in seqs.items()}
        i_comb = ident.combine_sequences(i)
        i_comb["IDSW"] = sum(int(clear.eval_sequence(d)["IDSW"]) for d in seqs.values())
        out[c] = (hota.combine_sequences(h), i_comb)
    return out


def _check(gt: dict, results: list) -> dict:
    mine = evaluate(gt, results)
    oracle = _oracle(gt, results)
    names = {c["id"]: c["name"] for c in gt["categories"]}
    for c, (h, i) in oracle.items():
        row = mine["per_category"][names[c]]
        if row["gt_tracks"] == 0 and row["pred_tracks"] == 0:
            continue
        for f in FIELDS:
            assert row[f] == pytest.approx(100.0 * float(np.mean(h[f])), abs=1e-6), (names[c], f)
        assert row["IDF1"] == pytest.approx(100.0 * float(i["IDF1"]), abs=1e-6), names[c]
        assert row["IDSW"] == i["IDSW"], names[c]  # TrackEval CLEAR's ID switches
        assert row["tracks_per_gt"] == (row["pred_tracks"] / row["gt_tracks"] if row["gt_tracks"] else None)
    return mine


CASES = {
    "switches_fragments": SynthConfig(n_videos=1, length=30, n_gt=6, n_fp=2, n_switches=3, p_fragment=0.1),
    "fp_tracks_empty_frames": SynthConfig(n_videos=2, length=20, n_gt=4, n_fp=6, empty_frames=5, jitter=1.0),
    "many_tracks": SynthConfig(n_videos=1, length=25, height=64, width=96, n_gt=25, n_fp=8, n_switches=5,
                               max_size=14.0, jitter=0.7, n_categories=3),
    "several_sequences": SynthConfig(n_videos=4, length=15, n_gt=5, n_fp=2, n_switches=2, n_categories=3),
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("seed", [0, 1])
def test_hota_matches_trackeval(name: str, seed: int) -> None:
    gt, results = make_synthetic(CASES[name], seed=seed)
    mine = _check(gt, results)
    assert 0.0 < mine["overall"]["HOTA"] < 100.0  # a real mixture of errors, not a degenerate case


def test_hota_empty_category_and_no_predictions() -> None:
    gt, results = make_synthetic(SynthConfig(n_videos=2, length=12, n_gt=4, n_categories=2), seed=3)
    gt["categories"].append({"id": 3, "name": "unused"})  # empty category: no GT, no predictions
    results = [r for r in results if r["category_id"] != 2]  # category 2 has GT but no predictions
    mine = _check(gt, results)
    assert mine["per_category"]["unused"]["gt_tracks"] == 0
    assert mine["per_category"]["unused"]["HOTA"] is None  # neither GT nor predictions: left out
    if mine["per_category"]["class2"]["gt_tracks"]:
        assert mine["per_category"]["class2"]["DetRe"] == 0.0


def test_hota_fp_only_category() -> None:
    gt, results = make_synthetic(SynthConfig(n_videos=1, length=10, n_gt=3, n_fp=0, n_categories=1), seed=5)
    gt["categories"].append({"id": 2, "name": "ghost"})
    results.append({"video_id": 1, "category_id": 2, "score": 0.5,
                    "segmentations": results[0]["segmentations"]})
    mine = _check(gt, results)
    assert mine["per_category"]["ghost"]["DetA"] == 0.0


def test_perfect_tracking_is_100() -> None:
    gt, _ = make_synthetic(SynthConfig(n_videos=2, length=15, n_gt=5), seed=7)
    results = [{"video_id": a["video_id"], "category_id": a["category_id"], "score": 0.9,
                "segmentations": a["segmentations"]} for a in gt["annotations"]]
    mine = _check(gt, results)
    for f in FIELDS + ("IDF1", "MaskJ", "mAP"):
        assert mine["overall"][f] == pytest.approx(100.0), f
