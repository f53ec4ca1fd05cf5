"""Image points → the flat ground plane, with their covariance (pixel, attitude and height error).

The ground is the plane z = 0 of a local ENU frame whose origin lies on the ground straight below the
camera; the camera is at (0, 0, height). A ray that points less than ``MIN_DEPRESSION_DEG`` below the
horizon does not meet the ground usefully and is marked invalid (never guessed).

For a ray d (ENU) the ground point is p = height · d_xy / (−d_z). Its first-order change for a change dd
of the ray is dp = height · (dd_xy / (−d_z) + d_xy · dd_z / d_z²): with dd = a × d for a small rotation
about axis a (attitude) and dd = R e_x, R e_y for a step of the normalised image coordinates (pixels,
through the undistortion's own local derivative). The Jacobians are thus exact to first order and cost
one undistortion call for all points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import CameraModel

MIN_DEPRESSION_DEG = 3.0
_SIN_MIN = math.sin(math.radians(MIN_DEPRESSION_DEG))
PIXEL_STEP = 0.5  # central-difference step of the undistortion's derivative, px
# the point itself and its steps +u, −u, +v, −v
_STEPS = np.array([[0.0, 0.0], [PIXEL_STEP, 0.0], [-PIXEL_STEP, 0.0], [0.0, PIXEL_STEP], [0.0, -PIXEL_STEP]])[:, None]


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
    if pixel_sigma > 0:  # one undistortion call: the points and central steps in u and in v
        n5 = camera.normalised((px[None] + _STEPS).reshape(-1, 2)).reshape(5, n, 2)
        norm = n5[0]
        # d(x, y) / d(u, v) by central differences, as (x, y) x (u, v) x N
        dn = ((n5[1::2] - n5[2::2]) / (2 * PIXEL_STEP)).transpose(2, 0, 1)
    else:
        norm = camera.normalised(px)
    r = r_enu_optical
    rays = norm @ r[:, :2].T + r[:, 2]
    en, valid, rng, safe = _ground(rays, height)
    # The covariance per component (east, north) x (east, north) x N, each source in closed form: a few
    # operations on length-N rows instead of N small matrix products.
    cov2 = np.zeros((2, 2, n))
    q = rays[:, :2].T / safe  # (d_x, d_y) / (−d_z), 2 x N
    if pixel_sigma > 0:  # dd = R e_x, R e_y per unit of normalised x, y (constant vectors)
        j_norm = (height / safe) * (r[:2, :2, None] + q[:, None, :] * r[2, :2, None])  # (e, n) x (x, y) x N
        j_pix = (j_norm[:, :, None, :] * dn[None]).sum(1)  # (e, n) x (u, v) x N
        cov2 += pixel_sigma ** 2 * (j_pix[:, None] * j_pix[None]).sum(2)
    if attitude_sigma_rad > 0:  # dd = e_k x d for the ENU axes: J = h [[xy, −(1+x²), −y], [1+y², −xy, x]]
        q2 = q * q
        xy = q[0] * q[1]
        s2 = (attitude_sigma_rad * height) ** 2
        cov2[0, 0] += s2 * (xy * xy + (1 + q2[0]) ** 2 + q2[1])
        cov2[1, 1] += s2 * ((1 + q2[1]) ** 2 + xy * xy + q2[0])
        c_en = s2 * xy * (1 + q2[0] + q2[1])
        cov2[0, 1] += c_en
        cov2[1, 0] += c_en
    if height_sigma > 0:  # the ground point scales with the height
        j_h = en.T * (height_sigma / height)
        cov2 += j_h[:, None] * j_h[None]
    cov = cov2.transpose(2, 0, 1)
    cov[~valid] = np.nan
    return GroundPoints(en, valid, cov, rng)
