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
from aerotrack_ros.geo.stage import GeoStage
from aerotrack_ros.geo_encode import _rounded_texts, geo_tracks_cdr, geojson_cdr, geojson_fast
from aerotrack_ros.geo_frames import geo_tracks_msg, geojson_reference, geojson_text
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
        assert geojson_fast(g) == ref == geojson_text(g)
        assert geojson_cdr(ref) == F.serialize(F.store.types[GEOJSON_TYPE](geojson=ref), GEOJSON_TYPE)


def test_geojson_falls_back_to_json_for_a_non_finite_number():
    g = next(g for g in _geo_frames() if len(g.ids) > 1)
    g.covariance = g.covariance.copy()
    g.covariance[1, 0, 0] = math.inf
    assert geojson_fast(g) is None and geojson_text(g) == geojson_reference(g) and "Infinity" in geojson_text(g)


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
            assert geojson_fast(g) == geojson_reference(g)


def test_rounded_coordinates_are_written_as_repr_writes_them():
    """geojson_fast's lon/lat text (``%.8f``, trailing zeros dropped) is ``repr`` of the rounded number, as
    json.dumps writes it: 8-decimal numbers of every magnitude the fast form takes (1 <= |v| < 1e7), with
    0-8 decimals (8.0, 47.5, ...), either sign, and the ones it leaves to repr (|v| < 1, 1e7, NaN)."""
    rng = np.random.default_rng(3)
    v = rng.uniform(1.0, 1e7, 20_000) * rng.choice([-1.0, 1.0], 20_000)
    v = np.concatenate([v, 8 + rng.uniform(0, 1e-2, 20_000), v.round(0), v.round(3), v.round(7), [1.0, -1.0]])
    v = v[np.abs(v) < 1e7].round(8)
    assert _rounded_texts(v) == list(map(repr, v.tolist()))
    for odd in ([0.5, 8.0], [-0.0, 47.1], [1e7, 8.0], [math.nan, 8.0], [1e-5, -3e-7]):
        a = np.array(odd).round(8)
        assert _rounded_texts(a) == list(map(repr, a.tolist()))
