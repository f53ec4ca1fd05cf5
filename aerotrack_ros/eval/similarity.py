"""Per-frame mask IoU between GT and predicted tracks of one video (pycocotools, on RLE, no decoding)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pycocotools import mask as mask_utils

from aerotrack_ros.eval.io import Track

# pycocotools' area() makes a placeholder np.array((n,), dtype=np.uint8) before wrapping its uint32
# result buffer, and NumPy >= 2 refuses n >= 256 there (OverflowError): dense UAV frames reach that.
# Calling it on chunks of at most 255 RLEs gives the same areas.
AREA_CHUNK = 255


def rle_areas(rles: list[dict]) -> np.ndarray:
    """Pixel areas (float) of a list of pycocotools RLEs, any length."""
    if not rles:
        return np.zeros(0)
    return np.concatenate([mask_utils.area(rles[i:i + AREA_CHUNK]) for i in range(0, len(rles), AREA_CHUNK)]
                          ).astype(float)


@dataclass
class FrameSim:
    """Tracks present at one frame (indices into the video's GT / prediction lists) and their mask IoU."""

    gt_idx: np.ndarray  # (g,) int
    pr_idx: np.ndarray  # (p,) int
    iou: np.ndarray  # (g, p) float64


@dataclass
class VideoSim:
    """Everything the metrics need from one video's masks."""

    frames: list[FrameSim]
    gt_cat: np.ndarray  # (G,) category id per GT track
    pr_cat: np.ndarray  # (P,) category id per predicted track
    gt_area: np.ndarray  # (G,) summed mask area over all frames
    pr_area: np.ndarray  # (P,)
    inter: np.ndarray  # (G, P) summed intersection area over frames
    iou_sum: np.ndarray  # (G, P) summed per-frame IoU over frames where the GT track exists
    gt_frames: np.ndarray  # (G,) number of frames where the GT track exists


def video_similarity(gt: list[Track], preds: list[Track], length: int) -> VideoSim:
    """Compute the per-frame IoU matrices of one video and the track-level sums."""
    n_g, n_p = len(gt), len(preds)
    gt_area = np.zeros(n_g)
    pr_area = np.zeros(n_p)
    inter = np.zeros((n_g, n_p))
    iou_sum = np.zeros((n_g, n_p))
    gt_frames = np.zeros(n_g)
    frames: list[FrameSim] = []
    for t in range(length):
        gi = np.array([i for i, tr in enumerate(gt) if tr.segs[t] is not None], dtype=int)
        pi = np.array([j for j, tr in enumerate(preds) if tr.segs[t] is not None], dtype=int)
        g_rles = [gt[i].segs[t] for i in gi]
        p_rles = [preds[j].segs[t] for j in pi]
        ag = rle_areas(g_rles)
        ap = rle_areas(p_rles)
        gt_area[gi] += ag
        pr_area[pi] += ap
        gt_frames[gi] += 1
        if gi.size and pi.size:
            iou = np.asarray(mask_utils.iou(g_rles, p_rles, [0] * pi.size), dtype=float).reshape(gi.size, pi.size)
            # |d ∩ g| recovered exactly (integer) from IoU and the two areas: I = IoU (|d| + |g|) / (1 + IoU)
            cross = np.rint(iou * (ag[:, None] + ap[None, :]) / (1.0 + iou))
            inter[np.ix_(gi, pi)] += cross
            iou_sum[np.ix_(gi, pi)] += iou
        else:
            iou = np.zeros((gi.size, pi.size))
        frames.append(FrameSim(gi, pi, iou))
    return VideoSim(frames, np.array([tr.category_id for tr in gt], dtype=int),
                    np.array([tr.category_id for tr in preds], dtype=int),
                    gt_area, pr_area, inter, iou_sum, gt_frames)
