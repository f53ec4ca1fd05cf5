"""Time: ``use_sim_time`` / ``aerotrack-play --clock``, and detections matched to images in time
(``recognizer.stamp_tolerance_s``, a detector later than the camera never holding frames up).

Everything is synchronised by events (lock-step publishing, wait-for-condition); no test depends on
how fast the machine is.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
from aerotrack_msgs.msg import InstanceArray
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from test_embedded_pair import make_clip
from test_replay import write_bag
from test_ros_common import (
    Client,
    det_class,
    detections_bytes,
    diag_values,
    domain_env,
    image_bytes,
    spawn,
    stamp_ns,
    stop,
    wait_until,
)

from aerotrack_ros.backends.detections import DetectionsRecognizer, DetectionsRecognizerConfig, matched_stamps
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.types import Detection
from aerotrack_ros.ros.node import main as node_main
from aerotrack_ros.ros.node import run_node

STAMP0, DT, MS = 1_000_000_000, 33_333_333, 1_000_000
BASE = {"query": "car", "keyframe_interval": 5, "image_qos.reliability": "reliable", "image_qos.depth": 200,
        "diagnostics_period": 0.2, "publish_overlay": False}


@pytest.fixture(scope="module")
def clip() -> tuple[list, list]:
    return make_clip()


def dets_of(truth: list, i: int) -> list[Detection]:
    return [Detection(tuple(map(float, b)), "car", 0.9) for b in truth[i]]


# -- the detections back-end: tolerance, and when detect() stops waiting --------------------------------
def test_stamp_tolerance_and_the_end_of_the_wait() -> None:
    img = np.zeros((8, 8, 3), np.uint8)
    car = [Detection((1.0, 1.0, 5.0, 5.0), "Car", 0.9)]
    exact = DetectionsRecognizer(DetectionsRecognizerConfig(wait_s=0.0))
    tol = DetectionsRecognizer(DetectionsRecognizerConfig(wait_s=0.0, stamp_tolerance_s=0.005))
    for r in (exact, tol):
        r.add(STAMP0 + 2 * MS, car)  # the detector stamped 2 ms after the image
    assert exact.detect(img, ["car"], STAMP0) == [] and exact.missing_stamps == 1
    assert [d.label for d in tol.detect(img, ["car"], STAMP0)] == ["car"]
    assert tol.matched_stamp(STAMP0 - 3 * MS) == STAMP0 + 2 * MS and tol.matched_stamp(STAMP0 - 4 * MS) is None
    tol.add(STAMP0 + 30 * MS, [])
    assert tol.matched_stamp(STAMP0 + 17 * MS) is None and tol.matched_stamp(STAMP0 + 26 * MS) == STAMP0 + 30 * MS
    # a keyframe waits (wait_s = 60) only while its detections may still come: a later stamp ends it
    slow = DetectionsRecognizer(DetectionsRecognizerConfig(wait_s=60.0, stamp_tolerance_s=0.005))
    assert not slow.decided(STAMP0)
    slow.add(STAMP0 + 6 * MS, car)  # beyond the tolerance: the detector has moved past this image
    assert slow.decided(STAMP0) and slow.detect(img, ["car"], STAMP0) == []
    assert matched_stamps([STAMP0, STAMP0 + 10 * MS], [STAMP0 + 4 * MS], 5 * MS) == {STAMP0}
    with pytest.raises(ValueError, match="stamp_tolerance_s"):
        DetectionsRecognizerConfig(stamp_tolerance_s=-0.1)


def test_replay_matches_offset_detections_within_the_tolerance(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "in.mcap", n=20, det_offset_ns=2 * MS)

    def run(name: str, *extra: str) -> dict:
        code = replay_main([str(bag), "--output", str(tmp_path / f"{name}.mcap"), "--ytvis",
                            str(tmp_path / f"{name}.json"), "--no-progress", "-p", "keyframe_interval:=5", *extra])
        return {"code": code, "tracks": len(json.loads((tmp_path / f"{name}.json").read_text()))}

    exact, tol = run("exact"), run("tol", "-p", "recognizer.stamp_tolerance_s:=0.005")
    assert exact["code"] != 0 and exact["tracks"] == 0  # "none of the detection messages matches an image stamp"
    assert tol["code"] == 0 and tol["tracks"] == 6


# -- the node: a detector later than the camera --------------------------------------------------------
def start(client: Client, params: dict) -> tuple[threading.Event, threading.Thread]:
    ev = threading.Event()
    t = threading.Thread(target=run_node, args=(params,), kwargs={"stop": ev, "context": client.context},
                         daemon=True)
    t.start()
    wait_until(lambda: client.node.count_publishers("/aerotrack/instances") > 0, 20, "the node")
    return ev, t


def last_diag(diags: list) -> dict[str, str]:
    return diag_values(diags[-1]) if diags else {}


def test_detections_right_after_their_image_give_the_papers_schedule(clip: tuple[list, list]) -> None:
    """Image k, then its detections, then the wait for output k: each keyframe starts its own segment
    (no late result); a last keyframe whose detections never come does not keep the node from stopping."""
    frames, truth = clip
    domain, _ = domain_env()
    client = Client(domain)
    n = 10
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        ev, t = start(client, {**BASE, "recognizer.wait_s": 60.0})
        img_pub, det_pub = client.publisher("/camera/image_raw", Image), client.publisher("/detections", det_class())
        wait_until(lambda: img_pub.get_subscription_count() and det_pub.get_subscription_count(), 20, "discovery")
        for i in range(n):
            stamp = STAMP0 + i * DT
            img_pub.publish(image_bytes(frames[i], stamp))
            det_pub.publish(detections_bytes(dets_of(truth, i), stamp))
            wait_until(lambda i=i: len(got) == i + 1, 20, f"output {i}")
        wait_until(lambda: last_diag(diags).get("frames_out") == str(n), 10, "diagnostics")
        vals = last_diag(diags)
        img_pub.publish(image_bytes(frames[n], STAMP0 + n * DT))  # keyframe 10: its detections never come
        wait_until(lambda: last_diag(diags).get("frames_in") == str(n + 1), 10, "keyframe 10 received")
        ev.set()
        t.join(15)
    finally:
        client.close()
    assert not t.is_alive()  # stopping ends the keyframe's wait
    assert all(len(m.instances) == len(truth[i]) for i, m in enumerate(got))  # frame 0 included
    assert vals["late_results"] == "0" and vals["segments"] == "2"


@pytest.mark.parametrize("tolerance", [0.005, 0.0])
def test_detector_three_frames_late_never_holds_frames_up(clip: tuple[list, list], tolerance: float) -> None:
    """The detector publishes frame i's detections (stamped 2 ms off) with image i + 3. The test sends
    image i + 1 once frame i - 1 is out, so at most two frames are ever queued: with the old inline
    wait, frame 0 would have waited for detections that come only after image 3 (a stall). Every frame
    comes out, none is dropped; within the tolerance the late detections are applied (instances from
    frame 2 or 3 on), with exact matching (tolerance 0) they match nothing and are counted."""
    frames, truth = clip
    domain, _ = domain_env()
    client = Client(domain)
    n, late = 30, 3
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        ev, t = start(client, {**BASE, "queue_size": 3, "recognizer.wait_s": 60.0,
                               "recognizer.stamp_tolerance_s": tolerance})
        img_pub, det_pub = client.publisher("/camera/image_raw", Image), client.publisher("/detections", det_class())
        wait_until(lambda: img_pub.get_subscription_count() and det_pub.get_subscription_count(), 20, "discovery")

        def det(i: int) -> None:
            det_pub.publish(detections_bytes(dets_of(truth, i), STAMP0 + i * DT + 2 * MS))

        for i in range(n):
            img_pub.publish(image_bytes(frames[i], STAMP0 + i * DT))
            if i >= late:
                det(i - late)
            if i >= 1:
                wait_until(lambda i=i: len(got) >= i, 20, f"output {i - 1}")
        for i in range(n - late, n):
            det(i)
        wait_until(lambda: len(got) == n, 20, "the last output")
        wait_until(lambda: last_diag(diags).get("frames_out") == str(n), 10, "diagnostics")
        if tolerance == 0:
            wait_until(lambda: int(last_diag(diags).get("skipped.detections_unknown_stamp", 0)) > 0, 10,
                       "unmatched detections counted")
        vals = last_diag(diags)
        ev.set()
        t.join(15)
    finally:
        client.close()
    assert [stamp_ns(m.header) for m in got] == [STAMP0 + i * DT for i in range(n)]
    assert vals["dropped_frames"] == "0" and "dropped.queue_full" not in vals
    # frames 0 and 1 were out before frame 0's detections were sent (with image 3, while frame 2 may
    # still be in the frame path: it may already start the late segment)
    assert not any(m.instances for m in got[:late - 1])
    if tolerance:
        first = next(k for k, m in enumerate(got) if m.instances)
        assert first >= late - 1 and {x.label for m in got for x in m.instances} == {"car"}
        assert int(vals["late_results"]) >= 1 and vals["keyframes_without_detections"] == "0"
        assert "skipped.detections_unknown_stamp" not in vals
    else:
        assert not any(m.instances for m in got)
        assert int(vals["keyframes_without_detections"]) >= 1


# -- use_sim_time ----------------------------------------------------------------------------------------
def test_use_sim_time_stamps_diagnostics_from_clock_and_can_be_switched_at_run_time() -> None:
    domain, _ = domain_env()
    client = Client(domain)
    sim = 123 * 10**9 + 456
    try:
        diags = client.listen("/diagnostics", DiagnosticArray)
        ev, t = start(client, {**BASE, "use_sim_time": True, "diagnostics_period": 0.1})
        clock = client.publisher("/clock", Clock)

        def sim_stamped() -> bool:
            clock.publish(Clock(clock=Time(sec=sim // 10**9, nanosec=sim % 10**9)))
            return bool(diags) and stamp_ns(diags[-1].header) == sim

        wait_until(sim_stamped, 20, "diagnostics stamped with /clock's time")
        assert {stamp_ns(m.header) for m in diags} <= {0, sim}  # never the wall clock
        srv = client.node.create_client(SetParameters, "/aerotrack/set_parameters")
        assert srv.wait_for_service(timeout_sec=10)
        fut = srv.call_async(SetParameters.Request(parameters=[
            Parameter("use_sim_time", value=False).to_parameter_msg()]))
        wait_until(fut.done, 10, "set_parameters reply")
        result = fut.result().results[0]
        n = len(diags)
        wait_until(lambda: len(diags) > n + 1 and stamp_ns(diags[-1].header) > 10**18, 10, "wall-clock stamps")
        ev.set()
        t.join(15)
    finally:
        client.close()
    assert result.successful, result.reason


def test_use_sim_time_on_the_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert node_main(["--ros-args", "-p", "use_sim_time:=maybe"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "aerotrack-node: error: parameter use_sim_time must be true or false, got 'maybe'"


def test_play_clock_drives_the_node_time(tmp_path: Path) -> None:
    """``aerotrack-play --clock`` + ``aerotrack-node -p use_sim_time:=true``: /clock carries the bag's log
    times, in order; the node's diagnostics are stamped in bag time, never wall time."""
    n = 30
    bag = write_bag(tmp_path / "in.mcap", n=n)
    t_first, t_last = 999_000_000, STAMP0 + (n - 1) * DT + 1000  # the query, the last detections
    domain, env = domain_env()
    node = spawn("aerotrack_ros.ros.node", ["--ros-args", "-p", "use_sim_time:=true", "-p", "query:=car",
                                            "-p", "keyframe_interval:=10", "-p", "image_qos.reliability:=reliable",
                                            "-p", "image_qos.depth:=200", "-p", "queue_size:=200", "-p", "diagnostics_period:=0.2"],
                 env, tmp_path / "node.log")
    client = Client(domain)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        clocks = client.listen("/clock", Clock)
        diags = client.listen("/diagnostics", DiagnosticArray)
        wait_until(lambda: client.node.count_publishers("/aerotrack/instances") > 0 and diags, 30, "the node")
        play = spawn("aerotrack_ros.ros.play", [str(bag), "--reliable", "--clock", "50", "--wait-subscribers", "20",
                                                "--settle", "5"], env, tmp_path / "play.log")
        assert play.wait(90) == 0, (tmp_path / "play.log").read_text()
        wait_until(lambda: len(got) == n, 30, f"{n} outputs")
        n_diags = len(diags)
        wait_until(lambda: len(diags) > n_diags + 2, 20, "diagnostics after the bag ended")  # steady timer
        node_diags = list(diags)
    finally:
        client.close()
        code = stop(node)
    assert code == 0, (tmp_path / "node.log").read_text()
    log = (tmp_path / "play.log").read_text()
    assert "/clock=" in log and f"/camera/image_raw={n}" in log
    times = [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]
    assert times and times == sorted(times) and t_first <= times[0] and times[-1] <= t_last
    assert times[-1] == t_last  # the clock is exactly the last message's log time when it goes out
    stamps = [stamp_ns(m.header) for m in node_diags]
    assert all(s == 0 or t_first <= s <= t_last for s in stamps), stamps
    assert stamps[-1] > t_first  # after the bag: the last sim time, while the diagnostics keep coming
