"""The geo outputs' direct encoders (aerotrack_ros.geo_encode) write exactly the bytes rosbags writes for
``geo_tracks_msg`` and for a foxglove_msgs/GeoJSON of the reference GeoJSON text (json.dumps of a document):
on empty frames, odd label lengths, non-ASCII and quoted labels, tracks with and without velocity, frames
with a fix covariance, and the fallback for a non-finite number."""

from __future__ import annotations

import math

import numpy as np

from aerotrack_ros.bag.names import GEO_TRACKS_TYPE, GEOJSON_TYPE
from aerotrack_ros.core.types import CropMask, FrameResult, Instance
from aerotrack_ros.geo.config import GeoConfig
from aerotrack_ros.geo.rotations import matrix_quat, rpy_matrix
from aerotrack_ros.geo.stage import GeoFrame, GeoStage
from aerotrack_ros.geo_encode import geo_tracks_cdr, geojson_cdr, geojson_cdr_fast
from aerotrack_ros.geo_frames import geo_tracks_msg, geojson_message, geojson_reference, geojson_text
from aerotrack_ros.messages import MessageFactory

F = MessageFactory()
INFO = type("I", (), {"k": [500.0, 0, 320, 0, 500.0, 256, 0, 0, 1], "d": [-0.1, 0.01, 0, 0, 0],
                      "distortion_model": "plumb_bob", "width": 640, "height": 512})()
LABELS = ["car", "red truck", "", "vélo", 'a "quoted"\\ one', "bus stop 12345", "車"]


def _geo_frames() -> list:
    rng = np.random.default_rng(5)
    st = GeoStage(GeoConfig(fix_topic="f", attitude_topic="a", mount_rpy_deg=(0.0, 60.0, 0.0), ground_altitude=400.0))
    for k in range(-2, 40):
        cov = [2.0, 0.3, 1.5] if k % 2 else [math.nan] * 3
        st.inputs.fix.add(1_000_000_000 + k * 33_333_333, [47.0 + k * 1e-6, 8.0, 500.0, *cov])
        st.inputs.attitude.add(1_000_000_000 + k * 33_333_333, matrix_quat(rpy_matrix(0.0, 0.01 * k, 0.3)))
    out = []
    for k in range(30):
        insts = []
        for j in range(k % 8):
            m = CropMask.from_crop(rng.random((int(rng.integers(2, 12)), int(rng.integers(2, 12)))) < 0.7,
                                   200 + 30 * j + k, 100 + 20 * j, (512, 640))
            if m.area:
                insts.append(Instance(1 + j * 37, j, LABELS[(k + j) % len(LABELS)], float(rng.random()), m, m.box))
        g = st.compute(FrameResult(k, 1_000_000_000 + k * 33_333_333, "cam" + "x" * (k % 3),
                                   (512, 640), k % 5 == 0, k // 5, insts), INFO)
        assert g is not None
        out.append(g)
    assert any(g.velocity_valid.any() for g in out) and any(not g.ids for g in out)
    return out


def test_geo_outputs_are_the_serialised_bytes():
    for g in _geo_frames():
        assert geo_tracks_cdr(g) == F.serialize(geo_tracks_msg(F, g), GEO_TRACKS_TYPE)
        ref = geojson_reference(g)
        assert geojson_text(g) == ref
        want = F.serialize(F.store.types[GEOJSON_TYPE](geojson=ref), GEOJSON_TYPE)
        assert geojson_cdr_fast(g) == want == geojson_cdr(ref) == geojson_message(g)


def test_geojson_falls_back_to_json_for_a_non_finite_number():
    g = next(g for g in _geo_frames() if len(g.ids) > 1)
    g.covariance = g.covariance.copy()
    g.covariance[1, 0, 0] = math.inf
    assert geojson_cdr_fast(g) is None and geojson_text(g) == geojson_reference(g) and "Infinity" in geojson_text(g)
    g.covariance[1, 0, 0] = 1.0
    g.scores = [math.nan, *g.scores[1:]]  # json.dumps writes NaN: the reference's text, from it
    assert geojson_cdr_fast(g) is None and geojson_text(g) == geojson_reference(g) and "NaN" in geojson_text(g)


def test_geo_tracks_bytes_for_every_label_length_and_alignment():
    """The encoder's three layouts: every label of one length (the first row's padding differs from the
    others' or not), and mixed lengths (rows cut from a common slot) — against rosbags for 0..12-byte labels."""
    st = GeoStage(GeoConfig(fix_topic="f", attitude_topic="a", mount_rpy_deg=(0.0, 70.0, 0.0), ground_altitude=400.0))
    st.inputs.fix.add(0, [47.0, 8.0, 500.0, math.nan, math.nan, math.nan])
    st.inputs.attitude.add(0, matrix_quat(rpy_matrix(0.0, 0.0, 0.3)))
    rng = np.random.default_rng(1)
    label_sets = [["x" * n] * k for n in range(13) for k in (1, 2, 3)] + [["car", "truck", "a", "cars"], ["é" * 3, "b"]]
    for frame_id in ("c", "cam", "camera"):  # the header's length moves nothing after the 8-aligned doubles
        for labels in label_sets:
            insts = []
            for j, label in enumerate(labels):
                m = CropMask.from_crop(np.ones((4, 6), bool), 100 + 40 * j, 200, (512, 640))
                insts.append(Instance(j + 1, j, label, float(rng.random()), m, m.box))
            g = st.compute(FrameResult(0, 0, frame_id, (512, 640), True, 0, insts), INFO)
            assert geo_tracks_cdr(g) == F.serialize(geo_tracks_msg(F, g), GEO_TRACKS_TYPE), labels
            assert geojson_text(g) == geojson_reference(g)


def _frame_of(lon: np.ndarray, lat: np.ndarray, sigma: np.ndarray, speed: np.ndarray) -> GeoFrame:
    """A geo frame with these numbers (one track each; every third without a velocity)."""
    g = next(g for g in _geo_frames() if g.ids)
    n = len(lon)
    cov = np.zeros((n, 3, 3))
    cov[:, 0, 0] = cov[:, 1, 1] = sigma**2
    ok = np.arange(n) % 3 != 0
    vel = np.where(ok[:, None], np.column_stack([speed, np.zeros(n)]), np.nan)
    return GeoFrame(g.stamp, g.frame_id, g.frame_index, g.pose, list(range(1, n + 1)), ["car"] * n, [0.5] * n,
                    lat, lon, np.zeros(n), cov, vel, ok, np.zeros((n, 2)), np.ones(n))


def test_numbers_are_written_as_json_dumps_writes_them():
    """The compiled writer's numbers are json.dumps' (repr's) texts of the reference's rounded numbers: every
    magnitude it takes (1e-4 <= |v| < 1e6 for lon/lat, 2-decimal sigma / speed below 1e12), 0-8 decimals
    (8.0, 47.5, ...), either sign, -0.0, values at a rounding half; below 1e-4 (repr's exponent form) it
    declines and the message comes from json.dumps, the same bytes."""
    rng = np.random.default_rng(3)
    n = 4000
    sign = rng.choice([-1.0, 1.0], n)
    sets = [rng.uniform(1e-4, 1e6, n) * sign, 8 + rng.uniform(0, 1e-2, n), (47 + rng.uniform(0, 1e-2, n)).round(5),
            (rng.uniform(1, 1e5, n) * sign).round(0), rng.uniform(1e-4, 1, n) * sign, np.full(n, -0.0),
            (rng.integers(1, 10**9, n) + 0.5) * 1e-8 * sign, np.r_[[1e-5, 3e-9, -2e-9], np.full(n - 3, 8.0)]]
    for k, v in enumerate(sets):
        other = sets[(k + 1) % len(sets)]
        sigma = np.abs(rng.choice([rng.uniform(0, 1e11, n), rng.uniform(0, 20, n), np.full(n, 0.005)]))
        speed = np.abs(rng.uniform(0, 60, n) if k % 2 else (rng.integers(0, 10**6, n) + 0.5) / 100)
        g = _frame_of(v, other, sigma, speed)
        ref = geojson_reference(g)
        want = F.serialize(F.store.types[GEOJSON_TYPE](geojson=ref), GEOJSON_TYPE)
        fast = geojson_cdr_fast(g)
        small = bool(((np.abs(v.round(8)) < 1e-4) & (v.round(8) != 0)).any() |
                     ((np.abs(other.round(8)) < 1e-4) & (other.round(8) != 0)).any())
        assert (fast is None) == small, k
        assert geojson_message(g) == want and geojson_text(g) == ref, k
