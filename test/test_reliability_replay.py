"""Nothing lost, nothing crashes — aerotrack-replay and aerotrack-generate-bag through their command lines.

Inputs are never overwritten, a failed run never replaces a good output, bad frames are skipped and
counted (the rest goes on), stamps follow the one policy of the frame path, and a signal ends the run
with a valid partial result.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_embedded_pair import make_clip
from test_replay import N, write_bag

from aerotrack_ros.bag import (
    BagWriter,
    make_compressed_msg,
    make_detections_msg,
    make_string_msg,
    open_bag,
)
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.types import Detection

ROOT = Path(__file__).resolve().parents[1]


def digest(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted([path] if path.is_file() else path.rglob("*")):
        if f.is_file():
            h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()


def diag_last(out: Path) -> dict[str, str]:
    with open_bag(out) as r:
        msgs = [m.msg for m in r.messages(["/diagnostics"])]
    return {kv.key: kv.value for kv in msgs[-1].status[0].values}


@pytest.mark.parametrize("form", ["file", "rosbag2"])
def test_outputs_touching_the_input_are_refused_before_anything_is_written(tmp_path: Path, capsys, form: str) -> None:
    bag = write_bag(tmp_path / ("in.mcap" if form == "file" else "in"), n=6,
                    fmt="mcap" if form == "file" else "rosbag2")
    before = digest(bag)
    inner = next(bag.glob("*.mcap")) if form == "rosbag2" else bag
    cases = [
        ["--output", str(bag), "--ytvis", str(tmp_path / "r.json")],
        ["--output", str(tmp_path / "o.mcap"), "--ytvis", str(bag)],
        ["--output", str(tmp_path / "o.mcap"), "--ytvis", str(inner)],
        ["--output", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"), "--overlay", str(inner)],
        ["--output", str(tmp_path), "--ytvis", str(tmp_path / "r.json"), "--format", "rosbag2"],  # contains it
        ["--output", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "o.mcap")],
    ]
    if form == "rosbag2":
        cases.append(["--output", str(bag / "sub.mcap"), "--ytvis", str(tmp_path / "r.json")])  # inside it
    for args in cases:
        assert replay_main([str(bag), *args, "--no-progress"]) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err, err
        assert digest(bag) == before
    assert not (tmp_path / "o.mcap").exists() and not (tmp_path / "r.json").exists()
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert replay_main([str(bag), "--output", str(blocker / "o.mcap"), "--ytvis", str(tmp_path / "r.json"),
                        "--no-progress"]) == 2
    assert "not writable" in capsys.readouterr().err


def test_a_failed_run_leaves_the_previous_outputs_untouched(tmp_path: Path, capsys) -> None:
    bag = write_bag(tmp_path / "in.mcap", n=12)
    out, res = tmp_path / "out.mcap", tmp_path / "r.json"
    assert replay_main([str(bag), "-o", str(out), "--ytvis", str(res), "--no-progress"]) == 0
    good = digest(out), res.read_text()
    # the overlay video cannot be opened (unknown container): the run fails after processing began
    code = replay_main([str(bag), "-o", str(out), "--ytvis", str(res), "--no-progress",
                        "--overlay", str(tmp_path / "v.unknown")])
    assert code == 2 and "video" in capsys.readouterr().err
    assert (digest(out), res.read_text()) == good
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left behind
    # a successful rerun replaces them (same bytes: replay is deterministic)
    assert replay_main([str(bag), "-o", str(out), "--ytvis", str(res), "--no-progress"]) == 0
    assert (digest(out), res.read_text()) == good


def test_explicit_query_beats_the_recorded_one(tmp_path: Path, capsys) -> None:
    """The README's example: -p query:="car, truck, bus" on a bag whose recorded query lists 8 classes."""
    occ = ROOT / "bags" / "occlusion"
    args = ["--output", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"), "--no-progress",
            "--max-frames", "30"]
    assert replay_main([str(occ), *args, "-p", "query:=car, truck, bus"]) in (0, 4)
    out = capsys.readouterr().out
    assert "query 'car, truck, bus' (given)" in out
    labels = {t["label"] for t in json.loads((tmp_path / "r.json").read_text())}
    assert labels and labels <= {"car", "truck", "bus"}
    with open_bag(tmp_path / "o.mcap") as r:
        inst = [m.msg for m in r.messages(["/aerotrack/instances"])]
    assert {i.label for m in inst for i in m.instances} <= {"car", "truck", "bus"}
    assert replay_main([str(occ), *args]) in (0, 4)
    out = capsys.readouterr().out
    assert "(recorded on /aerotrack/query)" in out
    assert {t["label"] for t in json.loads((tmp_path / "r.json").read_text())} - {"car", "truck", "bus"}


def write_custom_bag(path: Path, stamps: list[int], corrupt: set[int] = frozenset()) -> Path:
    frames, truth = make_clip()
    with BagWriter(path) as w:
        ts = w.typestore
        w.add_topic("/camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage")
        w.add_topic("/detections", "vision_msgs/msg/Detection2DArray")
        w.add_topic("/aerotrack/query", "std_msgs/msg/String")
        w.write("/aerotrack/query", 1, make_string_msg(ts, "car"))
        for i, stamp in enumerate(stamps):
            msg = make_compressed_msg(ts, frames[i], stamp, "cam")
            if i in corrupt:
                msg.data = np.frombuffer(b"\xff\xd8garbage" * 20, np.uint8)
            w.write("/camera/image_raw/compressed", 1_000_000_000 + i * 33_333_333, msg)
            dets = [Detection(tuple(float(v) for v in b), "car", 0.9) for b in truth[i]]
            w.write("/detections", 1_000_000_000 + i * 33_333_333 + 1, make_detections_msg(ts, dets, stamp))
    return path


def test_an_undecodable_image_is_skipped_and_counted_the_rest_goes_on(tmp_path: Path, capsys) -> None:
    stamps = [1_000_000_000 + i * 33_333_333 for i in range(20)]
    bag = write_custom_bag(tmp_path / "in.mcap", stamps, corrupt={7})
    code = replay_main([str(bag), "-o", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"),
                        "--no-progress"])
    assert code == 4 and "skipped.corrupt_compressed=1" in capsys.readouterr().err
    d = diag_last(tmp_path / "o.mcap")
    assert d["frames_in"] == "20" and d["frames_out"] == "19" and d["skipped.corrupt_compressed"] == "1"
    res = json.loads((tmp_path / "r.json").read_text())
    assert all(len(t["segmentations"]) == 20 and t["segmentations"][7] is None for t in res)
    assert any(t["segmentations"][8] is not None for t in res)


def test_stamp_policy_duplicates_out_of_order_and_a_new_stream(tmp_path: Path, capsys) -> None:
    """Same policy as the node: duplicate / slightly older stamps are skipped; a jump back by more than
    stamp_jump_s (a looped recording) starts a new stream whose ids never repeat the old ones."""
    dt = 33_333_333
    s = [10_000_000_000 + i * dt for i in range(10)]
    stamps = s[:5] + [s[4], s[3]] + s[5:10] + [s[0] - 5_000_000_000 + i * dt for i in range(8)]
    bag = write_custom_bag(tmp_path / "in.mcap", stamps)
    code = replay_main([str(bag), "-o", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"),
                        "--no-progress", "-p", "keyframe_interval:=5"])
    assert code == 4
    d = diag_last(tmp_path / "o.mcap")
    assert d["skipped.duplicate_stamp"] == "1" and d["skipped.out_of_order"] == "1"
    assert d["stream_restarts"] == "1" and d["frames_out"] == str(len(stamps) - 2)
    with open_bag(tmp_path / "o.mcap") as r:
        inst = [m.msg for m in r.messages(["/aerotrack/instances"])]
    first, second = inst[:10], inst[10:]
    assert second[0].keyframe and second[0].frame_index == 0  # the keyframe grid restarts
    old = {i.global_id for m in first for i in m.instances}
    new = {i.global_id for m in second for i in m.instances}
    assert old and new and min(new) > max(old)  # a global id is never issued twice


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_replay_with_a_valid_partial_result(tmp_path: Path, sig: int) -> None:
    bag = ROOT / "bags" / "light_pan.mcap"
    out, res = tmp_path / "o.mcap", tmp_path / "r.json"
    proc = subprocess.Popen([sys.executable, "-m", "aerotrack_ros.cli.replay", str(bag), "-o", str(out),
                             "--ytvis", str(res), "--no-progress"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    tmp = tmp_path / f".o.mcap.aerotrack-tmp-{proc.pid}" / "o.mcap"
    while not (tmp.exists() and tmp.stat().st_size > 4096):  # frames were processed: a chunk was written
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.01)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], stderr
    assert "Traceback" not in stderr and "interrupted by" in stderr and "replayed" in stdout
    with open_bag(out) as r:  # closed properly: a summary, every message readable
        n = r.message_count("/aerotrack/instances")
    assert n is not None and 0 < n < 300
    results = json.loads(res.read_text())
    assert all(len(t["segmentations"]) <= 300 for t in results)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_generate_bag_refuses_to_overwrite_without_force(tmp_path: Path) -> None:
    out = tmp_path / "g.mcap"
    cmd = [sys.executable, "-m", "aerotrack_ros.sim.cli", "--preset", "light_pan", "--frames", "3",
           "--size", "64x48", "--out", str(out)]
    assert subprocess.run(cmd, cwd=ROOT, check=False, capture_output=True).returncode == 0
    before = digest(out)
    r = subprocess.run(cmd, cwd=ROOT, check=False, capture_output=True, text=True)
    assert r.returncode == 2 and "--force" in r.stderr and digest(out) == before
    assert subprocess.run([*cmd, "--force", "--seed", "9"], cwd=ROOT, check=False, capture_output=True).returncode == 0
    assert digest(out) != before


def test_bad_params_give_one_line(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "in.mcap", n=3)
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("aerotrack: [unclosed\n")
    for extra, word in [(["--params-file", str(bad_yaml)], "not valid YAML"),
                        (["--params-file", str(tmp_path / "nope.yaml")], "does not exist"),
                        (["-p", "keyframe_interval"], "name:=value"),
                        (["-p", "diagnostics_period:=0.0"], "diagnostics_period"),
                        (["-p", "max_image_pixels:=0"], "max_image_pixels"),
                        (["-p", "overlay_max_rate:=-5"], "overlay_max_rate"),
                        (["-p", "lia.enabled:=maybe"], "lia.enabled")]:
        r = subprocess.run([sys.executable, "-m", "aerotrack_ros.cli.replay", str(bag), "-o",
                            str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"), *extra],
                           cwd=ROOT, check=False, capture_output=True, text=True)
        assert r.returncode == 2 and word in r.stderr and r.stderr.count("\n") == 1, (extra, r.stderr)
    assert not (tmp_path / "o.mcap").exists()


def test_shutil_copy_of_a_bag_replays_identically(tmp_path: Path) -> None:
    """Byte-identical outputs for the same input (what batch replay relies on)."""
    bag = write_bag(tmp_path / "in.mcap", n=N // 2)
    shutil.copy(bag, tmp_path / "copy.mcap")
    for name in ("in", "copy"):
        assert replay_main([str(tmp_path / f"{name}.mcap"), "-o", str(tmp_path / f"{name}.out.mcap"),
                            "--ytvis", str(tmp_path / f"{name}.json"), "--no-progress"]) == 0
    assert (tmp_path / "in.out.mcap").read_bytes() == (tmp_path / "copy.out.mcap").read_bytes()
    assert (tmp_path / "in.json").read_bytes() == (tmp_path / "copy.json").read_bytes()
    assert os.path.getsize(tmp_path / "in.out.mcap") > 0


def test_deprecated_threads_warns_once_and_changes_nothing(tmp_path: Path) -> None:
    """``threads`` (the frame path is serial now) is still accepted: any value but 1 gives one WARN line and
    the serial bytes."""
    bag = ROOT / "bags" / "light_pan.mcap"
    outs, errs = {}, {}
    for threads in (1, 3):
        o, r = tmp_path / f"t{threads}.mcap", tmp_path / f"t{threads}.json"
        p = subprocess.run([sys.executable, "-m", "aerotrack_ros.cli.replay", str(bag), "-o", str(o), "--ytvis",
                            str(r), "--no-progress", "--max-frames", "20", "-p", f"threads:={threads}"],
                           capture_output=True, text=True, check=False)
        assert p.returncode in (0, 4), p.stderr
        outs[threads], errs[threads] = (o.read_bytes(), r.read_bytes()), p.stderr
    assert outs[1] == outs[3]
    assert "threads" not in errs[1]
    assert [ln for ln in errs[3].splitlines() if "threads" in ln] == [
        ("WARNING aerotrack_ros.params: parameter threads:=3 was removed and is ignored (still accepted for one "
         "release, then refused): the frame path is serial (threads did not pay on 2 cores: GIL-bound); delete it "
         "from your parameters")]
