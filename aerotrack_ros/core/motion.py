"""Motion for LIA beyond the paper: camera-motion warps of boxes and a constant-velocity Kalman bank.

numpy only. Hand-written (a 4-state linear Kalman filter) rather than filterpy so it runs vectorised
over every track of the bank in one einsum and the core stays dependency-free.

Boxes are warped by their centre and scaled by the transform's local area scale (sqrt |det J|), not by
the bounds of their warped corners, which would inflate boxes a little more at every rotated frame.
"""

from __future__ import annotations

import numpy as np

MIN_HISTORY = 5  # motion model: a track's Kalman prediction is used once it has this many observed frames
MOVED_BOXES = 2.0  # LIA: a track's moved box replaces its last box once it is this many box sizes (sqrt area) away
CAMERA_MIN_PX = 1.0  # camera motion: the bank is warped once the accumulated motion moves the frame this far
CAMERA_AGREE = (0.5, 1.0)  # a frame's estimate must agree with the previous one within 50 % + 1 px (mean)


def as_homography(transform: object) -> np.ndarray:
    """A 3x3 float64 homography from a 3x3 or 2x3 (affine) matrix; ``ValueError`` otherwise."""
    m = np.asarray(transform, dtype=np.float64)
    if m.shape == (2, 3):
        m = np.vstack([m, [0.0, 0.0, 1.0]])
    if m.shape != (3, 3):
        raise ValueError(f"camera motion must be a 3x3 homography or a 2x3 affine matrix, got shape {m.shape}")
    if not np.isfinite(m).all():
        raise ValueError("camera motion matrix has non-finite entries")
    if abs(m[2, 2]) < 1e-12:
        raise ValueError(f"camera motion matrix has H[2, 2] = {m[2, 2]!r}; it must be non-zero")
    m = m / m[2, 2]
    if abs(np.linalg.det(m)) < 1e-12:
        raise ValueError("camera motion matrix is singular")
    return m


def warp_points(h: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 2) mapped by homography ``h`` and the (N, 2, 2) Jacobian of the map at each point."""
    x, y = pts[:, 0], pts[:, 1]
    w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
    w = np.where(np.abs(w) < 1e-9, 1e-9, w)
    out = np.stack([(h[0, 0] * x + h[0, 1] * y + h[0, 2]) / w, (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / w], axis=1)
    # d(out)/d(p) = (A - out ⊗ g) / w with A = h[:2, :2], g = h[2, :2]
    jac = (h[None, :2, :2] - out[:, :, None] * h[None, 2, None, :2]) / w[:, None, None]
    return out, jac


def warp_boxes(h: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Boxes (N, 4) x1 y1 x2 y2: centre mapped by ``h``, width/height scaled by sqrt |det J|."""
    if boxes.size == 0:
        return boxes.copy()
    c = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    half = 0.5 * (boxes[:, 2:] - boxes[:, :2])
    c2, jac = warp_points(h, c)
    s = np.sqrt(np.abs(np.linalg.det(jac)))[:, None]
    return np.concatenate([c2 - half * s, c2 + half * s], axis=1)


class CameraGate:
    """Which camera-motion estimates move the LIA bank: only *consistent* ones (each frame's displacement
    field over the image corners and centre agrees with the previous frame's within ``CAMERA_AGREE``; a
    missing estimate breaks the chain), accumulated until they are *significant* (mean displacement
    >= ``CAMERA_MIN_PX``). A static camera's noise and a one-frame outlier (e.g. the estimate locked onto a
    moving convoy) leave the bank alone; a pan is applied from its second frame on."""

    def __init__(self, image_size: tuple[int, int] = (0, 0)) -> None:
        h, w = image_size
        h, w = (h or 512), (w or 640)
        self.points = np.array([[0, 0], [w, 0], [0, h], [w, h], [w / 2, h / 2]], dtype=np.float64)
        self.acc = np.eye(3)
        self.prev: np.ndarray | None = None
        self.applied = self.rejected = 0

    def _disp(self, h: np.ndarray) -> np.ndarray:
        return warp_points(h, self.points)[0] - self.points

    def offer(self, h: np.ndarray | None) -> np.ndarray | None:
        """The transform to apply to the bank now (the accumulated one), or ``None``."""
        if h is None:
            self.prev = None
            return None
        d = self._disp(h)
        prev, self.prev = self.prev, d
        mag = float(np.linalg.norm(d, axis=1).mean())
        if prev is None or float(np.linalg.norm(d - prev, axis=1).mean()) > (
                CAMERA_AGREE[0] * max(mag, float(np.linalg.norm(prev, axis=1).mean())) + CAMERA_AGREE[1]):
            self.rejected += 1
            return None
        self.acc = h @ self.acc
        if float(np.linalg.norm(self._disp(self.acc), axis=1).mean()) < CAMERA_MIN_PX:
            return None
        out, self.acc = self.acc, np.eye(3)
        self.applied += 1
        return out


class KalmanBank:
    """Constant-velocity Kalman filters, one per bank row: state (cx, cy, vx, vy) in pixels, pixels/frame.

    ``process_noise`` is the std of the per-frame acceleration (px/frame²); ``measurement_noise`` the
    std of an observed box centre (px). Width and height are not filtered (the bank keeps them).
    """

    def __init__(self, process_noise: float = 0.5, measurement_noise: float = 2.0,
                 initial_velocity_std: float = 10.0) -> None:
        self.v0 = float(initial_velocity_std) ** 2
        self.x = np.empty((0, 4), dtype=np.float64)
        self.p = np.empty((0, 4, 4), dtype=np.float64)
        self.seen = np.empty(0, dtype=np.int64)  # observed frames per filter (its history)
        f = np.eye(4)
        f[0, 2] = f[1, 3] = 1.0
        self._f = f
        self.set_noise(process_noise, measurement_noise)

    def set_noise(self, process_noise: float, measurement_noise: float) -> None:
        """Acceleration std (px/frame²) and measurement std (px); filter states are kept."""
        self.q = float(process_noise) ** 2
        self.r = float(measurement_noise) ** 2
        g = np.array([[0.5, 0.0], [0.0, 0.5], [1.0, 0.0], [0.0, 1.0]])  # white-acceleration model
        self._qm = self.q * g @ g.T

    def __len__(self) -> int:
        return len(self.x)

    def add(self, centres: np.ndarray) -> None:
        """Append filters at ``centres`` (N, 2) with zero velocity and a wide velocity prior."""
        n = len(centres)
        x = np.zeros((n, 4))
        x[:, :2] = centres
        p = np.zeros((n, 4, 4))
        p[:, 0, 0] = p[:, 1, 1] = self.r
        p[:, 2, 2] = p[:, 3, 3] = self.v0
        self.x = np.concatenate([self.x, x])
        self.p = np.concatenate([self.p, p])
        self.seen = np.concatenate([self.seen, np.ones(n, dtype=np.int64)])

    def keep(self, mask: np.ndarray) -> None:
        self.x, self.p, self.seen = self.x[mask], self.p[mask], self.seen[mask]

    def predict(self) -> None:
        """Advance every filter by one frame."""
        self.x = self.x @ self._f.T
        self.p = np.einsum("ij,njk,lk->nil", self._f, self.p, self._f) + self._qm

    def update(self, rows: np.ndarray, centres: np.ndarray) -> None:
        """Fuse observed centres (len(rows), 2) into the filters of ``rows``."""
        if rows.size == 0:
            return
        x, p = self.x[rows], self.p[rows]
        s = p[:, :2, :2] + self.r * np.eye(2)
        k = np.einsum("nij,njk->nik", p[:, :, :2], np.linalg.inv(s))  # (n, 4, 2)
        x = x + np.einsum("nij,nj->ni", k, centres - x[:, :2])
        p = p - np.einsum("nij,njk->nik", k, p[:, :2, :])
        self.x[rows], self.p[rows] = x, p
        self.seen[rows] += 1

    def warp(self, h: np.ndarray) -> None:
        """Map every state into the next frame's coordinates (camera motion): position by ``h``,
        velocity and covariance by its Jacobian."""
        if not len(self.x):
            return
        c2, jac = warp_points(h, self.x[:, :2])
        t = np.zeros((len(self.x), 4, 4))
        t[:, :2, :2] = jac
        t[:, 2:, 2:] = jac
        self.x = np.concatenate([c2, np.einsum("nij,nj->ni", jac, self.x[:, 2:])], axis=1)
        self.p = np.einsum("nij,njk,nlk->nil", t, self.p, t)
