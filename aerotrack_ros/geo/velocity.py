"""Per-track ground velocity from the track history: a least-squares line through the positions of the
last ``window_s`` seconds, for all of a frame's tracks at once (one ring buffer row per global id)."""

from __future__ import annotations

import numpy as np

SLOTS = 64  # samples kept per track (the window's share of them counts)
MIN_SPAN_S = 0.2  # a velocity needs samples spanning at least this long


class VelocityTracker:
    """``update(t, ids, positions)`` → (N x 2 velocities m/s east/north, N bool valid)."""

    def __init__(self, window_s: float = 1.0, capacity: int = 256) -> None:
        self.window_s = float(window_s)
        self._rows: dict[int, int] = {}
        self._last: dict[int, float] = {}
        self._free: list[int] = []
        self._alloc(capacity)

    def _alloc(self, capacity: int) -> None:
        old = getattr(self, "_t", None)
        n0 = 0 if old is None else old.shape[0]
        t = np.full((capacity, SLOTS), np.nan)
        p = np.zeros((capacity, SLOTS, 2))
        k = np.zeros(capacity, np.int64)
        if old is not None:
            t[:n0], p[:n0], k[:n0] = self._t, self._p, self._k
        self._t, self._p, self._k = t, p, k
        self._free.extend(range(capacity - 1, n0 - 1, -1))

    def reset(self) -> None:
        self._rows.clear()
        self._last.clear()
        self._free = list(range(self._t.shape[0] - 1, -1, -1))
        self._t[:] = np.nan

    def _row(self, gid: int) -> int:
        r = self._rows.get(gid)
        if r is None:
            if not self._free:
                self._alloc(2 * self._t.shape[0])
            r = self._free.pop()
            self._rows[gid] = r
            self._t[r] = np.nan
            self._k[r] = 0
        return r

    def update(self, t_s: float, ids: list[int], positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        for gid, last in list(self._last.items()):  # tracks not seen within the window (or from another time)
            if abs(t_s - last) > self.window_s:
                self._free.append(self._rows.pop(gid))
                del self._last[gid]
        if not ids:
            return np.zeros((0, 2)), np.zeros(0, bool)
        rows = np.array([self._row(g) for g in ids])
        slot = self._k[rows] % SLOTS
        self._t[rows, slot] = t_s
        self._p[rows, slot] = positions
        self._k[rows] += 1
        for g in ids:
            self._last[g] = t_s
        t = self._t[rows] - t_s  # N x S, relative (well conditioned)
        m = (t <= 0) & (t >= -self.window_s)  # NaN compares false
        w = m.astype(np.float64)
        t0 = np.where(m, t, 0.0)
        n = w.sum(1)
        st, stt = t0.sum(1), (t0 * t0).sum(1)
        p = self._p[rows] * w[..., None]
        sp, stp = p.sum(1), (p * t0[..., None]).sum(1)
        den = n * stt - st * st
        span = -np.where(m, t, 0.0).min(1)
        valid = (n >= 2) & (span >= MIN_SPAN_S) & (den > 1e-12)
        vel = np.where(valid[:, None], (n[:, None] * stp - st[:, None] * sp) / np.where(den > 1e-12, den, 1.0)[:, None],
                       np.nan)
        return vel, valid
