"""Per-track ground velocity from the track history: a least-squares line through the positions of the
last ``window_s`` seconds, for all of a frame's tracks at once (one ring buffer row per global id)."""

from __future__ import annotations

import numpy as np

SLOTS = 32  # samples kept per track (those within the window count; 1 s at 30 fps)
MIN_SPAN_S = 0.2  # a velocity needs samples spanning at least this long
# the time of an unset slot: outside every window, and finite (its weight 0 times it is 0, not NaN)
UNSET = -1e300


class VelocityTracker:
    """``update(t, ids, positions)`` (positions 2 x N: rows east, north) → (N x 2 velocities m/s east/north,
    N bool valid).

    A track's history is dropped when it comes back after more than ``window_s`` (or from another time);
    rows of tracks gone that long are reused when the buffer is full (before it grows)."""

    def __init__(self, window_s: float = 1.0, capacity: int = 256) -> None:
        self.window_s = float(window_s)
        self._rows: dict[int, int] = {}
        # per channel (t in s, east, north in m), row and slot; positions finite (a weight 0 cancels them)
        self._ring = np.zeros((3, 0, SLOTS))
        self._last = np.zeros(0)  # per row: time of its last sample
        self._k = np.zeros(0, np.int64)  # per row: samples written
        self._free: list[int] = []
        self._ids: list[int] = []  # the last update's ids and their rows (the next frame's are mostly the same)
        self._ids_rows = np.zeros(0, np.int64)
        self._ids_t = 0.0
        self._grow(capacity)

    def _grow(self, capacity: int) -> None:
        n0 = self._ring.shape[1]
        more = np.zeros((3, capacity - n0, SLOTS))
        more[0] = UNSET
        self._ring = np.concatenate([self._ring, more], axis=1)
        self._last = np.concatenate([self._last, np.zeros(capacity - n0)])
        self._k = np.concatenate([self._k, np.zeros(capacity - n0, np.int64)])
        self._free.extend(range(capacity - 1, n0 - 1, -1))

    def reset(self) -> None:
        self._rows.clear()
        self._free = list(range(self._ring.shape[1] - 1, -1, -1))
        self._ids = []

    def _expire(self, t_s: float, keep: set[int]) -> None:
        """Free the rows of tracks not seen within the window (``keep``: ids being looked up now)."""
        gone = [g for g, r in self._rows.items() if abs(t_s - self._last[r]) > self.window_s and g not in keep]
        for g in gone:
            self._free.append(self._rows.pop(g))

    def _row(self, gid: int, t_s: float, keep: set[int]) -> int:
        if not self._free:
            self._expire(t_s, keep)
            if not self._free:
                self._grow(2 * self._ring.shape[1])
        r = self._free.pop()
        self._rows[gid] = r
        self._ring[0, r] = UNSET
        self._k[r] = 0
        self._last[r] = t_s
        return r

    def _rows_of(self, t_s: float, ids: list[int]) -> np.ndarray:
        """The rows of ``ids``, their histories dropped where a track comes back after the window."""
        if ids == self._ids:  # the last update's tracks, all last seen then
            rows = self._ids_rows
            if abs(t_s - self._ids_t) > self.window_s:
                self._drop(rows)
        else:
            get, keep = self._rows.get, set(ids)
            rows = np.array([r if (r := get(g)) is not None else self._row(g, t_s, keep) for g in ids], np.int64)
            stale = np.abs(t_s - self._last[rows]) > self.window_s  # (or from another time)
            if stale.any():
                self._drop(rows[stale])
            self._ids, self._ids_rows = list(ids), rows
        self._ids_t = t_s
        return rows

    def _drop(self, rows: np.ndarray) -> None:
        self._ring[0, rows] = UNSET
        self._k[rows] = 0

    def update(self, t_s: float, ids: list[int], positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not ids:
            return np.zeros((0, 2)), np.zeros(0, bool)
        from . import kernels  # numba: imported with the first geo frame, not at start-up

        rows = self._rows_of(t_s, ids)
        vel = np.empty((len(rows), 2))
        valid = np.empty(len(rows), dtype=bool)
        # per row: the sample into its ring slot, then the least-squares line through the window's samples
        # (times relative to now: well conditioned); valid with a sample MIN_SPAN_S or more before now
        kernels.velocity_fit(self._ring, rows, self._k, self._last, float(t_s),
                             np.ascontiguousarray(positions, dtype=np.float64), self.window_s, MIN_SPAN_S, vel, valid)
        return vel, valid
