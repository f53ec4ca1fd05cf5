"""YouTube-VIS track mAP (the youtubevos/cocoapi ``YTVOSeval`` protocol, area range "all").

Hand-written in numpy because pycocotools' COCOeval is image-based (per-image IoU); this follows
YTVOSeval's evaluateImg/accumulate step by step: video IoU = sum_t |d∩g| / sum_t |d∪g|, greedy
score-ordered matching per IoU threshold, 101-point interpolated precision, max 100 dets per video.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

IOU_THRS = np.linspace(0.5, 0.95, int(np.round((0.95 - 0.5) / 0.05)) + 1)
REC_THRS = np.linspace(0.0, 1.00, int(np.round((1.00 - 0.0) / 0.01)) + 1)
MAX_DETS = 100


@dataclass
class VideoCatEval:
    """evaluateImg output for one (video, category): per threshold, matched flags and ignore flags."""

    scores: np.ndarray  # (D,) sorted descending
    matched: np.ndarray  # (T, D) bool
    ignored: np.ndarray  # (T, D) bool (matched to a crowd GT)
    num_gt: int  # non-ignored GT tracks


@dataclass
class CategoryAP:
    """Accumulated precision (T, R) of one category, or None when it has no (non-crowd) GT track."""

    precision: np.ndarray | None
    evals: list[VideoCatEval] = field(default_factory=list)


def video_ious(inter: np.ndarray, d_area: np.ndarray, g_area: np.ndarray) -> np.ndarray:
    """(D, G) video IoU from summed intersections (G, D transposed in) and summed areas."""
    union = d_area[:, None] + g_area[None, :] - inter
    out = np.zeros_like(union)
    np.divide(inter, union, out=out, where=union > 0)
    return out


def evaluate_video(ious: np.ndarray, scores: np.ndarray, crowd: np.ndarray) -> VideoCatEval:
    """YTVOSeval.evaluateImg: ``ious`` (D, G) with dets already in descending score order."""
    d = min(len(scores), MAX_DETS)
    ious, scores = ious[:d], scores[:d]
    g_order = np.argsort(crowd.astype(int), kind="mergesort")
    ious, crowd = ious[:, g_order], crowd[g_order]
    n_t = len(IOU_THRS)
    matched = np.zeros((n_t, d), dtype=bool)
    ignored = np.zeros((n_t, d), dtype=bool)
    for ti, thr in enumerate(IOU_THRS):
        gt_used = np.zeros(len(crowd), dtype=bool)
        for di in range(d):
            best_iou, m = min(thr, 1 - 1e-10), -1
            for gi in range(len(crowd)):
                if gt_used[gi] and not crowd[gi]:
                    continue
                if m > -1 and not crowd[m] and crowd[gi]:
                    break
                if ious[di, gi] < best_iou:
                    continue
                best_iou, m = ious[di, gi], gi
            if m == -1:
                continue
            matched[ti, di] = True
            ignored[ti, di] = bool(crowd[m])
            gt_used[m] = True
    return VideoCatEval(scores, matched, ignored, int((~crowd).sum()))


def accumulate(evals: list[VideoCatEval]) -> np.ndarray | None:
    """YTVOSeval.accumulate for one category (area "all", maxDets 100): precision (T, R) or None."""
    num_gt = sum(e.num_gt for e in evals)
    if num_gt == 0:
        return None
    n_t, n_r = len(IOU_THRS), len(REC_THRS)
    if not evals:
        return np.zeros((n_t, n_r))
    scores = np.concatenate([e.scores for e in evals]) if evals else np.zeros(0)
    order = np.argsort(-scores, kind="mergesort")
    matched = np.concatenate([e.matched for e in evals], axis=1)[:, order]
    ignored = np.concatenate([e.ignored for e in evals], axis=1)[:, order]
    tps = np.cumsum(matched & ~ignored, axis=1).astype(float)
    fps = np.cumsum(~matched & ~ignored, axis=1).astype(float)
    precision = np.zeros((n_t, n_r))
    for ti in range(n_t):
        nd = tps.shape[1]
        if nd == 0:
            continue
        rc = tps[ti] / num_gt
        pr = tps[ti] / (fps[ti] + tps[ti] + np.spacing(1))
        pr = np.maximum.accumulate(pr[::-1])[::-1]
        inds = np.searchsorted(rc, REC_THRS, side="left")
        valid = inds < nd
        precision[ti, valid] = pr[inds[valid]]
    return precision


def ap_summary(precision: np.ndarray | None) -> dict[str, float | None]:
    """mAP (mean over IoU 0.50:0.95 and 101 recall points), AP50, AP75 in percent."""
    if precision is None:
        return {"mAP": None, "AP50": None, "AP75": None}
    return {"mAP": 100.0 * float(precision.mean()), "AP50": 100.0 * float(precision[0].mean()),
            "AP75": 100.0 * float(precision[5].mean())}
