"""HOTA family exactly as TrackEval's ``metrics.HOTA`` (plus its Identity metric for IDF1).

Re-implemented (numpy + scipy) rather than imported so the package does not depend on trackeval;
the formulas, thresholds and tie-breaking follow TrackEval line by line and are checked against it
in test/test_eval_hota.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

ALPHAS = np.arange(0.05, 0.99, 0.05)  # TrackEval's array_labels: 0.05 ... 0.95 (19)
EPS = np.finfo("float").eps
HOTA_FIELDS = ("HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA")


@dataclass
class SeqData:
    """One sequence restricted to one category, TrackEval's data dict: contiguous ids per frame."""

    gt_ids: list[np.ndarray]
    tracker_ids: list[np.ndarray]
    similarity: list[np.ndarray]  # (len(gt_ids[t]), len(tracker_ids[t]))
    num_gt_ids: int
    num_tracker_ids: int

    @property
    def num_gt_dets(self) -> int:
        return int(sum(len(g) for g in self.gt_ids))

    @property
    def num_tracker_dets(self) -> int:
        return int(sum(len(p) for p in self.tracker_ids))


def _zeros() -> dict[str, np.ndarray]:
    res = {f: np.zeros(len(ALPHAS)) for f in HOTA_FIELDS + ("HOTA_TP", "HOTA_FN", "HOTA_FP")}
    return res


def hota_sequence(d: SeqData) -> dict[str, np.ndarray]:
    """TrackEval ``HOTA.eval_sequence`` on one sequence/category."""
    res = _zeros()
    n_a = len(ALPHAS)
    if d.num_tracker_dets == 0 or d.num_gt_dets == 0:
        res["HOTA_FN" if d.num_tracker_dets == 0 else "HOTA_FP"] = np.full(
            n_a, float(d.num_gt_dets if d.num_tracker_dets == 0 else d.num_tracker_dets))
        res["LocA"] = np.ones(n_a)
        return res
    potential = np.zeros((d.num_gt_ids, d.num_tracker_ids))
    gt_count = np.zeros((d.num_gt_ids, 1))
    tr_count = np.zeros((1, d.num_tracker_ids))
    for g, p, sim in zip(d.gt_ids, d.tracker_ids, d.similarity):
        denom = sim.sum(0)[np.newaxis, :] + sim.sum(1)[:, np.newaxis] - sim
        sim_iou = np.zeros_like(sim)
        ok = denom > 0 + EPS
        sim_iou[ok] = sim[ok] / denom[ok]
        potential[g[:, np.newaxis], p[np.newaxis, :]] += sim_iou
        gt_count[g] += 1
        tr_count[0, p] += 1
    global_score = potential / (gt_count + tr_count - potential)
    matches = np.zeros((n_a, d.num_gt_ids, d.num_tracker_ids))
    thresholds = ALPHAS[:, None] - EPS
    for g, p, sim in zip(d.gt_ids, d.tracker_ids, d.similarity):
        if len(g) == 0 or len(p) == 0:
            res["HOTA_FP" if len(g) == 0 else "HOTA_FN"] += len(p) if len(g) == 0 else len(g)
            continue
        score = global_score[g[:, np.newaxis], p[np.newaxis, :]] * sim
        rows, cols = linear_sum_assignment(-score)
        s = sim[rows, cols]
        ok = s[None, :] >= thresholds  # (alpha, match)
        n = ok.sum(1)
        res["HOTA_TP"] += n
        res["HOTA_FN"] += len(g) - n
        res["HOTA_FP"] += len(p) - n
        res["LocA"] += (ok * s[None, :]).sum(1)
        a_idx, m_idx = np.nonzero(ok)
        np.add.at(matches, (a_idx, g[rows[m_idx]], p[cols[m_idx]]), 1)
    tp = np.maximum(1, res["HOTA_TP"])
    ass_a = matches / np.maximum(1, gt_count + tr_count - matches)
    res["AssA"] = np.sum(matches * ass_a, axis=(1, 2)) / tp
    res["AssRe"] = np.sum(matches * (matches / np.maximum(1, gt_count)), axis=(1, 2)) / tp
    res["AssPr"] = np.sum(matches * (matches / np.maximum(1, tr_count)), axis=(1, 2)) / tp
    res["LocA"] = np.maximum(1e-10, res["LocA"]) / np.maximum(1e-10, res["HOTA_TP"])
    return _final(res)


def _final(res: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    tp, fn, fp = res["HOTA_TP"], res["HOTA_FN"], res["HOTA_FP"]
    res["DetRe"] = tp / np.maximum(1, tp + fn)
    res["DetPr"] = tp / np.maximum(1, tp + fp)
    res["DetA"] = tp / np.maximum(1, tp + fn + fp)
    res["HOTA"] = np.sqrt(res["DetA"] * res["AssA"])
    return res


def hota_combine(all_res: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """TrackEval ``HOTA.combine_sequences``: sums of TP/FN/FP, TP-weighted association and LocA."""
    zero = np.zeros(len(ALPHAS))  # no sequence: TrackEval's empty sums (LocA = 1e-10 / 1e-10 = 1)
    res = {f: sum((r[f] for r in all_res), zero) for f in ("HOTA_TP", "HOTA_FN", "HOTA_FP")}
    for f in ("AssRe", "AssPr", "AssA"):
        res[f] = sum((r[f] * r["HOTA_TP"] for r in all_res), zero) / np.maximum(1.0, res["HOTA_TP"])
    loca = sum((r["LocA"] * r["HOTA_TP"] for r in all_res), zero)
    res["LocA"] = np.maximum(1e-10, loca) / np.maximum(1e-10, res["HOTA_TP"])
    return _final(res)


def identity_counts(d: SeqData, threshold: float = 0.5) -> np.ndarray:
    """TrackEval ``Identity``: (IDTP, IDFN, IDFP) of the best one-to-one id matching at IoU >= threshold."""
    n_gt, n_tr = d.num_gt_dets, d.num_tracker_dets
    if n_gt == 0 or n_tr == 0:
        return np.array([0.0, float(n_gt), float(n_tr)])
    potential = np.zeros((d.num_gt_ids, d.num_tracker_ids))
    for g, p, sim in zip(d.gt_ids, d.tracker_ids, d.similarity):
        r, c = np.nonzero(sim >= threshold)
        np.add.at(potential, (g[r], p[c]), 1)
    rows, cols = linear_sum_assignment(-potential)
    idtp = float(potential[rows, cols].sum())
    return np.array([idtp, n_gt - idtp, n_tr - idtp])


def idf1(counts: np.ndarray) -> float:
    """IDF1 = 2 IDTP / (2 IDTP + IDFN + IDFP), TrackEval's denominator guard."""
    idtp, idfn, idfp = counts
    return float(idtp / np.maximum(1.0, idtp + 0.5 * idfn + 0.5 * idfp))


def id_switches(d: SeqData, threshold: float = 0.5) -> int:
    """TrackEval ``CLEAR`` IDSW: per frame a Hungarian match at IoU >= threshold that prefers each GT id's
    match of the previous frame; a switch is a GT id matched to another tracker id than its last match."""
    prev_id = np.full(d.num_gt_ids, np.nan)  # last tracker id matched to each GT id
    prev_step = np.full(d.num_gt_ids, np.nan)  # tracker id matched on the previous frame with a match
    switches = 0
    for g, p, sim in zip(d.gt_ids, d.tracker_ids, d.similarity):
        if len(g) == 0 or len(p) == 0:
            continue
        score = 1000.0 * (p[np.newaxis, :] == prev_step[g[:, np.newaxis]]) + sim
        score[sim < threshold - EPS] = 0
        rows, cols = linear_sum_assignment(-score)
        ok = score[rows, cols] > 0 + EPS
        mg, mt = g[rows[ok]], p[cols[ok]]
        before = prev_id[mg]
        switches += int(np.sum(~np.isnan(before) & (mt != before)))
        prev_step[:] = np.nan
        prev_step[mg] = mt
        prev_id[mg] = mt
    return switches
