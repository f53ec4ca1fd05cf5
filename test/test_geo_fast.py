"""The geo stage's batched fast path (aerotrack_ros/geo: rows of N values, one product per step) against a
straightforward per-track restatement of the same computation kept here: per track the mask's pixel mean,
OpenCV's undistortion of that one point, the ray through the camera onto the ground, the covariance's
Jacobians as 2 x 6 matrices (the distortion model's inverse derivative by np.linalg.inv, or central
differences for equidistant), pymap3d.enu2geodetic, and a least-squares line (np.polyfit) through the
track's positions of the last second — on random tracks, camera models, attitudes and fix covariances."""

from __future__ import annotations

import math
from types import SimpleNamespace

import cv2
import numpy as np
import pymap3d
import pytest

from aerotrack_ros.core.types import CropMask, FrameResult, Instance
from aerotrack_ros.geo.config import GeoConfig
from aerotrack_ros.geo.rotations import R_BODY_OPTICAL, matrix_quat, rpy_matrix
from aerotrack_ros.geo.stage import GeoStage

H, W = 480, 640
CAMERAS = {
    "plumb_bob": ("plumb_bob", [-0.21, 0.047, 0.0012, -0.0008, 0.003], 0.0),
    "plumb_bob4": ("plumb_bob", [-0.1, 0.01, 0.0, 0.0], 0.0),
    "rational": ("rational_polynomial", [0.1, -0.05, 0.001, 0.002, 0.01, 0.05, -0.01, 0.002], 0.0),
    "equidistant": ("equidistant", [0.05, -0.01, 0.002, 0.0], 0.0),
    "pinhole_skew": ("plumb_bob", [], 1.5),
}


def _info(model: str, d: list[float], skew: float) -> SimpleNamespace:
    return SimpleNamespace(k=[510.0, skew, 322.0, 0, 490.0, 236.0, 0, 0, 1], d=d, distortion_model=model,
                           width=W, height=H)


def _undistort(info: SimpleNamespace, px: np.ndarray) -> np.ndarray:
    k, d = np.asarray(info.k, float).reshape(3, 3), np.asarray(info.d, float)
    pts = np.asarray(px, float).reshape(-1, 1, 2)
    if info.distortion_model == "equidistant":
        return cv2.fisheye.undistortPoints(pts, k, d).reshape(-1, 2)
    if not d.any():
        n = (pts.reshape(-1, 2) - k[:2, 2]) / (k[0, 0], k[1, 1])
        n[:, 0] -= k[0, 1] / k[0, 0] * n[:, 1]  # x = (u - cx - s y) / fx
        return n
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9)
    return cv2.undistortPoints(pts, k, d, None, None, None, crit).reshape(-1, 2)


def _dnorm_dpixel(info: SimpleNamespace, px: np.ndarray, n: np.ndarray) -> np.ndarray:
    """2 x 2 d(normalised) / d(pixel) at one point."""
    k, d = np.asarray(info.k, float).reshape(3, 3), list(info.d)
    if info.distortion_model == "equidistant":
        steps = [(0.5, 0), (-0.5, 0), (0, 0.5), (0, -0.5)]
        s = _undistort(info, [px + st for st in steps])
        return np.column_stack([(s[0] - s[1]) / 1.0, (s[2] - s[3]) / 1.0])
    if not any(d):
        return np.linalg.inv(np.array([[k[0, 0], k[0, 1]], [0.0, k[1, 1]]]))
    k1, k2, p1, p2, k3, k4, k5, k6 = (*d, 0.0, 0.0, 0.0, 0.0)[:8]
    x, y = n
    r2 = x * x + y * y
    num, den = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3, 1 + k4 * r2 + k5 * r2**2 + k6 * r2**3
    c = num / den
    dc = ((k1 + 2 * k2 * r2 + 3 * k3 * r2**2) * den - num * (k4 + 2 * k5 * r2 + 3 * k6 * r2**2)) / den**2
    jac = np.array([[c + 2 * dc * x * x + 2 * p1 * y + 6 * p2 * x, 2 * dc * x * y + 2 * p1 * x + 2 * p2 * y],
                    [2 * dc * x * y + 2 * p1 * x + 2 * p2 * y, c + 2 * dc * y * y + 6 * p1 * y + 2 * p2 * x]])
    return np.linalg.inv(np.diag([k[0, 0], k[1, 1]]) @ jac)


def _reference_track(info, r_opt, height, px, cfg, fix_cov):
    """One track: (valid, east/north, covariance 3 x 3, range) — the computation restated per track."""
    n = _undistort(info, px)[0]
    ray = r_opt @ np.array([n[0], n[1], 1.0])
    if not -ray[2] > math.sin(math.radians(3.0)) * np.linalg.norm(ray):
        return False, None, None, None
    t = height / -ray[2]
    en = ray[:2] * t
    q = ray[:2] / -ray[2]
    j_norm = (r_opt[:2, :2] + np.outer(q, r_opt[2, :2])) * t
    j_pix = j_norm @ _dnorm_dpixel(info, px, n) * cfg.pixel_sigma_px
    s = math.radians(cfg.attitude_sigma_deg) * height
    qx, qy = q
    j_att = s * np.array([[qx * qy, -(1 + qx * qx), -qy], [1 + qy * qy, -qx * qy, qx]])
    jac = np.column_stack([j_pix, j_att, en * cfg.height_sigma_m / height])
    cov = np.zeros((3, 3))
    cov[:2, :2] = jac @ jac.T + (fix_cov if fix_cov is not None else 0.0)
    cov[2, 2] = cfg.height_sigma_m ** 2
    return True, en, cov, t * np.linalg.norm(ray)


def _stream(seed: int):
    rng = np.random.default_rng(seed)
    model, d, skew = CAMERAS[list(CAMERAS)[seed % len(CAMERAS)]]
    info = _info(model, d, skew)
    pitch, yaw = rng.uniform(40, 90), rng.uniform(-180, 180)
    cfg = GeoConfig(fix_topic="f", attitude_topic="a", mount_rpy_deg=(0.0, pitch, 0.0), ground_altitude=300.0)
    lat0, lon0 = rng.uniform(-60, 60), rng.uniform(-179, 179)
    frames = []
    n_tracks = int(rng.integers(5, 40))
    start = rng.uniform([0, 0], [W - 120, H - 120], (n_tracks, 2))
    step = rng.uniform(-2, 2, (n_tracks, 2))
    sizes = [(int(rng.integers(3, 20)), int(rng.integers(3, 20))) if rng.random() > 0.15 else (90, 70)
             for _ in range(n_tracks)]
    for k in range(12):
        insts = []
        for j in range(n_tracks):
            if rng.random() < 0.1:
                continue  # a track missing in this frame (ids change between frames)
            h, w = sizes[j]
            crop = rng.random((h, w)) < 0.7
            x, y = start[j] + k * step[j]
            m = CropMask.from_crop(crop, int(x), int(y), (H, W))
            insts.append(Instance(10 + j, j, ["car", "truck", "person"][j % 3], float(rng.random()), m, m.box))
        frames.append(FrameResult(k, 1_000_000_000 + k * 33_333_333, "cam", (H, W), k == 0, 0, insts))
    st = GeoStage(cfg)
    fixes = {}
    for k in range(-2, 15):
        t = 1_000_000_000 + k * 33_333_333
        cov = [rng.uniform(1, 3), rng.uniform(-0.5, 0.5), rng.uniform(1, 3)] if seed % 2 else [math.nan] * 3
        fixes[t] = (lat0 + 2e-6 * k, lon0 - 1e-6 * k, 400.0 + 0.1 * k, cov)
        st.inputs.fix.add(t, [*fixes[t][:3], *cov])
        st.inputs.attitude.add(t, matrix_quat(rpy_matrix(rng.normal(0, 0.03), rng.normal(0, 0.03), math.radians(yaw))))
    return st, info, cfg, frames


@pytest.mark.parametrize("seed", range(10))
def test_fast_path_equals_the_per_track_computation(seed):
    st, info, cfg, frames = _stream(seed)
    history: dict[int, list[tuple[float, np.ndarray]]] = {}
    ref0 = None
    checked_vel = 0
    for r in frames:
        pose = st.pose_at(r.stamp)
        g = st.compute(r, info)
        assert g is not None
        r_opt = pose.r_enu_camera @ R_BODY_OPTICAL
        want = []
        for inst in r.instances:
            if not inst.mask.area:
                continue  # an empty mask (cut off at the image border): no contact point
            ys, xs = np.nonzero(inst.mask.full())
            px = np.array([xs.mean(), ys.mean()])
            ok, en, cov, rng = _reference_track(info, r_opt, pose.height, px, cfg, pose.fix_cov)
            if ok:
                want.append((inst, px, en, cov, rng))
        assert g.ids == [w[0].global_id for w in want]
        assert g.labels == [w[0].label for w in want] and g.scores == [w[0].score for w in want]
        if not want:
            continue
        px = np.array([w[1] for w in want])
        en = np.array([w[2] for w in want])
        np.testing.assert_allclose(g.pixel, px, rtol=0, atol=1e-9)
        np.testing.assert_allclose(g.range_m, [w[4] for w in want], rtol=1e-12)
        cov = np.array([w[3] for w in want])
        np.testing.assert_allclose(g.covariance, cov, rtol=1e-9, atol=1e-12 * np.abs(cov).max())
        lat, lon, alt = pymap3d.enu2geodetic(en[:, 0], en[:, 1], np.zeros(len(en)), pose.lat, pose.lon,
                                             pose.ground_alt)
        np.testing.assert_allclose(g.lat, lat, rtol=0, atol=1e-9)
        np.testing.assert_allclose(g.lon, lon, rtol=0, atol=1e-9)
        np.testing.assert_allclose(g.alt, alt, rtol=0, atol=1e-5)
        # velocity: a line through the track's positions (in the stream's first ENU frame) of the last second
        if ref0 is None:
            ref0 = (pose.lat, pose.lon, pose.ground_alt)
        de, dn, _ = pymap3d.geodetic2enu(pose.lat, pose.lon, pose.ground_alt, *ref0)
        t_s = r.stamp / 1e9
        for k, w in enumerate(want):
            hist = history.setdefault(w[0].global_id, [])
            hist.append((t_s, w[2] + (de, dn)))
            recent = [(t, p) for t, p in hist if t >= t_s - cfg.velocity_window_s]
            span = t_s - recent[0][0]
            assert bool(g.velocity_valid[k]) == (span >= 0.2 - 1e-9)
            if g.velocity_valid[k]:
                ts = np.array([t for t, _ in recent]) - t_s
                ps = np.array([p for _, p in recent])
                np.testing.assert_allclose(g.velocity[k], [np.polyfit(ts, ps[:, i], 1)[0] for i in (0, 1)],
                                           rtol=0, atol=1e-6)
                checked_vel += 1
            else:
                assert np.isnan(g.velocity[k]).all()
    assert checked_vel > 0
