"""Image points → the flat ground plane, with their covariance (pixel, attitude and height error).

The ground is the plane z = 0 of a local ENU frame whose origin lies on the ground straight below the
camera; the camera is at (0, 0, height). A ray that points less than ``MIN_DEPRESSION_DEG`` below the
horizon never meets the ground in front of the camera usefully and is marked invalid (not guessed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import CameraModel
from .rotations import small_rotation

MIN_DEPRESSION_DEG = 3.0
_SIN_MIN = math.sin(math.radians(MIN_DEPRESSION_DEG))
PIXEL_STEP = 0.5  # finite-difference steps of the Jacobians
ANGLE_STEP = 1e-4


@dataclass
class GroundPoints:
    """``en``: N x 2 east/north offsets (m) of the ground points from the point below the camera;
    ``valid``: N bool; ``cov``: N x 2 x 2 east/north covariance (m²); ``range_m``: N slant ranges."""

    en: np.ndarray
    valid: np.ndarray
    cov: np.ndarray
    range_m: np.ndarray


def _intersect(rays: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N x 3 ENU rays from (0, 0, height) → (N x 2 ground points, valid, range)."""
    norm = np.linalg.norm(rays, axis=1)
    down = -rays[:, 2]
    valid = down > _SIN_MIN * norm
    t = np.where(valid, height / np.where(valid, down, 1.0), np.nan)
    return rays[:, :2] * t[:, None], valid, t * norm


def rays_enu(camera: CameraModel, pixels: np.ndarray, r_enu_optical: np.ndarray) -> np.ndarray:
    """N x 3 ray directions in ENU of the pixels (undistorted through ``camera``)."""
    n = camera.normalised(pixels)
    return np.column_stack([n, np.ones(len(n))]) @ r_enu_optical.T


def project_to_ground(camera: CameraModel, pixels: np.ndarray, r_enu_optical: np.ndarray, height: float,
                      pixel_sigma: float = 0.0, attitude_sigma_rad: float = 0.0,
                      height_sigma: float = 0.0) -> GroundPoints:
    """Cast ``pixels`` (N x 2) through ``camera`` oriented ``r_enu_optical`` (optical axes in ENU) at
    ``height`` m above the ground. The covariance is first order: J Σ Jᵀ with Σ = diag(pixel_sigma² (u, v),
    attitude_sigma² (about east, north, up), height_sigma²); the Jacobians by finite differences."""
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    if not height > 0:
        raise ValueError(f"height above ground must be > 0 m, got {height:.3f}")
    rays = rays_enu(camera, px, r_enu_optical)
    en, valid, rng = _intersect(rays, height)
    cols: list[np.ndarray] = []
    sig: list[float] = []
    if pixel_sigma > 0:
        for d in ((PIXEL_STEP, 0.0), (0.0, PIXEL_STEP)):
            e2, _, _ = _intersect(rays_enu(camera, px + d, r_enu_optical), height)
            cols.append((e2 - en) / PIXEL_STEP)
            sig.append(pixel_sigma)
    if attitude_sigma_rad > 0:
        for axis in np.eye(3):
            e2, _, _ = _intersect(rays @ small_rotation(axis * ANGLE_STEP).T, height)
            cols.append((e2 - en) / ANGLE_STEP)
            sig.append(attitude_sigma_rad)
    if height_sigma > 0:
        cols.append(en / height)  # the ground point scales with the height
        sig.append(height_sigma)
    if cols:
        j = np.stack(cols, axis=2)  # N x 2 x K
        s2 = np.square(np.asarray(sig))
        cov = np.einsum("nik,k,njk->nij", j, s2, j)
    else:
        cov = np.zeros((len(px), 2, 2))
    cov[~valid] = np.nan
    return GroundPoints(en, valid, cov, rng)
