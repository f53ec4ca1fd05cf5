"""Frame-to-frame camera (global) motion for ``lia.camera_motion``, with OpenCV.

Shi-Tomasi corners on the background of the previous frame (tracked objects' masks, dilated, are
excluded), pyramidal Lucas-Kanade flow with a forward-backward check, then a RANSAC fit:
``cv2.estimateAffinePartial2D`` (similarity: pan, roll, zoom; default) or ``cv2.findHomography``.
Runs on a downscaled grey image; the result is a 3x3 matrix in full-resolution pixels mapping the
previous frame onto the current one, or ``None`` when too few background points agree.
Outside ``core`` because core is numpy-only; the pipeline hands an instance to the engine.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from aerotrack_ros.core.types import CropMask

log = logging.getLogger(__name__)


@dataclass
class CameraMotionConfig:
    model: str = "similarity"  # similarity | homography
    max_side: int = 640  # images are downscaled to this longer side for the estimate
    max_corners: int = 400
    min_inliers: int = 12
    ransac_px: float = 3.0  # RANSAC reprojection threshold at full resolution
    fb_max_px: float = 1.0  # forward-backward LK error allowed (downscaled pixels)
    mask_dilate_px: int = 8  # object masks are grown by this much before exclusion

    def __post_init__(self) -> None:
        if self.model not in ("similarity", "homography"):
            raise ValueError(f"camera motion model must be 'similarity' or 'homography', got {self.model!r}")
        if self.max_side < 32 or self.max_corners < 8 or self.min_inliers < 4:
            raise ValueError("camera motion: max_side >= 32, max_corners >= 8, min_inliers >= 4 required")
        if not (self.ransac_px > 0 and self.fb_max_px > 0 and self.mask_dilate_px >= 0):
            raise ValueError("camera motion: ransac_px and fb_max_px must be > 0, mask_dilate_px >= 0")


class CameraMotionEstimator:
    """Callable ``(prev_rgb, rgb, masks) -> 3x3 | None`` for ``AeroTrackEngine(motion_estimator=...)``."""

    def __init__(self, config: CameraMotionConfig | None = None) -> None:
        self.config = config or CameraMotionConfig()
        self.last_inliers = 0

    def _grey(self, image: np.ndarray, scale: float) -> np.ndarray:
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"camera motion needs RGB uint8 H x W x 3 images, got {image.dtype} {image.shape}")
        g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        if scale != 1.0:
            g = cv2.resize(g, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        return g

    def __call__(self, prev: np.ndarray, image: np.ndarray,
                 masks: dict[int, CropMask | np.ndarray] | None = None) -> np.ndarray | None:
        cfg = self.config
        if prev.shape != image.shape:
            raise ValueError(f"camera motion: image shapes differ, {prev.shape} vs {image.shape}")
        h, w = image.shape[:2]
        scale = min(1.0, cfg.max_side / max(h, w))
        g0, g1 = self._grey(prev, scale), self._grey(image, scale)
        bg = np.full(g0.shape, 255, np.uint8)
        if masks:
            fg = np.zeros((h, w), np.uint8)
            for m in masks.values():
                if isinstance(m, CropMask):
                    m.paint(fg, 1)
                elif m is not None and m.shape == (h, w):
                    fg |= m.astype(np.uint8)
            if fg.any():
                fg = cv2.resize(fg, (g0.shape[1], g0.shape[0]), interpolation=cv2.INTER_NEAREST)
                k = max(1, round(2 * cfg.mask_dilate_px * scale) + 1)
                bg[cv2.dilate(fg, np.ones((k, k), np.uint8)) > 0] = 0
        p0 = cv2.goodFeaturesToTrack(g0, cfg.max_corners, 0.01, max(3.0, 8 * scale), mask=bg)
        self.last_inliers = 0
        if p0 is None or len(p0) < cfg.min_inliers:
            return None
        p1, st, _ = cv2.calcOpticalFlowPyrLK(g0, g1, p0, None, winSize=(21, 21), maxLevel=3)
        pb, st_b, _ = cv2.calcOpticalFlowPyrLK(g1, g0, p1, None, winSize=(21, 21), maxLevel=3)
        ok = (st.ravel() == 1) & (st_b.ravel() == 1) & (np.linalg.norm((pb - p0).reshape(-1, 2), axis=1) < cfg.fb_max_px)
        if ok.sum() < cfg.min_inliers:
            return None
        a = p0.reshape(-1, 2)[ok] / scale
        b = p1.reshape(-1, 2)[ok] / scale
        if cfg.model == "similarity":
            m, inl = cv2.estimateAffinePartial2D(a, b, method=cv2.RANSAC, ransacReprojThreshold=cfg.ransac_px)
            if m is not None:
                m = np.vstack([m, [0.0, 0.0, 1.0]])
        else:
            m, inl = cv2.findHomography(a, b, cv2.RANSAC, cfg.ransac_px)
        n_in = int(inl.sum()) if inl is not None else 0
        self.last_inliers = n_in
        if m is None or n_in < cfg.min_inliers or not np.isfinite(m).all():
            log.debug("camera motion: %d inliers, no estimate", n_in)
            return None
        return np.asarray(m, dtype=np.float64)
