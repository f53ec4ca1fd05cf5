"""The calibrated camera of a ``sensor_msgs/CameraInfo``: pixels → normalised image rays (OpenCV undistortion)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MODELS = ("plumb_bob", "rational_polynomial", "equidistant", "")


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
            out[..., 0] -= k[0, 1] / k[1, 1] * out[..., 1]  # skew
        elif self.model == "equidistant":
            out = cv2.fisheye.undistortPoints(pts, self.k, self.d)
        else:
            out = cv2.undistortPoints(pts, self.k, self.d, None, None, None,
                                          (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9))
        return out.reshape(-1, 2)

    def pixel_derivative(self, normalised: np.ndarray) -> np.ndarray | None:
        """N x 2 x 2: d(normalised x, y) / d(pixel u, v) at the undistorted ``normalised`` points — the inverse
        of the distortion model's derivative there (OpenCV's model, CameraInfo's ``plumb_bob`` with 4 or 5
        coefficients and ``rational_polynomial`` with 8, or no distortion); None for another model (the
        caller then differentiates :meth:`normalised` numerically)."""
        d = self.d
        if self.model == "equidistant" or d.size not in (0, 4, 5, 8):
            return None
        k = self.k
        fx, fy = k[0, 0], k[1, 1]
        x, y = normalised[:, 0], normalised[:, 1]
        n = len(x)
        out = np.empty((n, 2, 2))
        if self._pinhole:  # type: ignore[attr-defined]  # :meth:`normalised`'s linear map (its skew term)
            out[:] = [[1 / fx, -k[0, 1] / (fy * fy)], [0.0, 1 / fy]]
            return out
        k1, k2, p1, p2, k3, k4, k5, k6 = (*d.tolist(), 0.0, 0.0, 0.0, 0.0)[:8]
        r2 = x * x + y * y
        num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dnum = k1 + r2 * (2 * k2 + 3 * k3 * r2)
        if d.size == 8:  # rational: c = num / den
            den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
            c = num / den
            dc2 = 2 * (dnum * den - num * (k4 + r2 * (2 * k5 + 3 * k6 * r2))) / (den * den)  # 2 dc / dr2
        else:
            c, dc2 = num, 2 * dnum
        # d(distorted x, y) / d(x, y) = [[jxx, jxy], [jxy, jyy]]
        jxx = c + dc2 * x * x + 2 * p1 * y + 6 * p2 * x
        jyy = c + dc2 * y * y + 6 * p1 * y + 2 * p2 * x
        jxy = dc2 * x * y + 2 * (p1 * x + p2 * y)
        # pixels = (fx, fy) · distorted + centre (OpenCV's undistortion uses no skew): the inverse of
        # diag(fx, fy) · [[jxx, jxy], [jxy, jyy]] in closed form
        det = (fx * fy) * (jxx * jyy - jxy * jxy)
        out[:, 0, 0], out[:, 1, 1] = fy * jyy / det, fx * jxx / det
        out[:, 0, 1], out[:, 1, 0] = -fx * jxy / det, -fy * jxy / det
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
