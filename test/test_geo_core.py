"""Geo core (aerotrack_ros/geo): projection, undistortion, WGS84, pose matching, velocity, covariance — exact numbers."""

from __future__ import annotations

import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pymap3d
import pytest

from aerotrack_ros.core.types import CropMask, FrameResult, Instance
from aerotrack_ros.geo.camera import CameraModel
from aerotrack_ros.geo.config import GeoConfig
from aerotrack_ros.geo.poses import PoseInputs, PoseUnavailable, SampleBuffer
from aerotrack_ros.geo.projection import pixel_derivative, project_to_ground
from aerotrack_ros.geo.rotations import R_BODY_OPTICAL, matrix_quat, quat_matrix, rpy_matrix, slerp
from aerotrack_ros.geo.stage import GeoStage, contact_points
from aerotrack_ros.geo.velocity import VelocityTracker
from aerotrack_ros.geo.wgs84 import LocalFrame, distance_m

F, CX, CY = 500.0, 320.0, 256.0


def info(d=(), model="plumb_bob", w=640, h=512):
    return SimpleNamespace(k=[F, 0, CX, 0, F, CY, 0, 0, 1], d=list(d), distortion_model=model, width=w, height=h)


def cam(**kw):
    return CameraModel.from_camera_info(info(**kw))


def r_opt(roll=0.0, pitch=90.0, yaw=0.0):
    """Level vehicle heading ``yaw`` (ENU, deg from east), camera mounted ``pitch`` deg down (90 = nadir)."""
    return rpy_matrix(0, 0, math.radians(yaw)) @ rpy_matrix(math.radians(roll), math.radians(pitch), 0) @ R_BODY_OPTICAL


def test_nadir_axes_and_scale():
    # vehicle heading east: image up = east (forward), image right = south; 100 m / 500 px = 0.2 m per px
    g = project_to_ground(cam(), [[CX, CY], [CX + 50, CY], [CX, CY - 50]], r_opt(), 100.0)
    np.testing.assert_allclose(g.en, [[0, 0], [0, -10], [10, 0]], atol=1e-9)
    assert g.valid.all()
    np.testing.assert_allclose(g.range_m, [100, math.hypot(100, 10), math.hypot(100, 10)], rtol=1e-12)


def test_heading_north_rotates_the_footprint():
    g = project_to_ground(cam(), [[CX, CY - 50], [CX + 50, CY]], r_opt(yaw=90.0), 100.0)
    np.testing.assert_allclose(g.en, [[0, 10], [10, 0]], atol=1e-9)  # forward = north, right = east


def test_oblique_30_degrees_and_horizon():
    g = project_to_ground(cam(), [[CX, CY], [CX, CY - 1000]], r_opt(pitch=60.0), 100.0)
    np.testing.assert_allclose(g.en[0], [100 * math.tan(math.radians(30)), 0], atol=1e-9)
    assert g.valid.tolist() == [True, False]  # 1000 px up is above the horizon: never guessed
    assert np.isnan(g.en[1]).all() and np.isnan(g.cov[1]).all()


def test_distortion_round_trip_through_opencv():
    d = [-0.21, 0.047, 0.0012, -0.0008, 0.0]
    c = cam(d=d)
    n = np.array([[0.1, 0.05], [-0.3, 0.2], [0.0, 0.0]])
    np.testing.assert_allclose(c.normalised(c.project(n)), n, atol=1e-9)
    # a ground point seen through the distorted camera projects back onto itself
    r = r_opt(pitch=70.0, yaw=30.0)
    p = np.array([12.0, 40.0, -100.0])  # ground point relative to the camera
    ray_opt = r.T @ p
    px = c.project(ray_opt[:2] / ray_opt[2])
    np.testing.assert_allclose(project_to_ground(c, px, r, 100.0).en[0], p[:2], atol=1e-6)
    fish = cam(d=[0.05, -0.01, 0.002, 0.0], model="equidistant")
    np.testing.assert_allclose(fish.normalised(fish.project(n)), n, atol=1e-7)


@pytest.mark.parametrize(("d", "model", "skew"), [
    ([-0.21, 0.047, 0.0012, -0.0008, 0.0], "plumb_bob", 0.0), ([-0.1, 0.01, 0.0, 0.0], "plumb_bob", 0.0),
    ([0.1, -0.05, 0.001, 0.002, 0.01, 0.05, -0.01, 0.002], "rational_polynomial", 0.0), ([], "plumb_bob", 2.0),
    ([0.05, -0.01, 0.002, 0.0], "equidistant", 0.0)])
def test_pixel_derivative_is_the_undistortion_derivative(d, model, skew):
    """The covariance's d(normalised)/d(pixel): the distortion model's analytic inverse derivative where it
    has one, central differences of the undistortion otherwise (equidistant); both equal a fine central
    difference of :meth:`CameraModel.normalised` (OpenCV's undistortion)."""
    c = CameraModel.from_camera_info(SimpleNamespace(k=[F, skew, CX, 0, 480.0, CY, 0, 0, 1], d=d,
                                                     distortion_model=model, width=640, height=512))
    px = np.random.default_rng(3).uniform([0, 0], [640, 512], (50, 2))
    h = 0.05
    steps = c.normalised((px[None] + np.array([[h, 0], [-h, 0], [0, h], [0, -h]])[:, None]).reshape(-1, 2))
    s4 = steps.reshape(4, -1, 2)
    fine = np.stack([(s4[0] - s4[1]) / (2 * h), (s4[2] - s4[3]) / (2 * h)], axis=2)  # N x (x, y) x (u, v)
    assert (c.pixel_derivative(c.normalised(px)) is None) == (model == "equidistant")
    got = pixel_derivative(c, px, c.normalised(px))
    np.testing.assert_allclose(got, fine, rtol=0, atol=1e-6 * np.abs(fine).max())


def test_camera_info_checks_and_scaling():
    with pytest.raises(ValueError, match="uncalibrated"):
        CameraModel.from_camera_info(SimpleNamespace(k=[0] * 9, d=[], distortion_model="plumb_bob", width=640,
                                                     height=512))
    with pytest.raises(ValueError, match="not supported"):
        CameraModel.from_camera_info(info(model="weird"))
    half = CameraModel.from_camera_info(info(), (256, 320))  # a stream at half resolution
    np.testing.assert_allclose(half.k, [[250, 0, 160], [0, 250, 128], [0, 0, 1]])


def test_local_frame_forward_map_is_pymap3d():
    """The frame's forward map (geodetic → ENU: to_enu; the compiled Newton step writes the same formulas) against
    pymap3d.geodetic2enu: equal within 1e-8 m (pymap3d subtracts ECEF coordinates of ~6e6 m: ~1e-9 m of
    rounding; the frame does not)."""
    rng = np.random.default_rng(4)
    for lat0, lon0, alt0 in ((47.3769, 8.5417, 408.0), (-33.9, 151.2, -20.0), (78.2, -15.6, 1200.0),
                             (0.001, 179.999, 0.0)):
        f = LocalFrame(lat0, lon0, alt0)
        lat, lon = lat0 + rng.normal(0, 0.02, 50), lon0 + rng.normal(0, 0.02, 50)
        alt = alt0 + rng.normal(0, 50, 50)
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt, lat0, lon0, alt0)
        got = np.array([f.to_enu(a, b, c) for a, b, c in zip(lat.tolist(), lon.tolist(), alt.tolist(), strict=True)])
        np.testing.assert_allclose(got, np.array([e, n, u]).T, rtol=0, atol=1e-8)


def test_wgs84_axes_are_pymap3d_and_replay_starts_without_it():
    from aerotrack_ros.geo import wgs84

    ell = pymap3d.Ellipsoid.from_name("wgs84")
    assert (wgs84._A, wgs84._B) == (ell.semimajor_axis, ell.semiminor_axis)
    # pymap3d (~0.2 s of imports) and numba (~0.5 s) load only when a geo frame is made: not for a replay or a
    # node without geo inputs
    code = ("import sys, aerotrack_ros.cli.replay, aerotrack_ros.ros.node; "
            "print('pymap3d' in sys.modules, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "False False", out.stdout + out.stderr


def test_local_frame_matches_pymap3d():
    f = LocalFrame(47.3769, 8.5417, 408.0)
    e, n = np.array([0.0, 100.0, -350.0, 480.0, 900.0, -1400.0]), np.array([0.0, 50.0, 200.0, -120.0, 400.0, -1400])
    lat, lon, alt = f.to_geodetic(e, n)
    lat2, lon2, alt2 = pymap3d.enu2geodetic(e, n, np.zeros(6), f.lat, f.lon, f.alt)
    assert distance_m(lat, lon, lat2, lon2).max() < 1e-3  # equal to pymap3d's enu2geodetic within 1 mm to 2 km
    np.testing.assert_allclose(alt, alt2, atol=1e-3)
    near = LocalFrame(47.3769 + 8e-4, 8.5417 - 8e-4, 420.0)  # ~100 m away: reuses the derivatives above
    la, lo, al = near.to_geodetic(e, n)
    la2, lo2, al2 = pymap3d.enu2geodetic(e, n, np.zeros(6), near.lat, near.lon, near.alt)
    assert distance_m(la, lo, la2, lo2).max() < 1e-3
    np.testing.assert_allclose(al, al2, atol=1e-3)
    np.testing.assert_allclose(f.to_enu(float(lat[1]), float(lon[1]), float(alt[1]))[:2], [100, 50], atol=0.005)


def test_quaternions_and_slerp():
    r = rpy_matrix(0.1, -0.4, 2.0)
    np.testing.assert_allclose(quat_matrix(matrix_quat(r)), r, atol=1e-12)
    q0, q1 = matrix_quat(rpy_matrix(0, 0, 0)), matrix_quat(rpy_matrix(0, 0, math.radians(90)))
    np.testing.assert_allclose(quat_matrix(slerp(q0, q1, 0.5)), rpy_matrix(0, 0, math.radians(45)), atol=1e-12)
    with pytest.raises(ValueError, match="not a rotation"):
        quat_matrix(np.zeros(4))


def test_sample_matching_rule():
    b = SampleBuffer("fix")
    with pytest.raises(PoseUnavailable) as e:
        b.at(0, 50_000_000)
    assert e.value.cause == "missing_pose"
    b.add(0, [10.0])
    b.add(100_000_000, [20.0])
    assert b.at(25_000_000, 80_000_000)[0] == pytest.approx(12.5)  # both within 80 ms: interpolated
    assert b.at(25_000_000, 50_000_000)[0] == 10.0  # the later one is 75 ms away: only the earlier counts
    assert b.at(60_000_000, 50_000_000)[0] == 20.0  # only the later one within tolerance
    assert b.at(100_000_000, 0)[0] == 20.0  # exact stamp
    with pytest.raises(PoseUnavailable) as e:
        b.at(200_000_000, 50_000_000)
    assert e.value.cause == "stale_pose" and "0.100 s" in str(e.value)
    b.add(50_000_000, [0.0])  # out of order: sorted in
    assert b.at(75_000_000, 50_000_000)[0] == pytest.approx(10.0)


def test_pose_inputs_compose_attitude_mount_and_ground():
    p = PoseInputs(GeoConfig().mount, ground_altitude=400.0, tolerance_s=0.1)
    p.fix.add(0, [47.0, 8.0, 500.0, np.nan, np.nan, np.nan])
    p.attitude.add(0, matrix_quat(rpy_matrix(0, 0, math.radians(90))))
    pose = p.pose_at(10_000_000)
    assert pose.height == pytest.approx(100.0) and pose.fix_cov is None
    np.testing.assert_allclose(pose.r_enu_camera @ [1, 0, 0], [0, 0, -1], atol=1e-12)  # nadir
    np.testing.assert_allclose(pose.r_enu_camera @ [0, 0, 1], [0, 1, 0], atol=1e-12)  # image top = north
    g = PoseInputs(np.eye(3), 0.0, 0.1, use_gimbal=True, use_range=True)
    g.fix.add(0, [47.0, 8.0, 500.0, 4.0, 0.0, 4.0])
    g.gimbal.add(0, matrix_quat(rpy_matrix(0, math.radians(60), 0)))
    g.range.add(0, [80.0])
    pose = g.pose_at(0)
    assert (pose.height, pose.ground_alt) == (80.0, 420.0)
    np.testing.assert_allclose(pose.fix_cov, 4 * np.eye(2))
    with pytest.raises(PoseUnavailable) as e:
        g.pose_at(500_000_000)
    assert e.value.cause == "stale_pose"


def test_velocity_least_squares():
    v = VelocityTracker(window_s=1.0)
    for k in range(40):
        t = k / 30
        vel, ok = v.update(t, [7, 9], np.array([[10 * t, 3.0], [0.0, -2 * t + 5]]).T)
    np.testing.assert_allclose(vel, [[10, 0], [0, -2]], atol=1e-9)
    assert ok.all()
    vel, ok = v.update(40 / 30, [11], np.array([[0.0], [0.0]]))  # a new track: no velocity yet
    assert not ok[0] and np.isnan(vel[0]).all()
    vel, ok = v.update(10.0, [7], np.array([[0.0], [0.0]]))  # seen again after the window: history dropped
    assert not ok[0]


def test_velocity_within_the_first_ring_of_samples():
    """A young track (fewer samples than the ring holds: unset slots) gets a finite velocity once valid."""
    v = VelocityTracker(window_s=1.0)
    for k in range(12):
        vel, ok = v.update(k / 30, [3], np.array([[4.0 * k / 30], [1.0]]))
    assert ok[0]
    np.testing.assert_allclose(vel, [[4.0, 0.0]], atol=1e-9)


def test_covariance_first_order_values():
    c = cam()
    g = project_to_ground(c, [[CX, CY]], r_opt(), 100.0, attitude_sigma_rad=math.radians(1.0))
    np.testing.assert_allclose(np.sqrt(np.diag(g.cov[0])), [100 * math.radians(1.0)] * 2, rtol=1e-4)
    g = project_to_ground(c, [[CX, CY]], r_opt(), 100.0, pixel_sigma=2.0)
    np.testing.assert_allclose(np.sqrt(np.diag(g.cov[0])), [0.4, 0.4], rtol=1e-6)
    g = project_to_ground(c, [[CX + 250, CY]], r_opt(), 100.0, height_sigma=1.0)
    assert math.sqrt(g.cov[0, 1, 1]) == pytest.approx(0.5, rel=1e-9)  # 50 m off-nadir: 0.5 m per m of height


def test_covariance_contains_true_error_under_attitude_noise():
    """1° attitude noise per axis, oblique 30°: the 95 % ellipse holds the true error in ~95 % of 3000 draws."""
    rng = np.random.default_rng(5)
    c = cam()
    r = r_opt(pitch=60.0, yaw=20.0)
    px = rng.uniform([0, 0], [640, 512], (3000, 2))
    truth = project_to_ground(c, px, r, 100.0).en
    inside = []
    sig = math.radians(1.0)
    from aerotrack_ros.geo.rotations import small_rotation

    for i in range(len(px)):
        noisy = small_rotation(rng.normal(0, sig, 3)) @ r
        g = project_to_ground(c, px[i:i + 1], noisy, 100.0, attitude_sigma_rad=sig, pixel_sigma=0.0)
        if g.valid[0]:
            d = truth[i] - g.en[0]
            inside.append(d @ np.linalg.solve(g.cov[0], d) <= 5.991)
    assert 0.93 <= np.mean(inside) <= 0.97


def _instance(gid, crop, x0, y0, size=(512, 640)):
    m = CropMask.from_crop(crop, x0, y0, size)
    return Instance(gid, gid, "car", 0.9, m, m.box)


def test_contact_points_centroid_and_bottom_centre():
    crop = np.zeros((10, 6), bool)
    crop[2:10, 1:5] = True  # 8 rows x 4 cols
    inst = _instance(3, crop, 100, 200)
    idx, px = contact_points([inst], "centroid")
    assert idx == [0]
    np.testing.assert_allclose(px, [[102.5, 205.5]])
    _, px = contact_points([inst], "bottom_centre")
    np.testing.assert_allclose(px, [[102.5, 209.5]])  # box x 101..104, last row 209: bottom edge 209.5


def test_centroids_of_small_and_large_masks_equal_the_pixel_mean():
    rng = np.random.default_rng(2)
    insts = []
    for k, (h, w) in enumerate([(7, 12), (100, 80), (30, 64), (65, 3)]):  # batch and one-by-one paths
        crop = rng.random((h, w)) < 0.6
        crop[0, 0] = True
        insts.append(_instance(k + 1, crop, 10 + 5 * k, 20 + 3 * k))
    _, px = contact_points(insts)
    for inst, p in zip(insts, px, strict=True):
        ys, xs = np.nonzero(inst.mask.full())
        np.testing.assert_allclose(p, [xs.mean(), ys.mean()], atol=1e-9)
    # a frame's usual mix: many small masks of different sizes (one selection + reduceat), an empty one
    # (skipped: its index is absent), a large one, and masks all of one size (one product)
    mixed = [_instance(k + 1, rng.random((int(rng.integers(1, 65)), int(rng.integers(1, 65)))) < 0.5,
                       int(rng.integers(0, 500)), int(rng.integers(0, 400))) for k in range(40)]
    mixed.insert(7, _instance(99, np.zeros((4, 4), bool), 5, 5))
    mixed.append(insts[1])
    same = [_instance(k + 1, rng.random((10, 22)) < 0.7, 30 * k, 17 * k) for k in range(12)]
    wide = rng.random((9, 30)) < 0.6
    strided = CropMask(40, 60, wide[:, 3:17], (512, 640), int(np.count_nonzero(wide[:, 3:17])))  # a view
    assert not strided.crop.flags.c_contiguous
    strided_group = [*same[:3], Instance(50, 50, "car", 0.9, strided, strided.box)]
    for group in (mixed, same, strided_group):
        idx, px = contact_points(group)
        assert idx == [i for i, inst in enumerate(group) if inst.mask.area] and len(px) == len(idx)
        for i, p in zip(idx, px, strict=True):
            ys, xs = np.nonzero(group[i].mask.full())
            np.testing.assert_allclose(p, [xs.mean(), ys.mean()], rtol=0, atol=1e-9)


def test_stage_end_to_end_lat_lon():
    cfg = GeoConfig(fix_topic="fix", attitude_topic="imu", ground_altitude=400.0, pose_tolerance_s=0.05)
    st = GeoStage(cfg)
    st.inputs.fix.add(0, [47.0, 8.0, 500.0, np.nan, np.nan, np.nan])
    st.inputs.attitude.add(0, matrix_quat(np.eye(3)))  # heading east
    crop = np.ones((5, 5), bool)
    inst = _instance(4, crop, int(CX) - 2, int(CY) - 52)  # centroid (CX, CY - 50): 10 m east
    r = FrameResult(0, 0, "camera", (512, 640), True, 0, [inst])
    out = st.compute(r, info())
    assert [t.global_id for t in out.tracks] == [4]
    lat, lon, _ = pymap3d.enu2geodetic(10.0, 0.0, 0.0, 47.0, 8.0, 400.0)
    assert distance_m(out.tracks[0].lat, out.tracks[0].lon, lat, lon) < 1e-3
    assert out.tracks[0].alt == pytest.approx(400.0, abs=1e-3)
    assert st.compute(FrameResult(1, 200_000_000, "camera", (512, 640), False, 0, [inst]), info()) is None
    assert st.compute(r, None) is None
    assert st.values() == {"geo.frames": 1, "geo.skipped.no_camera_info": 1, "geo.skipped.stale_pose": 1,
                           "geo.tracks": 1}


def test_generator_camera_is_the_pinhole_model_the_node_inverts():
    """sim/geo_camera.py's homography (what the images are rendered with) and the geo core's projection are
    inverse to each other: pixel → ground (geo core) → world px → pixel (homography) is the identity."""
    from aerotrack_ros.sim.geo_camera import GeoCamera

    cam = GeoCamera(pitch_deg=30.0, heading_deg=30.0, yaw_deg=5.0)
    world, ppm, size = (1536, 1228), 5.0, (640, 512)
    u = 0.3
    hm = cam.homography(1.5, 5.0, u, world, ppm, size)
    c = cam.position(1.5, 5.0, u)
    model = CameraModel.from_camera_info(SimpleNamespace(k=cam.k_matrix(ppm, *size).reshape(9), d=[],
                                                         distortion_model="plumb_bob", width=640, height=512))
    px = np.array([[10.0, 20.0], [320.0, 256.0], [600.0, 500.0]])
    g = project_to_ground(model, px, cam.camera_rotation(u) @ R_BODY_OPTICAL, c[2])
    en = g.en + c[:2]
    wpx = np.column_stack([en[:, 0] * ppm + world[0] / 2, -en[:, 1] * ppm + world[1] / 2, np.ones(3)])
    back = wpx @ hm.T
    np.testing.assert_allclose(back[:, :2] / back[:, 2:], px, atol=1e-6)


def test_covariance_equals_finite_differences_off_axis():
    """The closed-form Jacobians against central differences of the projection itself (oblique, off-centre,
    with distortion): attitude about E, N, U and pixel u, v."""
    from aerotrack_ros.geo.rotations import small_rotation

    c = cam(d=[-0.2, 0.04, 0.001, -0.002, 0.0])
    r = r_opt(pitch=55.0, yaw=-35.0)
    px = np.array([[80.0, 90.0], [600.0, 420.0]])
    h, eps = 80.0, 1e-6
    cols = []
    for axis in np.eye(3):
        plus = project_to_ground(c, px, small_rotation(axis * eps) @ r, h).en
        minus = project_to_ground(c, px, small_rotation(-axis * eps) @ r, h).en
        cols.append((plus - minus) / (2 * eps))
    j = np.stack(cols, axis=2)
    want = np.einsum("nik,njk->nij", j, j) * math.radians(1.0) ** 2
    got = project_to_ground(c, px, r, h, attitude_sigma_rad=math.radians(1.0)).cov
    np.testing.assert_allclose(got, want, rtol=1e-5)
    cols = [(project_to_ground(c, px + d, r, h).en - project_to_ground(c, px - d, r, h).en) / 0.02
            for d in ((0.01, 0.0), (0.0, 0.01))]
    j = np.stack(cols, axis=2)
    np.testing.assert_allclose(project_to_ground(c, px, r, h, pixel_sigma=1.0).cov, j @ j.transpose(0, 2, 1),
                               rtol=1e-4, atol=1e-8)
