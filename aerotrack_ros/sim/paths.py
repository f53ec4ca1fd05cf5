"""Polyline paths in world pixels: arc-length sampling, offsets (lanes, sidewalks), smoothing."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


def chaikin(pts: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Corner-cutting smoothing of an open polyline (keeps the end points): rounded turns."""
    p = np.asarray(pts, dtype=np.float64)
    for _ in range(iterations):
        q = 0.75 * p[:-1] + 0.25 * p[1:]
        r = 0.25 * p[:-1] + 0.75 * p[1:]
        mid = np.empty((2 * len(q), 2))
        mid[0::2], mid[1::2] = q, r
        p = np.vstack([p[:1], mid, p[-1:]])
    return p


def densify(pts: np.ndarray, step: float) -> np.ndarray:
    """Resample a polyline so that no segment is longer than ``step`` world px."""
    out = [pts[0]]
    for a, b in itertools.pairwise(pts):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        t = np.arange(1, n + 1)[:, None] / n
        out.extend(a + t * (b - a))
    return np.asarray(out)


@dataclass
class Path:
    """A polyline with cumulative arc length; ``at(s)`` gives positions and headings."""

    pts: np.ndarray  # (N, 2) world px

    def __post_init__(self) -> None:
        self.pts = np.asarray(self.pts, dtype=np.float64)
        seg = np.diff(self.pts, axis=0)
        self.seglen = np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-9)
        self.cum = np.concatenate([[0.0], np.cumsum(self.seglen)])
        self.dirs = seg / self.seglen[:, None]

    @property
    def length(self) -> float:
        return float(self.cum[-1])

    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, 2) and headings (n,) radians at arc lengths ``s`` (clipped to the path)."""
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=np.float64)), 0.0, self.length)
        i = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seglen) - 1)
        t = (s - self.cum[i]) / self.seglen[i]
        xy = self.pts[i] + t[:, None] * (self.pts[i + 1] - self.pts[i])
        # blend the headings of neighbouring segments for smooth turns
        j = np.minimum(i + 1, len(self.dirs) - 1)
        d = (1 - t)[:, None] * self.dirs[i] + t[:, None] * self.dirs[j]
        return xy, np.arctan2(d[:, 1], d[:, 0])

    def offset(self, dist: float) -> Path:
        """Parallel path ``dist`` px to the right of the direction of travel (image y down)."""
        n_seg = np.stack([-self.dirs[:, 1], self.dirs[:, 0]], axis=1)  # right-hand normal in y-down coords
        n_v = np.vstack([n_seg[:1], n_seg[:-1] + n_seg[1:], n_seg[-1:]])
        n_v /= np.maximum(np.linalg.norm(n_v, axis=1, keepdims=True), 1e-9)
        # miter correction, limited so that tight turns do not spike
        cosang = np.clip(np.einsum("ij,ij->i", n_v, np.vstack([n_seg, n_seg[-1:]])), 0.5, 1.0)
        return Path(self.pts + n_v * (dist / cosang)[:, None])

    def reversed(self) -> Path:
        return Path(self.pts[::-1].copy())
