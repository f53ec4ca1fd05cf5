"""Geometry of the UAVDT renders (sim/uavdt.py): synthetic camera motion, sprite fitting, box smoothing."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

from .objects import N_BASE

if TYPE_CHECKING:
    from .uavdt import UavdtConfig


def _angle(m: np.ndarray) -> float:
    return math.atan2(m[1, 0], m[0, 0])


def _apply(m: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = np.asarray(xy, np.float64).reshape(-1, 2)
    q = p @ m[:2, :2].T + m[:2, 2]
    if m[2, 0] or m[2, 1]:
        q /= (p @ m[2, :2] + m[2, 2])[:, None]
    return q


def _corners(box: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Axis-aligned box (x1, y1, x2, y2) after the similarity ``m``: the box of its mapped corners."""
    x1, y1, x2, y2 = box
    q = _apply(m, np.array([[x1, y1], [x2, y1], [x2, y2], [x1, y2]]))
    return np.concatenate([q.min(0), q.max(0)])


def _synthetic_motion(cfg: UavdtConfig, k: int, n: int, w: int, h: int) -> np.ndarray:
    """Extra camera motion at frame ``k``: pan, yaw and zoom about the image centre (identity at k = 0)."""
    u = k / max(1, n - 1)
    th = math.radians(cfg.rotation_deg) * u
    z = (cfg.zoom[0] + (cfg.zoom[1] - cfg.zoom[0]) * (1 - math.cos(math.pi * u)) / 2) / cfg.zoom[0] \
        if cfg.zoom != (1.0, 1.0) else 1.0
    c, s = math.cos(th) * z, math.sin(th) * z
    cx, cy = w / 2, h / 2
    m = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    m[:2, 2] = [cx, cy] - m[:2, :2] @ [cx, cy] - np.array(cfg.pan_px) * k
    return m


def _fit_sprite(template: np.ndarray, heading: float, box: np.ndarray, up_frac: float) -> tuple[np.ndarray, np.ndarray]:
    """Template points (metres, x forward) turned to ``heading`` and fitted so that the drawn silhouette
    (base + base lifted by ``up``) fills ``box`` exactly; returns (N_PTS x 2 image px, 1 x 2 ``up``)."""
    x1, y1, x2, y2 = box
    # the rasteriser fills pixel i (centred at i) when the polygon reaches it and also paints the outline,
    # so the polygon spans [x1 - 0.5, x2 - 1]: the filled pixels are then those of [x1, x2)
    bw, bh = max(x2 - x1 - 0.5, 0.5), max(y2 - y1 - 0.5, 0.5)
    u = up_frac * bh
    bh_base = max(bh - u, 0.5)
    base = template[:N_BASE]
    length, width = float(np.ptp(base[:, 0])), float(np.ptp(base[:, 1]))
    c, s = abs(math.cos(heading)), abs(math.sin(heading))
    # vehicle length a and width b (px) whose turned rectangle has the box's size: a·c + b·s = bw, a·s + b·c = bh
    det = c * c - s * s
    a = b = None
    if abs(det) > 0.2:
        a, b = (bw * c - bh_base * s) / det, (bh_base * c - bw * s) / det
        if not (a > 0 and b > 0 and a >= 0.8 * b):
            a = b = None
    if a is None:  # ill-posed (near 45°, or the box contradicts the heading): keep the template's proportions
        k = min(bw, bh_base) / max(length * c + width * s, length * s + width * c, 1e-6)
        a, b = length * k, width * k
    local = template * [a / max(length, 1e-6), b / max(width, 1e-6)]
    cs, sn = math.cos(heading), math.sin(heading)
    turned = local @ np.array([[cs, sn], [-sn, cs]])
    lo, hi = turned[:N_BASE].min(0), turned[:N_BASE].max(0)
    scale = np.array([bw, bh_base]) / np.maximum(hi - lo, 1e-6)  # exact fit of the base to the box
    pts = (turned - lo) * scale + [x1 - 0.5, y1 + u - 0.5]
    return pts, np.array([[0.0, -u]])


def _similarity(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """3x3 similarity a → b (RANSAC on ≥ 3 points, median shift on fewer, identity on none)."""
    m = np.eye(3)
    if len(a) >= 3:
        est, _ = cv2.estimateAffinePartial2D(a.astype(np.float32), b.astype(np.float32), method=cv2.RANSAC,
                                             ransacReprojThreshold=tol, maxIters=500, confidence=0.99, refineIters=5)
        if est is not None:
            m[:2] = est
            return m
    if len(a):
        m[:2, 2] = np.median(b - a, axis=0)
    return m


def _smooth(boxes: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over each contiguous run of present boxes (see _moving_average): box
    centres over ``window`` frames, sizes over ``3 * window`` (annotated sizes jitter, vehicles do not)."""
    if window <= 1:
        return boxes
    out = boxes.copy()
    idx = np.flatnonzero(~np.isnan(boxes[:, 0]))
    if idx.size == 0:
        return out
    for r in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        ctr = _moving_average((boxes[r, :2] + boxes[r, 2:]) / 2, window)
        size = _moving_average(boxes[r, 2:] - boxes[r, :2], 3 * window)
        out[r] = np.hstack([ctr - size / 2, ctr + size / 2])
    return out


def _moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average; near the ends the window shrinks symmetrically (linear motion is kept)."""
    n = len(x)
    k = np.arange(n)
    half = np.minimum(window // 2, np.minimum(k, n - 1 - k))
    cum = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    return (cum[k + half + 1] - cum[k - half]) / (2 * half + 1)[:, None]
