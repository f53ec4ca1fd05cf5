"""Geo-referenced tracks from the live node (a separate aerotrack-node process over real DDS): pose topics in,
~/tracks/geo and ~/tracks/geojson out — the same positions as replay's; stale poses give no geo output."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped
from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix
from test_ros_common import Client, det_class, diag_values, domain_env, spawn, stamp_ns, stop, wait_until

from aerotrack_ros.bag import open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.messages import typestore
from aerotrack_ros.sim.cli import main as generate_main

amsg = pytest.importorskip("aerotrack_msgs.msg")
fmsg = pytest.importorskip("foxglove_msgs.msg")
if not hasattr(amsg, "GeoTrackArray") or not hasattr(fmsg, "GeoJSON"):
    pytest.skip("aerotrack_msgs / foxglove_msgs predate the geo outputs (scripts/build_msgs.sh, "
                "scripts/build_vision_msgs.sh)", allow_module_level=True)

N = 30
FIX, IMU, GIMBAL, INFO = "/mavros/global_position/global", "/mavros/imu/data", "/gimbal/camera_orientation", \
    "/camera/camera_info"
CLASSES = {FIX: NavSatFix, IMU: Imu, GIMBAL: QuaternionStamped, INFO: CameraInfo, "/camera/image_raw": Image}


def test_node_publishes_geo_tracks_like_replay(tmp_path: Path) -> None:
    bag = tmp_path / "oblique.mcap"
    assert generate_main(["--preset", "geo_oblique", "--frames", str(N), "--size", "480x384", "--out", str(bag)]) == 0
    gt = json.loads((tmp_path / "oblique.gt.json").read_text())
    params = [f"geo.fix_topic:={FIX}", f"geo.attitude_topic:={IMU}", "geo.mount_rpy:=[0.0, 60.0, 0.0]",
              f"geo.ground_altitude:={gt['info']['geo']['origin'][2]}", f"query:={gt['info']['query']}"]
    assert replay_main([str(bag), "-o", str(tmp_path / "out.mcap"), "--ytvis", str(tmp_path / "r.json"),
                        "--no-progress", *[a for p in params for a in ("-p", p)]]) == 0
    with open_bag(tmp_path / "out.mcap") as r:
        offline = [m.msg for m in r.messages(["/aerotrack/tracks/geo"])]
    with open_bag(bag) as r:
        recorded = [(m.topic, bytes(m.data)) for m in r.messages(list(CLASSES) + ["/detections"], decode=False)]
    domain, env = domain_env()
    node = spawn("aerotrack_ros.ros.node", ["--ros-args", *[a for p in params for a in ("-p", p)],
                                            "-p", "image_qos.reliability:=reliable", "-p", "image_qos.depth:=200",
                                            "-p", "queue_size:=200", "-p", "recognizer.wait_s:=5.0",
                                            "-p", "diagnostics_period:=0.2"], env, tmp_path / "node.log")
    client = Client(domain)
    try:
        geo = client.listen("/aerotrack/tracks/geo", amsg.GeoTrackArray)
        gj = client.listen("/aerotrack/tracks/geojson", fmsg.GeoJSON)
        insts = client.listen("/aerotrack/instances", amsg.InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        pubs = {t: client.publisher(t, c) for t, c in {**CLASSES, "/detections": det_class()}.items()}
        wait_until(lambda: all(p.get_subscription_count() for t, p in pubs.items() if t != GIMBAL)
                   and client.node.count_publishers("/aerotrack/tracks/geojson"), 60, "the node")
        wait_until(lambda: client.node.count_subscribers("/aerotrack/tracks/geo") and diags, 30, "matching")
        poses = [(t, d) for t, d in recorded if t in (FIX, IMU, INFO)]
        for t, d in poses:  # every pose first (as a live autopilot streams them ahead of the slower images)
            pubs[t].publish(d)
        # ... and taken by the node before the first image: its executor takes one message per subscription
        # per turn, so under load image 0 could otherwise be handled before fix 0 (geo.frames 29 of 30, seen)
        n_fix, n_imu = sum(t == FIX for t, _ in poses), sum(t == IMU for t, _ in poses)
        wait_until(lambda: diags and diag_values(diags[-1]).get("geo.received_fix") == str(n_fix)
                   and diag_values(diags[-1]).get("geo.received_attitude") == str(n_imu), 60, "the poses")
        images = [d for t, d in recorded if t == "/camera/image_raw"]
        dets = [d for t, d in recorded if t == "/detections"]
        for k, (img, det) in enumerate(zip(images, dets, strict=True)):  # lock-step: detections, then the image
            pubs["/detections"].publish(det)
            pubs["/camera/image_raw"].publish(img)
            wait_until(lambda k=k: len(insts) == k + 1, 60, f"frame {k}")
        # three more images 10 s later: no fix within geo.pose_tolerance_s -> no geo output, counted
        store = typestore()
        last = store.deserialize_cdr(images[-1], "sensor_msgs/msg/Image")
        for i in range(3):
            s = stamp_ns(last.header) + 10_000_000_000 + i * 33_333_333
            last.header.stamp.sec, last.header.stamp.nanosec = s // 10**9, s % 10**9
            pubs["/camera/image_raw"].publish(bytes(store.serialize_cdr(last, "sensor_msgs/msg/Image")))
            wait_until(lambda i=i: len(insts) == N + 1 + i, 60, f"late frame {i}")
        wait_until(lambda: diag_values(diags[-1]).get("frames_out") == str(N + 3), 30, "final diagnostics")
        vals = diag_values(diags[-1])
    finally:
        client.close()
        code = stop(node)
    assert code == 0, (tmp_path / "node.log").read_text()
    # The node computed geo for every frame with a pose and for none of the 3 late ones (its own counters,
    # exact). What reached this client is the same up to the start: a first message published before the
    # node's side of DDS discovery matched this subscriber is lost (seen once under load), so the received
    # messages are a suffix of the frames, never a late frame, each equal to replay's for its stamp.
    assert len(offline) == N
    assert vals["geo.frames"] == str(N) and vals["geo.skipped.stale_pose"] == "3", vals
    stamps = [stamp_ns(i.header) for i in insts[:N]]
    assert N - 3 <= len(geo) <= N and N - 3 <= len(gj) <= N, (len(geo), len(gj))
    assert [stamp_ns(g.header) for g in geo] == stamps[N - len(geo):]
    by_stamp = {stamp_ns(o.header): o for o in offline}
    assert sorted(by_stamp) == stamps
    for live in geo:
        off = by_stamp[stamp_ns(live.header)]
        assert [t.global_id for t in live.tracks] == [t.global_id for t in off.tracks]
        a = np.array([[t.latitude, t.longitude] for t in live.tracks]).reshape(-1, 2)
        b = np.array([[t.latitude, t.longitude] for t in off.tracks]).reshape(-1, 2)
        np.testing.assert_allclose(a, b, atol=2e-6)  # ~0.2 m: a fix still in flight is held, not interpolated
    doc = json.loads(gj[-1].geojson)
    assert [f["properties"]["id"] for f in doc["features"]] == [t.global_id for t in geo[-1].tracks]
