"""Mask J: mean mask IoU of Hungarian-matched (GT track, predicted track) pairs per (video, category)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def matched_j(iou_sum: np.ndarray, gt_frames: np.ndarray) -> np.ndarray:
    """J of the matched pairs of one (video, category).

    ``iou_sum`` (G, P): per-frame IoU summed over the frames where the GT track exists (a missing
    prediction adds 0); dividing by the GT frame count gives J(g, p). Hungarian one-to-one matching
    maximises total J; pairs with J = 0 share no pixel and are not counted as matched.
    """
    if iou_sum.size == 0:
        return np.zeros(0)
    j = iou_sum / np.maximum(1.0, gt_frames)[:, None]
    rows, cols = linear_sum_assignment(-j)
    vals = j[rows, cols]
    return vals[vals > 0]
