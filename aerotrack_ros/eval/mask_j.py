"""Mask J as the paper's released ``compute_mask_j_score``: mean mask IoU of Hungarian-matched track pairs.

Per (video, category) with both non-crowd GT tracks and predictions, J(g, p) = mean mask IoU of
GT track g and prediction p over the frames where g has a mask (a frame without a prediction
adds 0). Hungarian one-to-one matching maximises total J, and *every* matched pair counts, J = 0
included (min(G, P) pairs). A category's Mask J is the mean over its matched pairs of all videos;
undefined (None) when it has none, and then left out of the GT-track-weighted overall, as
``evaluate.py`` does.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def matched_j(iou_sum: np.ndarray, gt_frames: np.ndarray) -> np.ndarray:
    """J of all matched pairs of one (video, category), crowd GT already removed.

    ``iou_sum`` (G, P): per-frame IoU summed over the frames where the GT track exists (a missing
    prediction adds 0); dividing by the GT frame count gives J(g, p). Returns min(G, P) values.
    """
    if iou_sum.size == 0:
        return np.zeros(0)
    j = iou_sum / np.maximum(1.0, gt_frames)[:, None]
    rows, cols = linear_sum_assignment(-j)
    return j[rows, cols]


def category_j(pair_values: list[float]) -> float | None:
    """Mask J of one category in percent: mean over its matched pairs, None when there are none."""
    return 100.0 * float(np.mean(pair_values)) if pair_values else None
