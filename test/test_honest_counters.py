"""Honest counters and loud failures, through aerotrack-replay and aerotrack-node's command lines.

Frames and other inputs are counted apart, so ``frames_in = frames_out + dropped_frames + skipped_frames``
holds exactly; a malformed detections message or a query of the wrong type is skipped and counted (exit 4);
a run whose every frame is skipped still writes its final /diagnostics, at ERROR; a budget of 0 is refused.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_embedded_pair import make_clip

from aerotrack_ros.bag import BagWriter, make_compressed_msg, make_detections_msg, make_string_msg, open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.types import Detection

ROOT = Path(__file__).resolve().parents[1]
DT = 33_333_333


def bag_with(path: Path, n: int, *, bad_queries: int = 0, bad_detections: int = 0, int_query: bool = False,
             corrupt_all: bool = False) -> Path:
    frames, truth = make_clip()
    with BagWriter(path) as w:
        ts = w.typestore
        w.add_topic("/camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage")
        w.add_topic("/detections", "vision_msgs/msg/Detection2DArray")
        w.add_topic("/aerotrack/query", "std_msgs/msg/Int32" if int_query else "std_msgs/msg/String")
        if int_query:
            w.write("/aerotrack/query", 1, ts.types["std_msgs/msg/Int32"](data=5))
        if bad_queries:
            w.write("/aerotrack/query", 1, make_string_msg(ts, "car"))
        for k in range(bad_queries):
            w.write("/aerotrack/query", 2 + k, make_string_msg(ts, " , "))  # no phrase: refused
        for i in range(n):
            stamp = 1_000_000_000 + i * DT
            msg = make_compressed_msg(ts, frames[i % len(frames)], stamp, "cam")
            if corrupt_all:
                msg.data = np.frombuffer(b"\xff\xd8garbage" * 20, np.uint8)
            w.write("/camera/image_raw/compressed", stamp, msg)
            if i < bad_detections:
                w.write("/detections", stamp + 1, b"\x00\x01\x00\x00garbage")  # does not deserialise
            else:
                dets = [Detection(tuple(float(v) for v in b), "car", 0.9) for b in truth[i % len(truth)]]
                w.write("/detections", stamp + 1, make_detections_msg(ts, dets, stamp))
    return path


def diag_last(out: Path):
    with open_bag(out) as r:
        msgs = [m.msg for m in r.messages(["/diagnostics"])]
    st = msgs[-1].status[0]
    return st, {kv.key: kv.value for kv in st.values}


def run(tmp: Path, bag: Path, *extra: str) -> int:
    return replay_main([str(bag), "-o", str(tmp / "o.mcap"), "--ytvis", str(tmp / "r.json"), "--no-progress",
                        "-p", "query:=car", *extra])


def test_bad_queries_are_other_inputs_not_frames(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bag = bag_with(tmp_path / "in.mcap", 10, bad_queries=2)  # "car", then two empty queries
    code = replay_main([str(bag), "-o", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"),
                        "--no-progress"])
    err = capsys.readouterr().err
    assert code == 4 and "0 of 10 frames and 2 other inputs skipped" in err, err  # was "2 of 10 frames"
    _st, d = diag_last(tmp_path / "o.mcap")
    assert d["frames_in"] == d["frames_out"] == "10" and d["skipped_frames"] == "0"
    assert d["skipped_other_inputs"] == d["skipped.bad_query"] == "2" and d["skipped_inputs"] == "2"
    assert int(d["frames_in"]) == int(d["frames_out"]) + int(d["dropped_frames"]) + int(d["skipped_frames"])


def test_a_malformed_detections_message_is_skipped_and_counted(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bag = bag_with(tmp_path / "in.mcap", 10, bad_detections=1)
    code = run(tmp_path, bag)
    err = capsys.readouterr().err
    assert code == 4, err  # skipped and counted, not a damaged bag (3)
    assert "0 of 10 frames and 1 other inputs skipped" in err and "skipped.bad_detections=1" in err
    _st, d = diag_last(tmp_path / "o.mcap")
    assert d["frames_in"] == "10" and d["frames_out"] == "10" and d["skipped_frames"] == "0"
    assert d["skipped_other_inputs"] == "1" and d["skipped.bad_detections"] == "1"
    assert int(d["frames_in"]) == int(d["frames_out"]) + int(d["dropped_frames"]) + int(d["skipped_frames"])


def test_a_query_topic_of_another_type_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bag = bag_with(tmp_path / "in.mcap", 6, int_query=True)
    code = replay_main([str(bag), "-o", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"),
                        "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "std_msgs/msg/Int32" in err and err.count("\n") == 1, err
    assert not (tmp_path / "o.mcap").exists()


def test_every_frame_skipped_writes_final_error_diagnostics(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bag = bag_with(tmp_path / "in.mcap", 40, corrupt_all=True)
    code = run(tmp_path, bag)
    err = capsys.readouterr().err
    assert code == 4 and "40 of 40 frames skipped" in err, err
    st, d = diag_last(tmp_path / "o.mcap")
    assert st.level in (2, b"\x02") and "40 frames were all skipped" in st.message
    assert d["frames_in"] == "40" and d["frames_out"] == "0" and d["skipped_frames"] == "40"
    assert d["skipped.corrupt_compressed"] == "40"


@pytest.mark.parametrize("name", ["recognizer.budget", "recognizer.max_detections"])
def test_a_zero_budget_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture, name: str) -> None:
    bag = bag_with(tmp_path / "in.mcap", 3)
    assert run(tmp_path, bag, "-p", f"{name}:=0") == 2
    err = capsys.readouterr().err
    assert name in err and "[1," in err
    r = subprocess.run([sys.executable, "-m", "aerotrack_ros.ros.node", "--ros-args", "-p", f"{name}:=0"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 2 and name in r.stderr and "Traceback" not in r.stderr


def test_the_node_raises_error_diagnostics_on_sustained_skips(tmp_path: Path) -> None:
    """60 frames in a row that cannot be used (an unsupported encoding): /diagnostics goes to ERROR once 30 in a
    row were skipped, and the counters add up (frames_in = frames_out + dropped_frames + skipped_frames). (The
    first few may be lost before DDS matching completes on the publisher's side: counted from what arrived; the
    queue holds all 60, so a slow host drops none of them as queue_full before they are skipped.)"""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Image
    from test_ros_common import Client, diag_values, domain_env, image_bytes, spawn, stop, wait_until

    frames, _ = make_clip()
    domain, env = domain_env()
    node = spawn("aerotrack_ros.ros.node", ["--ros-args", "-p", "query:=car", "-p", "image_qos.reliability:=reliable",
                                            "-p", "image_qos.depth:=100", "-p", "queue_size:=100",
                                            "-p", "diagnostics_period:=0.2"],
                 env, tmp_path / "node.log")
    client = Client(domain)
    try:
        diags = client.listen("/diagnostics", DiagnosticArray)
        pub = client.publisher("/camera/image_raw", Image)
        wait_until(lambda: pub.get_subscription_count() > 0, 60, "the node's image subscription")
        for i in range(60):
            pub.publish(image_bytes(frames[0], 1_000_000_000 + i * DT, encoding="yuv422"))

        def settled() -> bool:  # the books are read once every frame that arrived is through (none in flight)
            with client._lock:
                m = diags[-1] if diags else None
            v = diag_values(m) if m is not None else {}
            return m is not None and m.status[0].level in (2, b"\x02") and int(v["frames_in"]) == (
                int(v["frames_out"]) + int(v["dropped_frames"]) + int(v["skipped_frames"]))

        wait_until(settled, 60, "ERROR diagnostics after 60 skipped frames")
        with client._lock:
            m = diags[-1]
        v = diag_values(m)
        assert "all skipped" in m.status[0].message and int(v["skipped_frames"]) >= 30, v
        assert int(v["frames_in"]) == int(v["frames_out"]) + int(v["dropped_frames"]) + int(v["skipped_frames"])
        assert v["frames_out"] == "0"
    finally:
        client.close()
        stop(node)
