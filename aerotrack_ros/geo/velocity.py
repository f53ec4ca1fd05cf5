"""Per-track ground velocity from the track history: a least-squares line through the positions of the
last ``window_s`` seconds, for all of a frame's tracks at once (one ring buffer row per global id)."""

from __future__ import annotations

import numpy as np

SLOTS = 32  # samples kept per track (those within the window count; 1 s at 30 fps)
MIN_SPAN_S = 0.2  # a velocity needs samples spanning at least this long


class VelocityTracker:
    """``update(t, ids, positions)`` → (N x 2 velocities m/s east/north, N bool valid)."""

    def __init__(self, window_s: float = 1.0, capacity: int = 256) -> None:
        self.window_s = float(window_s)
        self._rows: dict[int, int] = {}
        self._t = np.full((0, SLOTS), np.nan)  # per row and slot: t (s); NaN = unset
        self._p = np.zeros((0, SLOTS, 2))  # per row and slot: east, north (finite: a weight 0 cancels it)
        self._last = np.zeros(0)  # per row: time of its last sample
        self._k = np.zeros(0, np.int64)  # per row: samples written
        self._free: list[int] = []
        self._grow(capacity)

    def _grow(self, capacity: int) -> None:
        n0 = self._t.shape[0]
        self._t = np.concatenate([self._t, np.full((capacity - n0, SLOTS), np.nan)])
        self._p = np.concatenate([self._p, np.zeros((capacity - n0, SLOTS, 2))])
        self._last = np.concatenate([self._last, np.zeros(capacity - n0)])
        self._k = np.concatenate([self._k, np.zeros(capacity - n0, np.int64)])
        self._free.extend(range(capacity - 1, n0 - 1, -1))

    def reset(self) -> None:
        self._rows.clear()
        self._free = list(range(self._t.shape[0] - 1, -1, -1))

    def _expire(self, t_s: float) -> None:
        rows = np.fromiter(self._rows.values(), np.int64, len(self._rows))
        old = np.flatnonzero(np.abs(t_s - self._last[rows]) > self.window_s)
        if old.size:
            gids = list(self._rows)
            for j in old.tolist():
                self._free.append(self._rows.pop(gids[j]))

    def _row(self, gid: int) -> int:
        if not self._free:
            self._grow(2 * self._t.shape[0])
        r = self._free.pop()
        self._rows[gid] = r
        self._t[r] = np.nan
        self._k[r] = 0
        return r

    def update(self, t_s: float, ids: list[int], positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._rows:
            self._expire(t_s)  # tracks not seen within the window (or from another time) start afresh
        if not ids:
            return np.zeros((0, 2)), np.zeros(0, bool)
        get = self._rows.get
        rows = np.array([r if (r := get(g)) is not None else self._row(g) for g in ids])
        slot = self._k[rows] % SLOTS
        self._t[rows, slot] = t_s
        self._p[rows, slot] = positions
        self._k[rows] += 1
        self._last[rows] = t_s
        t = self._t[rows] - t_s  # N x S relative times (well conditioned)
        m = t >= -self.window_s  # NaN (unset) compares false; every sample is <= now
        w = np.empty((len(rows), 2, SLOTS))  # per track the weights (1, t) of its samples in the window
        w[:, 0] = m
        w[:, 1] = np.where(m, t, 0.0)
        # the normal equations in two products: [[n, Σt], [Σt, Σt²]] and [Σp, Σt·p] (outside samples weigh 0)
        gram = w @ w.transpose(0, 2, 1)
        mom = w @ self._p[rows]
        n, st = gram[:, 0, 0], gram[:, 0, 1]
        den = n * gram[:, 1, 1] - st * st
        valid = (n >= 2) & (w[:, 1].min(1) <= -MIN_SPAN_S) & (den > 1e-12)
        vel = (n[:, None] * mom[:, 1] - st[:, None] * mom[:, 0]) / np.where(valid, den, 1.0)[:, None]
        vel[~valid] = np.nan
        return vel, valid
