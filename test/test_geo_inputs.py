"""Geo inputs as messages: NavSatFix, Imu, PoseStamped, QuaternionStamped, Range → pose samples; bad ones skipped
and counted (never fatal); the GeoJSON and GeoTrackArray builders."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from aerotrack_ros.core.types import CropMask, FrameResult, Instance
from aerotrack_ros.geo.config import GeoConfig
from aerotrack_ros.geo.rotations import matrix_quat, rpy_matrix
from aerotrack_ros.geo.stage import GeoStage
from aerotrack_ros.geo_frames import GEO_TRACKS_TYPE, GeoInputs, geo_tracks_msg, geojson_text, sample_of
from aerotrack_ros.messages import MessageFactory

F = MessageFactory()
T = F.store.types


def hdr(ns: int):
    return F.header(ns, "base_link")


def quat(q):
    return T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])


def fix(ns: int, status: int = 0, cov_type: int = 0, lat: float = 47.0):
    return T["sensor_msgs/msg/NavSatFix"](header=hdr(ns), status=T["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
                                          latitude=lat, longitude=8.0, altitude=588.0,
                                          position_covariance=np.diag([4.0, 9.0, 16.0]).reshape(9),
                                          position_covariance_type=cov_type)


def imu(ns: int, q, cov0: float = 0.0):
    v3 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    c = np.zeros(9)
    c[0] = cov0
    return T["sensor_msgs/msg/Imu"](header=hdr(ns), orientation=quat(q), orientation_covariance=c, angular_velocity=v3,
                                    angular_velocity_covariance=np.zeros(9), linear_acceleration=v3,
                                    linear_acceleration_covariance=np.zeros(9))


def test_samples_of_each_input_type():
    s, v = sample_of("fix", fix(5), "sensor_msgs/msg/NavSatFix")
    assert s == 5 and v[:3].tolist() == [47.0, 8.0, 588.0] and np.isnan(v[3:]).all()  # covariance type unknown
    _, v = sample_of("fix", fix(5, cov_type=2), "sensor_msgs/msg/NavSatFix")
    assert v[3:].tolist() == [4.0, 0.0, 9.0]  # east-east, east-north, north-north
    assert sample_of("fix", fix(5, status=-1), "sensor_msgs/msg/NavSatFix") is None  # no fix
    q = matrix_quat(rpy_matrix(0.1, 0.2, 0.3))
    assert np.allclose(sample_of("attitude", imu(7, q), "sensor_msgs/msg/Imu")[1], q)
    assert sample_of("attitude", imu(7, q, cov0=-1.0), "sensor_msgs/msg/Imu") is None  # REP-145: no orientation
    pose = T["geometry_msgs/msg/PoseStamped"](header=hdr(8), pose=T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=3.0), orientation=quat(q)))
    assert np.allclose(sample_of("attitude", pose, "geometry_msgs/msg/PoseStamped")[1], q)
    qs = T["geometry_msgs/msg/QuaternionStamped"](header=hdr(9), quaternion=quat(q))
    assert sample_of("gimbal", qs, "geometry_msgs/msg/QuaternionStamped") == (9, pytest.approx(q))
    rng = T["sensor_msgs/msg/Range"](header=hdr(3), radiation_type=1, field_of_view=0.1, min_range=0.2,
                                     max_range=40.0, range=12.5, variance=0.0)
    assert sample_of("range", rng, "sensor_msgs/msg/Range")[1].tolist() == [12.5]
    rng.range = 50.0
    assert sample_of("range", rng, "sensor_msgs/msg/Range") is None  # beyond max_range
    with pytest.raises(ValueError, match="not normalised"):
        sample_of("gimbal", T["geometry_msgs/msg/QuaternionStamped"](header=hdr(9), quaternion=quat([0, 0, 0, 3.0])),
                  "geometry_msgs/msg/QuaternionStamped")
    with pytest.raises(ValueError, match="is not a position"):
        sample_of("fix", fix(1, lat=123.0), "sensor_msgs/msg/NavSatFix")


def test_bad_messages_are_counted_not_fatal():
    st = GeoStage(GeoConfig(fix_topic="f", attitude_topic="a"))
    inputs = GeoInputs(st, F.store)
    assert not inputs.add("fix", b"\x00\x01garbage", "sensor_msgs/msg/NavSatFix")
    assert not inputs.add("fix", F.serialize(fix(1, status=-1), "sensor_msgs/msg/NavSatFix"), "sensor_msgs/msg/NavSatFix")
    assert inputs.add("fix", F.serialize(fix(2), "sensor_msgs/msg/NavSatFix"), "sensor_msgs/msg/NavSatFix")
    assert len(st.inputs.fix) == 1
    assert st.values() == {"geo.bad_fix": 1, "geo.unusable_fix": 1, "geo.received_fix": 1}


def test_messages_carry_the_geo_frame():
    st = GeoStage(GeoConfig(fix_topic="f", attitude_topic="a", ground_altitude=488.0))
    st.inputs.fix.add(0, [47.0, 8.0, 588.0, math.nan, math.nan, math.nan])
    st.inputs.attitude.add(0, matrix_quat(np.eye(3)))
    info = type("I", (), {"k": [500.0, 0, 320, 0, 500.0, 256, 0, 0, 1], "d": [], "distortion_model": "plumb_bob",
                          "width": 640, "height": 512})()
    crops = [CropMask.from_crop(np.ones((4, 6), bool), 300 + 40 * i, 200, (512, 640)) for i in range(3)]
    insts = [Instance(10 + i, i, ("car", "bus", "car")[i], 0.5 + 0.1 * i, m, m.box) for i, m in enumerate(crops)]
    g = st.compute(FrameResult(3, 123_456_789, "cam", (512, 640), False, 0, insts), info)
    msg = geo_tracks_msg(F, g)
    back = F.store.deserialize_cdr(F.serialize(msg, GEO_TRACKS_TYPE), GEO_TRACKS_TYPE)
    assert back.header.stamp.nanosec == 123_456_789 and back.frame_index == 3
    assert (back.camera_latitude, back.height_above_ground, back.ground_altitude) == (47.0, 100.0, 488.0)
    assert [t.global_id for t in back.tracks] == [10, 11, 12] and [t.label for t in back.tracks] == ["car", "bus", "car"]
    assert all(not t.velocity_valid and math.isnan(t.velocity_east) for t in back.tracks)
    assert back.tracks[0].position_covariance[8] == pytest.approx(0.25)  # height sigma 0.5 m
    doc = json.loads(geojson_text(g))
    assert [f["properties"]["id"] for f in doc["features"]] == [10, 11, 12]
    assert doc["features"][1]["geometry"] == {"type": "Point", "coordinates": [round(back.tracks[1].longitude, 8),
                                                                               round(back.tracks[1].latitude, 8)]}
    assert doc["features"][1]["properties"]["label"] == "bus" and "speed_mps" not in doc["features"][1]["properties"]
