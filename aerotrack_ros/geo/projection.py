"""Image points → the flat ground plane, with their covariance (pixel, attitude and height error).

The ground is the plane z = 0 of a local ENU frame whose origin lies on the ground straight below the
camera; the camera is at (0, 0, height). A ray that points less than ``MIN_DEPRESSION_DEG`` below the
horizon does not meet the ground usefully and is marked invalid (never guessed).

For a ray d (ENU) the ground point is p = height · d_xy / (−d_z). Its first-order change for a change dd
of the ray is dp = height · (dd_xy / (−d_z) + d_xy · dd_z / d_z²): with dd = a × d for a small rotation
about axis a (attitude) and dd = R e_x, R e_y for a step of the normalised image coordinates (pixels,
through the undistortion's local derivative: the inverse of the distortion model's derivative, or central
differences for a model without one). The Jacobians are thus exact to first order and cost one
undistortion call for all points; the covariance is J Jᵀ of each point's 2 x 6 Jacobian (``kernels.project``:
one compiled loop over the points).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import CameraModel

MIN_DEPRESSION_DEG = 3.0
_SIN_MIN = math.sin(math.radians(MIN_DEPRESSION_DEG))
PIXEL_STEP = 0.5  # central-difference step of the undistortion's derivative (models without one), px
# a point's steps +u, −u, +v, −v
_STEPS = np.array([[PIXEL_STEP, 0.0], [-PIXEL_STEP, 0.0], [0.0, PIXEL_STEP], [0.0, -PIXEL_STEP]])[:, None]


@dataclass
class GroundPoints:
    """``en``: N x 2 east/north offsets (m) of the ground points from the point below the camera;
    ``valid``: N bool; ``cov``: N x 2 x 2 east/north covariance (m²); ``range_m``: N slant ranges."""

    en: np.ndarray
    valid: np.ndarray
    cov: np.ndarray
    range_m: np.ndarray


def pixel_derivative(camera: CameraModel, px: np.ndarray, norm: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """N x (x, y) x (u, v): d(normalised) / d(pixel) at ``px`` (whose undistortion is ``norm``), times
    ``scale`` (:func:`pixel_derivative_rows`)."""
    xy = np.ascontiguousarray(norm.T)
    return pixel_derivative_rows(camera, np.asarray(px, dtype=np.float64), xy, scale).transpose(2, 0, 1)


def pixel_derivative_rows(camera: CameraModel, px: np.ndarray, xy: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """(x, y) x (u, v) x N: the camera model's own derivative where it has one (plumb_bob,
    rational_polynomial, none), else central differences of the undistortion (one more call, for all points
    and steps); ``xy``: the undistorted points as rows x, y."""
    dn = camera.pixel_derivative_rows(xy, scale)
    if dn is not None:
        return dn
    n4 = camera.normalised((px[None] + _STEPS).reshape(-1, 2)).reshape(4, len(px), 2)
    return (n4[0::2] - n4[1::2]).transpose(2, 0, 1) * (scale / (2 * PIXEL_STEP))


def ground_points(camera: CameraModel, px: np.ndarray, r: np.ndarray, height: float, pixel_sigma: float,
                  attitude_sigma_rad: float, height_sigma: float, cov_out: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """:func:`project_to_ground`'s work for the geo stage: (east/north as 2 x N rows, valid, range, whether
    all are valid); the east/north covariance written into ``cov_out`` (N x 2 x 2, may be a view, e.g. the
    upper-left block of N x 3 x 3). One OpenCV undistortion for all points, then one compiled loop over
    them (``kernels.project``: the formulas of this module's docstring)."""
    from . import kernels  # numba: imported with the first geo frame, not at start-up

    n = len(px)
    xy = np.ascontiguousarray(camera.normalised(px).T)
    given = _NO_DERIVATIVE
    model = camera.kernel_model  # type: ignore[attr-defined]
    if model == kernels.GIVEN and pixel_sigma > 0:  # a model without its own derivative: central differences
        given = np.ascontiguousarray(pixel_derivative_rows(camera, px, xy, pixel_sigma))
    en = np.empty((2, n))
    rng = np.empty(n)
    valid = np.empty(n, dtype=bool)
    k = camera.k
    all_valid = kernels.project(xy, np.ascontiguousarray(r, dtype=np.float64), float(height), model,
                                camera.kernel_coef, float(k[0, 0]), float(k[1, 1]), float(k[0, 1]), given,  # type: ignore[attr-defined]
                                float(pixel_sigma), float(attitude_sigma_rad), float(height_sigma), _SIN_MIN, en,
                                rng, cov_out, valid)
    return en, valid, rng, bool(all_valid)


_NO_DERIVATIVE = np.zeros((2, 2, 0))


def project_to_ground(camera: CameraModel, pixels: np.ndarray, r_enu_optical: np.ndarray, height: float,
                      pixel_sigma: float = 0.0, attitude_sigma_rad: float = 0.0,
                      height_sigma: float = 0.0) -> GroundPoints:
    """Cast ``pixels`` (N x 2) through ``camera`` oriented ``r_enu_optical`` (optical axes in ENU) at
    ``height`` m above the ground. Covariance: J Σ Jᵀ with Σ = diag(pixel_sigma² (u, v), attitude_sigma²
    (about east, north, up), height_sigma²)."""
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    if not height > 0:
        raise ValueError(f"height above ground must be > 0 m, got {height:.3f}")
    cov = np.empty((len(px), 2, 2))
    en, valid, rng, _ = ground_points(camera, px, r_enu_optical, height, pixel_sigma, attitude_sigma_rad,
                                      height_sigma, cov)
    return GroundPoints(en.T, valid, cov, rng)
