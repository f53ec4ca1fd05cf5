"""Geo-referenced tracks end to end through the CLIs: aerotrack-generate-bag with a camera geometry →
aerotrack-replay with geo.* parameters → aerotrack-eval --geo-bag; targets of issue 24 on 100 m bags."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from aerotrack_ros.bag import open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.eval.cli import main as eval_main
from aerotrack_ros.sim.cli import main as generate_main

T = "/aerotrack/"
FRAMES = 45
FIX = "/mavros/global_position/global"


def generate(tmp: Path, name: str, *args: str) -> tuple[Path, dict]:
    bag = tmp / f"{name}.mcap"
    assert generate_main(["--frames", str(FRAMES), "--size", "480x384", "--out", str(bag), *args]) == 0
    return bag, json.loads((tmp / f"{name}.gt.json").read_text())


def geo_params(gt: dict, gimbal: bool = False) -> list[str]:
    p = gt["info"]["geo"]["params"]
    out = [f"geo.fix_topic:={FIX}", f"geo.ground_altitude:={p['geo.ground_altitude']}"]
    if gimbal:
        return out + [f"geo.gimbal_topic:={gt['info']['geo']['topics']['gimbal']}"]
    return out + [f"geo.attitude_topic:={p['geo.attitude_topic']}", f"geo.mount_rpy:={p['geo.mount_rpy']}"]


def replay(tmp: Path, bag: Path, params: list[str], name: str) -> tuple[int, Path, Path]:
    out, res = tmp / f"{name}.mcap", tmp / f"{name}.json"
    code = replay_main([str(bag), "-o", str(out), "--ytvis", str(res), "--no-progress",
                        *[a for p in params for a in ("-p", p)]])
    return code, out, res


def evaluate(tmp: Path, bag: Path, out: Path, res: Path, capsys: pytest.CaptureFixture) -> dict:
    metrics = tmp / f"{out.stem}.metrics.json"
    assert eval_main(["--gt", str(bag.with_name(bag.stem + ".gt.json")), "--results", str(res), "--geo-bag", str(out),
                      "--json", str(metrics)]) == 0
    text = capsys.readouterr().out
    assert "geo error" in text and "median m" in text
    return json.loads(metrics.read_text())["geo"]


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict]]:
    tmp = tmp_path_factory.mktemp("geo")
    return {"nadir": generate(tmp, "nadir", "--preset", "geo_nadir"),
            "oblique": generate(tmp, "oblique", "--preset", "geo_oblique"),
            "noisy": generate(tmp, "noisy", "--preset", "geo_oblique", "--attitude-noise", "1", "--seed", "3"),
            "gap": generate(tmp, "gap", "--preset", "geo_nadir", "--fix-gap", "20:40")}


def test_generated_bag_records_the_camera_geometry(bags: dict) -> None:
    bag, gt = bags["oblique"]
    with open_bag(bag) as r:
        topics = r.list_topics()
        msgs = {t: [m.msg for m in r.messages([t])] for t in (FIX, "/mavros/imu/data", "/camera/camera_info")}
    assert topics[FIX] == "sensor_msgs/msg/NavSatFix" and topics["/mavros/imu/data"] == "sensor_msgs/msg/Imu"
    assert topics["/gimbal/camera_orientation"] == "geometry_msgs/msg/QuaternionStamped"
    assert len(msgs[FIX]) == len(msgs["/mavros/imu/data"]) == FRAMES and len(msgs["/camera/camera_info"]) == 1
    info = msgs["/camera/camera_info"][0]
    assert (info.width, info.height) == (480, 384) and list(info.k) == [500, 0, 240, 0, 500, 192, 0, 0, 1]
    geo = gt["info"]["geo"]
    assert (geo["altitude_m"], geo["pitch_deg"], geo["heading_deg"]) == (100.0, 30.0, 30.0)
    assert all(m.altitude == pytest.approx(488.0 + 100.0, abs=1e-3) for m in msgs[FIX])
    step = [math.hypot(*np.subtract(*[(m.latitude * 111_200, m.longitude * 111_200 * math.cos(math.radians(47.4)))
                                      for m in msgs[FIX][k:k + 2]])) for k in range(3)]
    assert step == pytest.approx([3.0 / 30] * 3, rel=0.02)  # 3 m/s at 30 fps
    with_pos = [a for a in gt["annotations"] if "ground_positions" in a]
    assert len(with_pos) == len(gt["annotations"]) > 10
    a = with_pos[0]
    assert [p is None for p in a["ground_positions"]] == [s is None for s in a["segmentations"]]


@pytest.mark.parametrize(("view", "gimbal"), [("nadir", False), ("oblique", True)])
def test_geo_error_targets_with_exact_poses(bags: dict, view: str, gimbal: bool, tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    bag, gt = bags[view]
    code, out, res = replay(tmp_path, bag, geo_params(gt, gimbal), view)
    assert code == 0
    geo = evaluate(tmp_path, bag, out, res, capsys)
    o = geo["overall"]
    assert o["tracks"] >= 8 and o["frames"] >= 200
    assert o["median_m"] <= 1.0 and o["p95_m"] <= 3.0, o
    with open_bag(out) as r:
        topics = r.list_topics()
        got = {t: [m.msg for m in r.messages([t])] for t in (T + "tracks/geo", T + "tracks/geojson", T + "instances")}
    assert topics[T + "tracks/geo"] == "aerotrack_msgs/msg/GeoTrackArray"
    assert topics[T + "tracks/geojson"] == "foxglove_msgs/msg/GeoJSON"
    assert len(got[T + "tracks/geo"]) == len(got[T + "tracks/geojson"]) == FRAMES
    insts = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for m in got[T + "instances"]}
    for g, j in zip(got[T + "tracks/geo"], got[T + "tracks/geojson"], strict=True):
        inst = insts[g.header.stamp.sec * 10**9 + g.header.stamp.nanosec]
        assert g.header == inst.header and g.height_above_ground == pytest.approx(100.0, abs=1e-3)
        assert [t.global_id for t in g.tracks] == [i.global_id for i in inst.instances]  # every one meets the ground
        doc = json.loads(j.geojson)
        assert doc["type"] == "FeatureCollection"
        assert [f["properties"]["id"] for f in doc["features"]] == [t.global_id for t in g.tracks]
        assert [f["properties"]["label"] for f in doc["features"]] == [t.label for t in g.tracks]
        for f, t in zip(doc["features"], g.tracks, strict=True):
            assert f["geometry"]["coordinates"] == pytest.approx([t.longitude, t.latitude], abs=1e-8)
    moving = [t for g in got[T + "tracks/geo"][-10:] for t in g.tracks if t.velocity_valid]
    assert moving and max(math.hypot(t.velocity_east, t.velocity_north) for t in moving) > 3.0  # cars drive
    if gimbal:  # attitude + mount gives the same positions as the gimbal (the bag records both)
        code, out2, _ = replay(tmp_path, bag, geo_params(gt, False), view + "_mount")
        assert code == 0
        with open_bag(out2) as r:
            other = [m.msg for m in r.messages([T + "tracks/geo"])]
        a = np.array([[t.latitude, t.longitude] for g in got[T + "tracks/geo"] for t in g.tracks])
        b = np.array([[t.latitude, t.longitude] for g in other for t in g.tracks])
        np.testing.assert_allclose(a, b, atol=1e-10)


def test_range_input_gives_the_positions_of_the_ground_altitude(bags: dict, tmp_path: Path) -> None:
    bag, gt = bags["nadir"]
    got = []
    for name, params in (("alt", geo_params(gt)), ("range", [p for p in geo_params(gt) if "ground_altitude" not in p]
                                                    + [f"geo.range_topic:={gt['info']['geo']['topics']['range']}"])):
        code, out, _ = replay(tmp_path, bag, params, name)
        assert code == 0
        with open_bag(out) as r:
            got.append(np.array([[t.latitude, t.longitude] for m in r.messages([T + "tracks/geo"]) for t in m.msg.tracks]))
    assert len(got[0]) > 200
    np.testing.assert_allclose(got[0], got[1], atol=1e-8)  # the range equals the height over the flat ground


def test_covariance_contains_the_error_under_1_degree_attitude_noise(bags: dict, tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture) -> None:
    bag, gt = bags["noisy"]
    code, out, res = replay(tmp_path, bag, [*geo_params(gt), "geo.attitude_sigma_deg:=1.0"], "noisy")
    assert code == 0
    o = evaluate(tmp_path, bag, out, res, capsys)["overall"]
    assert o["frames"] >= 300
    assert o["covariance95_contains"] >= 0.90, o  # the 95 % ellipse holds the true error >= 90 % of the time
    assert o["median_m"] > 1.0  # the noise is there (1° at ~115 m slant range)


def test_no_geo_output_when_the_fix_is_older_than_the_tolerance(bags: dict, tmp_path: Path) -> None:
    """No fix for frames 20-39; fixes lie half a frame after each image: with 0.1 s tolerance frames 23-37
    have none within reach (the frames next to the gap still do), with 0.2 s frames 26-34."""
    bag, gt = bags["gap"]
    for tol, missing in ((0.1, range(23, 38)), (0.2, range(26, 35))):
        code, out, _ = replay(tmp_path, bag, [*geo_params(gt), f"geo.pose_tolerance_s:={tol}", "threads:=3"],
                              f"gap{tol}")
        assert code == 0  # a frame without geo output is not a skipped frame
        with open_bag(out) as r:
            inst = [m.msg.frame_index for m in r.messages([T + "instances"])]
            geo = [m.msg.frame_index for m in r.messages([T + "tracks/geo"])]
            diag = [m.msg for m in r.messages(["/diagnostics"])][-1]
        assert inst == list(range(FRAMES))
        assert sorted(set(inst) - set(geo)) == list(missing)
        vals = {kv.key: kv.value for kv in diag.status[0].values}
        assert vals["geo.skipped.stale_pose"] == str(len(missing)) and vals["geo.frames"] == str(FRAMES - len(missing))
        assert vals["skipped_frames"] == "0"


def test_without_geo_parameters_nothing_changes(bags: dict, tmp_path: Path) -> None:
    bag, _ = bags["gap"]
    code, out, _ = replay(tmp_path, bag, [], "plain")
    assert code == 0
    with open_bag(out) as r:
        assert not [t for t in r.list_topics() if "geo" in t]


@pytest.mark.parametrize(("params", "reason"), [
    (["geo.fix_topic:=/nope", "geo.attitude_topic:=/mavros/imu/data"], "geo fix topic '/nope' is not in the bag"),
    ([f"geo.fix_topic:={FIX}"], "neither geo.attitude_topic nor geo.gimbal_topic"),
    ([f"geo.fix_topic:={FIX}", "geo.attitude_topic:=/camera/camera_info"], "recorded as sensor_msgs/msg/CameraInfo"),
    ([f"geo.fix_topic:={FIX}", "geo.attitude_topic:=/mavros/imu/data", "geo.mount_rpy:=[1, 2]"], "three numbers"),
    (["geo.contact:=feet"], "geo.contact must be one of centroid, bottom_centre"),
])
def test_bad_geo_parameters_one_line_error(bags: dict, tmp_path: Path, params: list[str], reason: str,
                                          capsys: pytest.CaptureFixture) -> None:
    code, out, _ = replay(tmp_path, bags["gap"][0], params, "bad")
    err = capsys.readouterr().err
    assert code == 2 and reason in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()
