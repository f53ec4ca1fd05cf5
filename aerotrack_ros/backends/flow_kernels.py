"""Batched numeric kernels of the flow segmenter: one call per frame for all objects, not one per object.

Each kernel gives bit for bit what the per-object numpy / OpenCV expression it replaces gives (that
expression is named in each docstring; test/test_flow_segmenter.py checks them against it), so
batching changes the speed of the segmenter, not its output. Objects are concatenated: the rows
of object ``i`` are ``starts[i]:starts[i] + counts[i]`` of the stacked arrays (every count >= 1).
"""

from __future__ import annotations

import cv2
import numpy as np


def starts_of(counts: np.ndarray) -> np.ndarray:
    """First row of each object in the stacked arrays."""
    return np.cumsum(counts) - counts


def segment_medians(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Per object and column, ``np.median(values[rows of the object], axis=0)`` for float32 ``values`` (P, k).

    One ``np.partition`` per object on its two middle positions (both columns at once), the middle
    pair averaged in float32 like ``np.median``: the same order statistics, so the same floats. Faster
    than one segmented sort of everything (measured 4-5x at 20-60 objects of 30-1500 px).
    """
    values = np.ascontiguousarray(values, dtype=np.float32)
    out = np.empty((counts.size, values.shape[1]), np.float32)
    start = 0
    for i, c in enumerate(counts.tolist()):
        lo, hi = (c - 1) // 2, c // 2
        part = np.partition(values[start:start + c], (lo, hi) if hi != lo else lo, axis=0)
        out[i] = (part[lo] + part[hi]) / 2
        start += c
    return out


def segment_means(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Per object ``values[rows].mean(axis=0)`` of integer ``values`` (P, k), as float64.

    The sums are exact integers (as ``np.mean``'s float64 sums of small integers are), so the
    quotient is the same float.
    """
    sums = np.add.reduceat(values, starts_of(counts), axis=0, dtype=np.int64)
    return sums / counts[:, None]


def ncc_template(patch: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """Zero-mean template ``t``, its energy and the weight count for :func:`masked_ncc_maps`;
    ``None`` when the masked patch is flat (gray std under 2 levels: nothing to lock on to)."""
    n = float(weights.sum())
    t = weights * (patch - float((patch * weights).sum()) / n)
    t_energy = float((t * t).sum())
    if n < 4 or t_energy < 4.0 * n:
        return None
    return t, t_energy, n


def masked_ncc_maps(windows: list[np.ndarray], templates: list[tuple[np.ndarray, np.ndarray]],
                    t_energy: np.ndarray, n: np.ndarray, size: int) -> np.ndarray:
    """Zero-mean normalised correlation maps (E, size, size) of each template over its window,
    restricted to its weights > 0.

    ``windows[i]``: uint8 gray window; ``templates[i]``: (``t``, weights) from :func:`ncc_template`.
    Hand-written from three plain correlations because OpenCV's masked TM_CCOEFF_NORMED misplaces
    the peak. OpenCV correlates each object (its DFT correlation is the fastest found for these
    5-70 px patches); the normalisation runs once for all objects in float32, as per object before.
    """
    e = len(windows)
    num = np.empty((e, size, size), np.float32)
    s1 = np.empty_like(num)
    s2 = np.empty_like(num)
    for i, (window, (t, w)) in enumerate(zip(windows, templates, strict=True)):
        win = window.astype(np.float32)
        num[i] = cv2.matchTemplate(win, t, cv2.TM_CCORR)
        s1[i] = cv2.matchTemplate(win, w, cv2.TM_CCORR)
        s2[i] = cv2.matchTemplate(win * win, w, cv2.TM_CCORR)
    n32 = n.astype(np.float32)[:, None, None]
    var = np.maximum(s2 - s1 * s1 / n32, np.float32(1e-6))
    return num / np.sqrt(var * t_energy.astype(np.float32)[:, None, None])


def subpixel_peaks(res: np.ndarray, prior: np.ndarray | None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per map of ``res`` (E, s, s): peak column, row and value (the argmax of ``res - prior``,
    first in row order like ``cv2.minMaxLoc``) and the parabola offsets (E, 2) through the peak and
    its neighbours (0 on the map border or without a maximum), in float32 as per object before."""
    e, s, _ = res.shape
    flat = res.reshape(e, -1)
    k = np.argmax(flat if prior is None else (res - prior).reshape(e, -1), axis=1)
    iy, ix = np.divmod(k, s)
    rows = np.arange(e)
    peak = flat[rows, k]
    sub = np.zeros((e, 2))
    for axis, i in enumerate((ix, iy)):
        inner = np.flatnonzero((i > 0) & (i < s - 1))
        if not inner.size:
            continue
        r, y, x = rows[inner], iy[inner], ix[inner]
        if axis == 0:
            a, b, c = res[r, y, x - 1], res[r, y, x], res[r, y, x + 1]
        else:
            a, b, c = res[r, y - 1, x], res[r, y, x], res[r, y + 1, x]
        den = a - 2 * b + c
        with np.errstate(divide="ignore", invalid="ignore"):
            sub[inner, axis] = np.where(den < 0, 0.5 * (a - c) / den, np.float32(0.0))
    return ix, iy, peak, sub
