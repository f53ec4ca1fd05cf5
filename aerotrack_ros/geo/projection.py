"""Image points → the flat ground plane, with their covariance (pixel, attitude and height error).

The ground is the plane z = 0 of a local ENU frame whose origin lies on the ground straight below the
camera; the camera is at (0, 0, height). A ray that points less than ``MIN_DEPRESSION_DEG`` below the
horizon does not meet the ground usefully and is marked invalid (never guessed).

For a ray d (ENU) the ground point is p = height · d_xy / (−d_z). Its first-order change for a change dd
of the ray is dp = height · (dd_xy / (−d_z) + d_xy · dd_z / d_z²): with dd = a × d for a small rotation
about axis a (attitude) and dd = R e_x, R e_y for a step of the normalised image coordinates (pixels,
through the undistortion's local derivative: the inverse of the distortion model's derivative, or central
differences for a model without one). The Jacobians are thus exact to first order and cost one
undistortion call for all points; the covariance is J Jᵀ of one N x 2 x 6 Jacobian.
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
_ATT_CONST = np.array([[0.0, -1.0], [1.0, 0.0]])  # the attitude Jacobian's constant part (see below)


@dataclass
class GroundPoints:
    """``en``: N x 2 east/north offsets (m) of the ground points from the point below the camera;
    ``valid``: N bool; ``cov``: N x 2 x 2 east/north covariance (m²); ``range_m``: N slant ranges."""

    en: np.ndarray
    valid: np.ndarray
    cov: np.ndarray
    range_m: np.ndarray


def _ground(rays: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ground points N x 2, valid, range, −d_z guarded) of N x 3 ENU rays from (0, 0, height)."""
    norm = np.sqrt(np.einsum("ij,ij->i", rays, rays))
    down = -rays[:, 2]
    valid = down > _SIN_MIN * norm
    safe = np.where(valid, down, 1.0)
    t = np.where(valid, height / safe, np.nan)
    return rays[:, :2] * t[:, None], valid, t * norm, safe


def pixel_derivative(camera: CameraModel, px: np.ndarray, norm: np.ndarray) -> np.ndarray:
    """N x (x, y) x (u, v): d(normalised) / d(pixel) at ``px`` (whose undistortion is ``norm``): the camera
    model's own derivative where it has one (plumb_bob, rational_polynomial, none), else central differences
    of the undistortion (one more call, for all points and steps)."""
    dn = camera.pixel_derivative(norm)
    if dn is not None:
        return dn
    n4 = camera.normalised((px[None] + _STEPS).reshape(-1, 2)).reshape(4, len(px), 2)
    return (n4[0::2] - n4[1::2]).transpose(1, 2, 0) / (2 * PIXEL_STEP)


def rays_enu(camera: CameraModel, pixels: np.ndarray, r_enu_optical: np.ndarray) -> np.ndarray:
    """N x 3 ray directions in ENU of the pixels (undistorted through ``camera``)."""
    n = camera.normalised(pixels)
    return n @ r_enu_optical[:, :2].T + r_enu_optical[:, 2]


def project_to_ground(camera: CameraModel, pixels: np.ndarray, r_enu_optical: np.ndarray, height: float,
                      pixel_sigma: float = 0.0, attitude_sigma_rad: float = 0.0,
                      height_sigma: float = 0.0) -> GroundPoints:
    """Cast ``pixels`` (N x 2) through ``camera`` oriented ``r_enu_optical`` (optical axes in ENU) at
    ``height`` m above the ground. Covariance: J Σ Jᵀ with Σ = diag(pixel_sigma² (u, v), attitude_sigma²
    (about east, north, up), height_sigma²)."""
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    if not height > 0:
        raise ValueError(f"height above ground must be > 0 m, got {height:.3f}")
    n = len(px)
    r = r_enu_optical
    # One Jacobian per point, N x (east, north) x 6 sources: pixel u, v | attitude about east, north, up |
    # height, each column scaled by its standard error; the covariance is then J Jᵀ (one product).
    jac = np.zeros((n, 2, 6))
    norm = camera.normalised(px)
    rays = norm @ r[:, :2].T + r[:, 2]
    en, valid, rng, safe = _ground(rays, height)
    q = rays[:, :2] / safe[:, None]  # (d_x, d_y) / (−d_z), N x 2
    if pixel_sigma > 0:  # dd = R e_x, R e_y per unit of normalised x, y (constant vectors)
        dn = pixel_derivative(camera, px, norm) * pixel_sigma  # N x (x, y) x (u, v), times the pixel error
        j_norm = (r[:2, :2] + q[:, :, None] * r[2, :2]) * (height / safe)[:, None, None]  # N x (e, n) x (x, y)
        np.matmul(j_norm, dn, out=jac[:, :, :2])
    if attitude_sigma_rad > 0:  # dd = e_k x d for the ENU axes: J = h [[xy, −(1+x²), −y], [1+y², −xy, x]]
        s = attitude_sigma_rad * height
        perp = q[:, ::-1] * (s, -s)  # s (y, −x)
        jac[:, :, 2:4] = q[:, :, None] * perp[:, None, :] + _ATT_CONST * s
        np.negative(perp, out=jac[:, :, 4])
    if height_sigma > 0:  # the ground point scales with the height
        np.multiply(en, height_sigma / height, out=jac[:, :, 5])
    cov = jac @ jac.transpose(0, 2, 1)
    cov[~valid] = np.nan
    return GroundPoints(en, valid, cov, rng)
