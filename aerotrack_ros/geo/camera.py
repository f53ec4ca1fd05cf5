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
        # the distortion model's derivative (kernels._derivative): which model, its coefficients
        k1, k2, p1, p2, k3, k4, k5, k6 = (*(self.d.tolist() if self.d.size in (4, 5, 8) else []), *[0.0] * 8)[:8]
        if self._pinhole:  # type: ignore[attr-defined]
            kind = 0  # kernels.PINHOLE
        elif self.model != "equidistant" and self.d.size in (4, 5, 8):
            kind = 2 if self.d.size == 8 else 1  # kernels.RATIONAL, kernels.POLYNOMIAL
        else:
            kind = 3  # kernels.GIVEN: the caller differentiates the undistortion numerically
        object.__setattr__(self, "kernel_model", kind)
        object.__setattr__(self, "kernel_coef", np.array([k1, k2, p1, p2, k3, k4, k5, k6], dtype=np.float64))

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
        rows = self.pixel_derivative_rows(np.asarray(normalised, dtype=np.float64).reshape(-1, 2).T, scale)
        return None if rows is None else rows.transpose(2, 0, 1)

    def pixel_derivative_rows(self, xy: np.ndarray, scale: float = 1.0) -> np.ndarray | None:
        """:meth:`pixel_derivative` as 2 x 2 x N of the points as rows x, y (2 x N): the compiled formula the
        geo stage's projection uses (``kernels._derivative``)."""
        from . import kernels  # numba: imported with the first geo frame, not at start-up

        if self.kernel_model == kernels.GIVEN:  # type: ignore[attr-defined]
            return None
        k = self.k
        out = np.empty((2, 2, xy.shape[1]))
        kernels.pixel_derivative(np.ascontiguousarray(xy, dtype=np.float64), self.kernel_model,  # type: ignore[attr-defined]
                                 self.kernel_coef, float(k[0, 0]), float(k[1, 1]), float(k[0, 1]), float(scale), out)  # type: ignore[attr-defined]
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
