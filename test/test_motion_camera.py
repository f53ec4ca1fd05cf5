"""Camera-motion estimation (aerotrack_ros.camera_motion) on warped textured images; box/Kalman warps."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from aerotrack_ros.camera_motion import CameraMotionConfig, CameraMotionEstimator
from aerotrack_ros.core.motion import KalmanBank, as_homography, warp_boxes

H, W = 360, 640


def texture(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.integers(0, 255, (H, W, 3), dtype=np.uint8), (0, 0), 2.0)
    return cv2.addWeighted(base, 0.8, rng.integers(0, 255, (H, W, 3), dtype=np.uint8), 0.2, 0)


def similarity(deg: float, s: float, tx: float, ty: float) -> np.ndarray:
    m = cv2.getRotationMatrix2D((W / 2, H / 2), deg, s)
    m[:, 2] += (tx, ty)
    return np.vstack([m, [0, 0, 1]])


def grid_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between the images of an interior grid under two homographies (px)."""
    xs, ys = np.meshgrid(np.linspace(60, W - 60, 8), np.linspace(60, H - 60, 6))
    p = np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size)])
    pa, pb = a @ p, b @ p
    return float(np.abs(pa[:2] / pa[2] - pb[:2] / pb[2]).max())


@pytest.mark.parametrize("model, truth", [
    ("similarity", similarity(1.5, 1.03, 9.0, -6.0)),
    ("homography", similarity(-1.0, 0.98, -7.0, 4.0) @ np.array([[1, 0.01, 0], [0.005, 1, 0], [2e-5, -1e-5, 1]])),
])
def test_recovers_known_transform(model: str, truth: np.ndarray) -> None:
    prev = texture()
    cur = cv2.warpPerspective(prev, truth, (W, H), borderMode=cv2.BORDER_REFLECT)
    est = CameraMotionEstimator(CameraMotionConfig(model=model))(prev, cur, {})
    assert est is not None and est.shape == (3, 3)
    assert grid_error(est, truth) < 0.5
    assert grid_error(np.eye(3), truth) > 5  # the transform is not trivially near identity


def test_object_masks_are_excluded() -> None:
    """A large object moving against the camera motion does not pull the estimate when masked."""
    truth = similarity(0.0, 1.0, 6.0, 3.0)
    prev = texture(1)
    cur = cv2.warpPerspective(prev, truth, (W, H), borderMode=cv2.BORDER_REFLECT)
    obj = texture(2)[:150, :220]
    prev[100:250, 100:320] = obj
    cur[100:250, 80:300] = obj  # the object moves 20 px left while the ground moves 6 px right
    mask = np.zeros((H, W), bool)
    mask[100:250, 80:320] = True
    est = CameraMotionEstimator()(prev, cur, {1: mask})
    assert est is not None and grid_error(est, truth) < 0.5


def test_featureless_images_give_none_and_bad_input_raises() -> None:
    flat = np.full((H, W, 3), 128, np.uint8)
    assert CameraMotionEstimator()(flat, flat, {}) is None
    with pytest.raises(ValueError, match="shapes differ"):
        CameraMotionEstimator()(flat, flat[:100], {})
    with pytest.raises(ValueError, match="model"):
        CameraMotionConfig(model="affine3d")


def test_warp_boxes_and_kalman_follow_a_similarity() -> None:
    h = similarity(90.0, 2.0, 0.0, 0.0)  # rotate 90° and zoom 2x about the image centre
    boxes = np.array([[W / 2 - 10, H / 2 - 5, W / 2 + 10, H / 2 + 5], [W / 2 + 40, H / 2, W / 2 + 60, H / 2 + 10]])
    out = warp_boxes(h, boxes)
    np.testing.assert_allclose(out[0], [W / 2 - 20, H / 2 - 10, W / 2 + 20, H / 2 + 10], atol=1e-9)
    c = 0.5 * (out[1, :2] + out[1, 2:])
    np.testing.assert_allclose(c, [W / 2 + 10, H / 2 - 100], atol=1e-9)  # (50, 5) → rotated, doubled
    kf = KalmanBank()
    kf.add(np.array([[W / 2 + 10.0, H / 2]]))
    kf.x[0, 2:] = (3.0, 0.0)
    kf.warp(h)
    np.testing.assert_allclose(kf.x[0], [W / 2, H / 2 - 20, 0.0, -6.0], atol=1e-9)
    with pytest.raises(ValueError, match="3x3"):
        as_homography(np.eye(4))
    with pytest.raises(ValueError, match="non-finite"):
        as_homography(np.full((2, 3), np.nan))
