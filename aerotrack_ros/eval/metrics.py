"""All AeroVIS metrics per category and overall (GT-track weighted), values in percent."""

from __future__ import annotations

import logging

import numpy as np

from aerotrack_ros.eval.hota import (
    HOTA_FIELDS,
    SeqData,
    hota_combine,
    hota_sequence,
    id_switches,
    identity_counts,
    idf1,
)
from aerotrack_ros.eval.io import EvalData
from aerotrack_ros.eval.mask_j import category_j, matched_j
from aerotrack_ros.eval.similarity import VideoSim, video_similarity
from aerotrack_ros.eval.vis_map import accumulate, ap_summary, evaluate_video, video_ious

LOG = logging.getLogger(__name__)
WEIGHTED_KEYS = HOTA_FIELDS + ("mAP", "AP50", "AP75", "MaskJ", "IDF1")


def seq_data(vs: VideoSim, cat: int) -> SeqData:
    """TrackEval-style data of one video restricted to category ``cat`` (ids contiguous over tracks seen)."""
    g_sel = vs.gt_cat == cat
    p_sel = vs.pr_cat == cat
    g_local = np.cumsum(g_sel & (vs.gt_frames > 0)) - 1
    p_seen = np.zeros(len(vs.pr_cat), dtype=bool)
    for f in vs.frames:
        p_seen[f.pr_idx] = True
    p_local = np.cumsum(p_sel & p_seen) - 1
    gt_ids, tr_ids, sims = [], [], []
    for f in vs.frames:
        rows = np.flatnonzero(g_sel[f.gt_idx])
        cols = np.flatnonzero(p_sel[f.pr_idx])
        gt_ids.append(g_local[f.gt_idx[rows]])
        tr_ids.append(p_local[f.pr_idx[cols]])
        sims.append(f.iou[np.ix_(rows, cols)])
    return SeqData(gt_ids, tr_ids, sims, int((g_sel & (vs.gt_frames > 0)).sum()), int((p_sel & p_seen).sum()))


def _weighted(per_cat: dict[str, dict], key: str) -> float | None:
    pairs = [(v["gt_tracks"], v[key]) for v in per_cat.values() if v["gt_tracks"] > 0 and v[key] is not None]
    total = sum(w for w, _ in pairs)
    return float(sum(w * x for w, x in pairs) / total) if total > 0 else None


def compute(data: EvalData) -> dict:
    """Metrics of validated data: {"per_category": {name: {...}}, "overall": {...}}."""
    cats = list(data.categories)
    hota_res: dict[int, list] = {c: [] for c in cats}
    id_counts = {c: np.zeros(3) for c in cats}
    idsw = dict.fromkeys(cats, 0)
    map_evals: dict[int, list] = {c: [] for c in cats}
    j_vals: dict[int, list] = {c: [] for c in cats}
    for vid in sorted(data.videos):
        gt, preds = data.gt[vid], data.preds[vid]
        vs = video_similarity(gt, preds, data.videos[vid].length)
        crowd = np.array([tr.iscrowd for tr in gt], dtype=bool)
        scores = np.array([tr.score for tr in preds])
        for c in set(vs.gt_cat.tolist()) | set(vs.pr_cat.tolist()):
            sd = seq_data(vs, c)
            hota_res[c].append(hota_sequence(sd))
            id_counts[c] += identity_counts(sd)
            idsw[c] += id_switches(sd)
            gi, pi = np.flatnonzero(vs.gt_cat == c), np.flatnonzero(vs.pr_cat == c)
            inter = vs.inter[np.ix_(gi, pi)]
            ious = video_ious(inter.T, vs.pr_area[pi], vs.gt_area[gi])
            map_evals[c].append(evaluate_video(ious, scores[pi], crowd[gi]))
            gj = gi[~crowd[gi]]  # Mask J skips crowd GT
            if gj.size and pi.size:
                j_vals[c].extend(matched_j(vs.iou_sum[np.ix_(gj, pi)], vs.gt_frames[gj]).tolist())
    per_cat: dict[str, dict] = {}
    for c in cats:
        # GT-track counts (the weights of "overall") leave crowd tracks out, as compute_per_category_stats
        n_gt = sum(tr.category_id == c and not tr.iscrowd for v in data.videos for tr in data.gt[v])
        n_pr = sum(tr.category_id == c for v in data.videos for tr in data.preds[v])
        row: dict = {"category_id": c}
        if n_gt == 0 and n_pr == 0:  # nothing to score: left out (no numbers, weight 0)
            row.update({k: None for k in WEIGHTED_KEYS})
        else:
            comb = hota_combine(hota_res[c])
            row.update({k: 100.0 * float(np.mean(comb[k])) for k in HOTA_FIELDS})
            row.update(ap_summary(accumulate(map_evals[c])))
            row["MaskJ"] = category_j(j_vals[c])
            row["IDF1"] = 100.0 * idf1(id_counts[c])
        row["gt_tracks"], row["pred_tracks"] = n_gt, n_pr
        # identity persistence: predicted tracks per GT track, and TrackEval CLEAR's ID switches
        row["tracks_per_gt"] = n_pr / n_gt if n_gt else None
        row["IDSW"] = idsw[c]
        row["crowd_gt_tracks"] = sum(tr.category_id == c and tr.iscrowd for v in data.videos for tr in data.gt[v])
        row["mask_j_pairs"] = len(j_vals[c])
        name = data.categories[c]
        if name in per_cat:
            name = f"{name}#{c}"
        per_cat[name] = row
    overall: dict = {k: _weighted(per_cat, k) for k in WEIGHTED_KEYS}
    overall["gt_tracks"] = sum(v["gt_tracks"] for v in per_cat.values())
    overall["pred_tracks"] = sum(v["pred_tracks"] for v in per_cat.values())
    overall["crowd_gt_tracks"] = sum(v["crowd_gt_tracks"] for v in per_cat.values())
    overall["mask_j_pairs"] = sum(v["mask_j_pairs"] for v in per_cat.values())
    overall["tracks_per_gt"] = overall["pred_tracks"] / overall["gt_tracks"] if overall["gt_tracks"] else None
    overall["IDSW"] = sum(v["IDSW"] for v in per_cat.values())
    if overall["gt_tracks"] == 0:
        LOG.warning("GT has no annotations: overall metrics are undefined (null)")
    return {"per_category": per_cat, "overall": overall}
