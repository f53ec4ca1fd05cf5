"""Nothing lost, nothing crashes — aerotrack-node through its command line and topics."""

from __future__ import annotations

import struct
import subprocess
import sys
import threading
import zlib
from pathlib import Path

import numpy as np
import pytest
from aerotrack_msgs.msg import InstanceArray
from diagnostic_msgs.msg import DiagnosticArray
from test_ros_common import (
    FACTORY,
    Client,
    detections_bytes,
    diag_values,
    domain_env,
    jpeg_bytes,
    spawn,
    stamp_ns,
    stop,
    wait_until,
)
from test_ros_inprocess import BASE, STAMP0, Camera, start_node

from aerotrack_ros.core.types import Detection

ROOT = Path(__file__).resolve().parents[1]
NODE = [sys.executable, "-m", "aerotrack_ros.ros.node"]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*NODE, *args], cwd=ROOT, check=False, capture_output=True, text=True, timeout=120)


def test_help_prints_parameters_and_topics() -> None:
    for flag in ("--help", "-h"):
        r = run_cli(flag)
        assert r.returncode == 0, r.stderr
        for word in ("keyframe_interval", "recognizer.timeout_s", "stamp_jump_s", "~/instances", "/diagnostics",
                     "camera/image_raw"):
            assert word in r.stdout


@pytest.mark.parametrize(("args", "word"), [
    (["--ros-args", "-p", "keyframe_interval"], "name:=value"),
    (["--ros-args", "-p"], "needs a value"),
    (["--ros-args", "--params-file", "/nonexistent/p.yaml"], "does not exist"),
    (["--ros-args", "-p", "diagnostics_period:=0.0"], "diagnostics_period"),
    (["--ros-args", "-p", "diagnostics_period:=-1"], "diagnostics_period"),
    (["--ros-args", "-p", "queue_size:=0"], "queue_size"),
    (["--ros-args", "-p", "queue_size:=-5"], "queue_size"),
    (["--ros-args", "-p", "max_image_pixels:=0"], "max_image_pixels"),
    (["--ros-args", "-p", "overlay_max_rate:=-5"], "overlay_max_rate"),
    (["--ros-args", "-p", "keyframe_intervall:=3"], "did you mean keyframe_interval"),
    (["--ros-args", "-p", "recognizer.backend:=nope"], "nope"),
    (["stray"], "unexpected argument"),
])
def test_bad_command_lines_give_one_line(args: list[str], word: str) -> None:
    r = run_cli(*args)
    assert r.returncode == 2 and word in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0, r.stderr


def test_bare_node_starts_with_defaults_and_stops_cleanly(tmp_path: Path) -> None:
    domain, env = domain_env()
    node = spawn("aerotrack_ros.ros.node", [], env, tmp_path / "node.log")
    client = Client(domain)
    try:
        diags = client.listen("/diagnostics", DiagnosticArray)
        wait_until(lambda: client.node.count_publishers("/aerotrack/instances") > 0, 60, "the node's outputs")
        wait_until(lambda: diags and diag_values(diags[-1]).get("state") == "active", 30, "state active")
        subs = {n for n, _ in client.node.get_topic_names_and_types()}
        assert {"/camera/image_raw", "/aerotrack/query", "/detections"} <= subs  # relative names at the root
    finally:
        client.close()
        code = stop(node)
    assert code == 0, (tmp_path / "node.log").read_text()
    assert "Traceback" not in (tmp_path / "node.log").read_text()


def png_declaring(w: int, h: int) -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00" * 4096)) + chunk(b"IEND", b""))


def test_decompression_bomb_and_stamp_jump_through_the_node(clip: tuple[list, list]) -> None:
    """A small PNG declaring 30000x30000 is refused from its header (RSS stays flat); a stamp jumping
    back by more than stamp_jump_s starts a new stream (counted) and the node keeps publishing."""
    domain, _ = domain_env()
    client = Client(domain)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        stop_ev = start_node(client, {**BASE, "image_topic": "/camera/image_raw/compressed",
                                      "diagnostics_period": 0.1, "stamp_jump_s": 0.5})
        cam = Camera(client, clip, "/camera/image_raw/compressed", jpeg=True)

        def out(n: int) -> None:
            wait_until(lambda: len(got) >= n, 60, f"{n} outputs")

        cam.send(0, 3, each=lambda i: out(i + 1))
        wait_until(lambda: diags and diag_values(diags[-1]).get("frames_out") == "3", 60, "diagnostics")
        rss0 = float(diag_values(diags[-1])["rss_mb"])
        bomb = FACTORY.store.types["sensor_msgs/msg/CompressedImage"](
            header=FACTORY.header(STAMP0 + 10 * 33_333_333, "cam"), format="png",
            data=np.frombuffer(png_declaring(30000, 30000), np.uint8))
        cam.img_pub.publish(FACTORY.serialize(bomb, "sensor_msgs/msg/CompressedImage"))
        wait_until(lambda: diags and diag_values(diags[-1]).get("skipped.too_large") == "1", 60, "the bomb counted")
        assert float(diag_values(diags[-1])["rss_mb"]) - rss0 < 200  # 30000x30000x3 would be 2.7 GB

        # the camera clock is reset: stamps jump back 1.07 s (> stamp_jump_s = 0.5): a new stream, it goes on
        frames, truth = clip
        for i in range(3):
            stamp = 5 + i * 33_333_333  # STAMP0 is 1 s: back to the epoch
            dets = [Detection(tuple(map(float, b)), "car", 0.9) for b in truth[i]]
            cam.det_pub.publish(detections_bytes(dets, stamp))
            cam.img_pub.publish(jpeg_bytes(frames[i], stamp))
            out(4 + i)
        # a diagnostics message is a snapshot: one sent while a frame is in flight counts it in, not yet
        # out; the books balance once every output is out (7 images in: 6 out + the bomb skipped)
        wait_until(lambda: diags and diag_values(diags[-1]).get("stream_restarts") == "1"
                   and diag_values(diags[-1]).get("frames_out") == "6", 60, "a new stream, every frame out")
        vals = diag_values(diags[-1])
        stop_ev.set()
        stop_ev.join()
    finally:
        client.close()
    assert len(got) == 6 and got[3].keyframe and got[3].frame_index == 0
    assert stamp_ns(got[3].header) < stamp_ns(got[2].header)
    old = {i.global_id for m in got[:3] for i in m.instances}
    new = {i.global_id for m in got[3:] for i in m.instances}
    assert old and new and min(new) > max(old)
    assert vals["frames_in"] == "7" and vals["skipped_inputs"] == "1"
    assert int(vals["frames_in"]) == int(vals["frames_out"]) + int(vals["skipped_inputs"])


@pytest.fixture(scope="module")
def clip() -> tuple[list, list]:
    from test_embedded_pair import make_clip

    return make_clip()


def test_hung_and_failing_recognizer_are_loud_and_the_stream_goes_on(clip: tuple[list, list]) -> None:
    """recognizer.timeout_s abandons a hung keyframe (counted; /diagnostics ERROR with the reason); a
    recognizer that raises on every keyframe raises the diagnostic to ERROR; frames keep coming out."""

    class Hangs:
        def __init__(self) -> None:
            self.release = threading.Event()

        def detect(self, image, phrases, stamp):
            assert self.release.wait(120)
            return []

    class Raises:
        def detect(self, image, phrases, stamp):
            raise RuntimeError("CUDA out of memory")

    for rec, timeout, reason in ((Hangs(), 0.3, "timeout_s"), (Raises(), 30.0, "CUDA out of memory")):
        domain, _ = domain_env()
        client = Client(domain)
        try:
            got = client.listen("/aerotrack/instances", InstanceArray)
            diags = client.listen("/diagnostics", DiagnosticArray)
            stop_ev = start_node(client, {**BASE, "recognizer.threaded": "false", "recognizer.timeout_s": timeout,
                                          "keyframe_interval": 2, "diagnostics_period": 0.1}, recognizer=rec)
            cam = Camera(client, clip)
            cam.send(0, 6, each=lambda i: wait_until(lambda: len(got) == i + 1, 30, f"output {i}"))  # noqa: B023
            wait_until(lambda: diags and level(diags[-1]) == 2  # noqa: B023
                       and diag_values(diags[-1])["frames_out"] == "6", 20, "diagnostics ERROR")  # noqa: B023
            status = diags[-1].status[0]
            vals = diag_values(diags[-1])
            stop_ev.set()
            stop_ev.join()
        finally:
            if isinstance(rec, Hangs):
                rec.release.set()
            client.close()
        assert reason in status.message and int(vals["recognizer_errors"]) >= 1
        assert vals["frames_out"] == "6"
        if isinstance(rec, Hangs):
            assert vals["recognizer_timeouts"] == "1" and int(vals["keyframes_skipped_busy"]) >= 1


def level(msg: DiagnosticArray) -> int:
    lv = msg.status[0].level
    return lv[0] if isinstance(lv, bytes) else int(lv)  # a `byte` field: bytes in rclpy


def test_node_restarted_mid_stream_picks_up(clip: tuple[list, list]) -> None:
    """Kill the node mid-stream and start it again: the new process takes the stream from there."""
    domain, _ = domain_env()
    client = Client(domain)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        for run, (first, n) in enumerate(((0, 5), (5, 5))):
            stop_ev = start_node(client, {**BASE})
            if run == 0:
                cam = Camera(client, clip)
            wait_until(lambda: cam.img_pub.get_subscription_count() == 1  # noqa: B023
                       and cam.det_pub.get_subscription_count() == 1, 30, "the new node matched")  # noqa: B023
            total = len(got)
            cam.send(first, n, each=lambda i, t=total, f=first: wait_until(lambda: len(got) == t + i - f + 1, 30,
                                                                          f"output {i}"))
            stop_ev.set()
            stop_ev.join()
            wait_until(lambda: client.node.count_publishers("/aerotrack/instances") == 0
                       and cam.img_pub.get_subscription_count() == 0, 30, "the node gone")  # noqa: B023
    finally:
        client.close()
    assert [stamp_ns(m.header) for m in got] == [STAMP0 + i * 33_333_333 for i in range(10)]
    assert got[5].keyframe and got[5].frame_index == 0 and len(got[5].instances) > 0


def test_recorder_killed_with_sigkill_leaves_a_readable_prefix(tmp_path: Path) -> None:
    """kill -9 of aerotrack-record: the MCAP has no summary, but every complete chunk reads back, in order."""
    from sensor_msgs.msg import Image
    from test_ros_common import image_bytes

    from aerotrack_ros.bag import BagError, open_bag

    domain, env = domain_env()
    out = tmp_path / "rec.mcap"
    rec = spawn("aerotrack_ros.ros.record", ["-o", str(out), "/camera/image_raw", "--reliable"], env,
                tmp_path / "rec.log")
    client = Client(domain)
    rng = np.random.default_rng(0)
    try:
        pub = client.publisher("/camera/image_raw", Image)
        wait_until(lambda: pub.get_subscription_count() > 0, 60, "the recorder's subscription")
        stamps = [STAMP0 + i * 33_333_333 for i in range(40)]
        for s in stamps:  # noise images do not compress: each ~1 MiB chunk holds about one image
            pub.publish(image_bytes(rng.integers(0, 255, (512, 640, 3), dtype=np.uint8), s))
        wait_until(lambda: out.exists() and out.stat().st_size > 8 * 2**20, 60, "several chunks on disk")
        rec.kill()
        rec.wait(10)
    finally:
        client.close()
        if rec.poll() is None:
            rec.kill()
    got: list[int] = []
    with pytest.raises(BagError, match="truncated or corrupt"):
        for m in open_bag(out).messages():
            got.append(stamp_ns(m.msg.header))
    assert len(got) >= 4 and got == stamps[: len(got)]
