"""The calibrated camera of a ``sensor_msgs/CameraInfo``: pixels → normalised image rays (OpenCV undistortion)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MODELS = ("plumb_bob", "rational_polynomial", "equidistant", "")


def _poly(r2: np.ndarray, *coeffs: float) -> np.ndarray:
    """coeffs[0] + coeffs[1] r2 + coeffs[2] r2² + … by Horner, its vanishing top coefficients skipped."""
    c = list(coeffs)
    while len(c) > 1 and c[-1] == 0.0:
        c.pop()
    if len(c) == 1:
        return np.full(r2.shape, c[0])
    out = r2 * c[-1]
    for a in reversed(c[1:-1]):
        out += a
        out *= r2
    if c[0]:
        out += c[0]
    return out


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics ``k`` (3x3), distortion ``d`` of ``model`` (CameraInfo's names), for ``size`` = (H, W)."""

    k: np.ndarray
    d: np.ndarray
    model: str
    size: tuple[int, int]

    def __post_init__(self) -> None:  # per-frame constants of the model, computed once
        k = self.k
        object.__setattr__(self, "_pinhole", self.model != "equidistant" and (self.d.size == 0 or not self.d.any()))
        object.__setattr__(self, "_centre", np.array([k[0, 2], k[1, 2]]))
        object.__setattr__(self, "_focal", np.array([k[0, 0], k[1, 1]]))

    @classmethod
    def from_camera_info(cls, msg: object, image_size: tuple[int, int] | None = None) -> CameraModel:
        """From a CameraInfo (any object with ``k``, ``d``, ``distortion_model``, ``width``, ``height``);
        ``image_size`` (H, W) differing from the calibration's scales the intrinsics (a resized stream).
        ValueError (one line) for an uncalibrated (zero focal length) or unsupported one."""
        k = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)  # type: ignore[attr-defined]
        if not (k[0, 0] > 0 and k[1, 1] > 0) or not np.isfinite(k).all():
            raise ValueError("CameraInfo is uncalibrated (K has no focal length)")
        model = str(msg.distortion_model)  # type: ignore[attr-defined]
        d = np.asarray(msg.d, dtype=np.float64)  # type: ignore[attr-defined]
        if model not in MODELS:
            raise ValueError(f"CameraInfo distortion_model {model!r} is not supported ({', '.join(MODELS[:3])})")
        if model == "equidistant" and d.size != 4:
            raise ValueError(f"equidistant distortion needs 4 coefficients, got {d.size}")
        h, w = int(msg.height), int(msg.width)  # type: ignore[attr-defined]
        size = (h, w)
        if image_size is not None and h > 0 and w > 0 and tuple(image_size) != (h, w):
            sx, sy = image_size[1] / w, image_size[0] / h
            k = np.diag([sx, sy, 1.0]) @ k
            size = (int(image_size[0]), int(image_size[1]))
        return cls(k, d, model or "plumb_bob", size)

    def normalised(self, pixels: np.ndarray) -> np.ndarray:
        """N x 2 pixel coordinates (pixel centres at integers) → N x 2 undistorted normalised coordinates."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        if self._pinhole:  # type: ignore[attr-defined]
            k = self.k
            out = (pts - self._centre) / self._focal  # type: ignore[attr-defined]
            out[..., 0] -= k[0, 1] / k[0, 0] * out[..., 1]  # skew: x = (u − cx − s y) / fx
        elif self.model == "equidistant":
            out = cv2.fisheye.undistortPoints(pts, self.k, self.d)
        else:
            out = cv2.undistortPoints(pts, self.k, self.d, None, None, None,
                                          (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9))
        return out.reshape(-1, 2)

    def pixel_derivative(self, normalised: np.ndarray, scale: float = 1.0) -> np.ndarray | None:
        """N x 2 x 2: d(normalised x, y) / d(pixel u, v) at the undistorted ``normalised`` points, times
        ``scale`` — the inverse of the distortion model's derivative there (OpenCV's model, CameraInfo's
        ``plumb_bob`` with 4 or 5 coefficients and ``rational_polynomial`` with 8, or no distortion); None for
        another model (the caller then differentiates :meth:`normalised` numerically)."""
        xy = np.ascontiguousarray(np.asarray(normalised, dtype=np.float64).reshape(-1, 2).T)
        rows = self.pixel_derivative_rows(xy[0], xy[1], scale)
        return None if rows is None else rows.transpose(2, 0, 1)

    def pixel_derivative_rows(self, x: np.ndarray, y: np.ndarray, scale: float = 1.0) -> np.ndarray | None:
        """:meth:`pixel_derivative` as 2 x 2 x N (row per entry: contiguous, the cheap layout for numpy on a
        frame's few points) from the points' x and y rows."""
        d = self.d
        if self.model == "equidistant" or d.size not in (0, 4, 5, 8):
            return None
        k = self.k
        fx, fy = k[0, 0], k[1, 1]
        n = len(x)
        out = np.empty((2, 2, n))
        if self._pinhole:  # type: ignore[attr-defined]  # :meth:`normalised`'s linear map (its skew term)
            out[0, 0], out[0, 1], out[1, 0], out[1, 1] = scale / fx, -k[0, 1] / (fx * fy) * scale, 0.0, scale / fy
            return out
        k1, k2, p1, p2, k3, k4, k5, k6 = (*d.tolist(), 0.0, 0.0, 0.0, 0.0)[:8]
        xx, yy, xy = x * x, y * y, x * y
        r2 = xx + yy
        num, dnum = _poly(r2, 1.0, k1, k2, k3), _poly(r2, 2 * k1, 4 * k2, 6 * k3)  # c and 2 dc / dr²
        if d.size == 8:  # rational: c = num / den
            den, dden = _poly(r2, 1.0, k4, k5, k6), _poly(r2, 2 * k4, 4 * k5, 6 * k6)
            c = num / den
            dc2 = dnum * den
            dc2 -= num * dden
            dc2 /= den * den
        else:
            c, dc2 = num, dnum
        # d(distorted x, y) / d(x, y) = [[jxx, jxy], [jxy, jyy]], written straight into the inverse's places:
        # pixels = (fx, fy) · distorted + centre (OpenCV's undistortion uses no skew), so the inverse of
        # diag(fx, fy) · [[jxx, jxy], [jxy, jyy]] is [[jyy / fx, −jxy / fy], [−jxy / fx, jxx / fy]] / det
        jyy, jxx, jxy = out[0, 0], out[1, 1], out[0, 1]
        np.multiply(dc2, yy, out=jyy)
        jyy += c
        np.multiply(dc2, xx, out=jxx)
        jxx += c
        np.multiply(dc2, xy, out=jxy)
        if p1 or p2:  # tangential terms: jxx += 2 p1 y + 6 p2 x, jyy += 6 p1 y + 2 p2 x, jxy += 2 p1 x + 2 p2 y
            jxx += (2 * p1) * y + (6 * p2) * x
            jyy += (6 * p1) * y + (2 * p2) * x
            jxy += (2 * p1) * x + (2 * p2) * y
        det = jxx * jyy
        det -= jxy * jxy
        w = scale / det
        jxy *= -w
        out[1, 0] = jxy
        jyy *= w
        jxx *= w
        out[:, 0] *= 1 / fx  # d / du
        out[:, 1] *= 1 / fy  # d / dv
        return out

    def project(self, normalised: np.ndarray) -> np.ndarray:
        """N x 2 normalised coordinates → distorted pixels (the inverse of :meth:`normalised`; tests, simulation)."""
        n = np.asarray(normalised, dtype=np.float64).reshape(-1, 1, 2)
        obj = np.concatenate([n, np.ones((n.shape[0], 1, 1))], axis=2)
        if self.model == "equidistant":
            px, _ = cv2.fisheye.projectPoints(obj, np.zeros(3), np.zeros(3), self.k, self.d)
        else:
            px, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), self.k, self.d if self.d.size else None)
        return px.reshape(-1, 2)
