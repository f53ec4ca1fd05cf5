"""The tools beside replay, tried as a careless or unlucky user would: no traceback, nothing lost.

eval --plot with another suffix, build-dataset with an absurd image size, the node with a -p value that
is not YAML, batch / benchmark with an --out that cannot be written, a full disk, and Ctrl-C in a serial
and in a Ray batch (the whole batch stops with a summary and exit 130).
"""

from __future__ import annotations

import errno
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from test_replay import write_bag

from aerotrack_ros.batch import benchmark
from aerotrack_ros.batch.cli import main as batch_main
from aerotrack_ros.eval import cli as eval_cli
from aerotrack_ros.eval.build_dataset import main as build_main

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_eval_plot_with_a_json_name_writes_a_png(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    res = tmp_path / "r.json"
    res.write_text("[]")
    out = tmp_path / "out.json"
    assert eval_cli.main(["--gt", str(BAGS / "raw_short.gt.json"), "--results", str(res), "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_eval_on_a_full_disk_keeps_the_previous_metrics(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    res = tmp_path / "r.json"
    res.write_text("[]")
    metrics = tmp_path / "METRICS.json"
    metrics.write_text('{"earlier": "good"}')
    real = Path.write_text

    def full(self: Path, text: str, *a: object, **k: object) -> int:  # half written, then ENOSPC
        real(self, text[: len(text) // 2], *a, **k)
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_text", full)
    code = eval_cli.main(["--gt", str(BAGS / "raw_short.gt.json"), "--results", str(res), "--json", str(metrics)])
    monkeypatch.undo()
    assert code == 1 and "No space left on device" in one_error_line(capsys.readouterr().err)
    assert metrics.read_text() == '{"earlier": "good"}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["METRICS.json", "r.json"]  # no temporary left


def test_build_dataset_with_a_huge_image_size_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    src = tmp_path / "in.txt"
    src.write_text("1,1,10,20,30,15,1,3,1\n")
    code = build_main([str(src), "--format", "mot", "--width", "100000", "--height", "100000",
                       "-o", str(tmp_path / "o.json")])
    assert code == 1 and "100000x100000" in one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "o.json").exists()


def test_node_with_a_query_that_is_not_yaml_is_one_line() -> None:
    r = subprocess.run([sys.executable, "-m", "aerotrack_ros.ros.node", "--ros-args", "-p", "query:=,,,"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 2 and "query" in one_error_line(r.stderr)


def test_batch_and_benchmark_refuse_an_out_that_cannot_be_written(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture) -> None:
    bag = write_bag(tmp_path / "a.mcap", n=4)
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    for out in (blocker / "out", Path("/proc/aerotrack_no_such/out")):
        assert batch_main([str(bag), "--out", str(out), "--serial", "--no-progress"]) == 2
        assert "--out" in one_error_line(capsys.readouterr().err)
        assert benchmark.main([str(BAGS / "raw_short.gt.json"), "--out", str(out), "--serial", "--no-progress"]) == 2
        assert "--out" in one_error_line(capsys.readouterr().err)


def test_a_full_disk_stops_the_batch_at_once_with_the_path(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    from aerotrack_ros.bag import writer

    bags = [write_bag(tmp_path / f"{n}.mcap", n=4) for n in ("a", "b", "c")]
    real = writer.BagWriter.write

    def full(self: writer.BagWriter, topic: str, stamp: int, msg: object) -> None:
        if "/aerotrack/" in topic:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        real(self, topic, stamp, msg)

    monkeypatch.setattr(writer.BagWriter, "write", full)
    out = tmp_path / "out"
    code = batch_main([*map(str, bags), "--out", str(out), "--serial", "--no-progress"])
    cap = capsys.readouterr()
    assert code == 1, cap.err
    assert "3 bags: 0 replayed, 0 complete from before (skipped), 1 failed, 2 not run" in cap.out
    line = next(ln for ln in cap.err.splitlines() if "stopped" in ln)
    assert "disk is full" in line and "No space left on device" in line and str(out) in line
    assert not (out / "b.log").exists() and not (out / "c.log").exists()  # later bags never started
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def _interrupt_batch(tmp_path: Path, extra: list[str], first_tmp_glob: str) -> subprocess.CompletedProcess:
    bags = [BAGS / "light_pan.mcap", BAGS / "dense.mcap", BAGS / "raw_short.mcap"]
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "aerotrack_ros.batch.cli", *map(str, bags), "--out", str(out),
                             "--no-progress", *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 240
    while not list(out.glob(first_tmp_glob)):  # a replay is under way
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=240)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def test_ctrl_c_stops_a_serial_batch_with_a_summary(tmp_path: Path) -> None:
    r = _interrupt_batch(tmp_path, ["--serial"], ".light_pan.mcap.aerotrack-tmp-*")
    assert r.returncode == 130, r.stderr
    assert "Traceback" not in r.stderr and "interrupted by SIGINT" in r.stderr
    assert "2 not run" in r.stdout  # dense and raw_short never started
    out = tmp_path / "out"
    assert not (out / "dense.log").exists() and not (out / "raw_short.log").exists()
    assert json.loads((out / "light_pan.done").read_text())["exit_code"] == 130  # not "complete": redone next time
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize(("where", "reason"), [
    ("outputs", "interrupted by SIGINT after 0 frames; outputs are partial"),
    ("pipeline", "interrupted by SIGINT before the first frame; nothing written"),
])
def test_ctrl_c_while_a_replay_starts_is_a_first_ctrl_c(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                        monkeypatch: pytest.MonkeyPatch, where: str,
                                                        reason: str) -> None:
    """The SIGINT lands while the first replay of a serial batch is starting: building its pipeline (a
    model loading), or creating its outputs (its temporaries exist, the bag writer is being set up:
    where the Ctrl-C tests around send theirs). The second once raised a KeyboardInterrupt ("interrupted
    twice; outputs discarded", hidden temporaries left: the Ctrl-C tests failed 1 run in ~20); both are
    now a first Ctrl-C like any other."""
    from aerotrack_ros.bag import writer
    from aerotrack_ros.cli import replay

    sent: list[int] = []

    def interrupting(real: Any, when: Any = lambda *a: True) -> Any:
        def call(*a: object, **k: object) -> Any:
            if not sent and when(*a):
                sent.append(1)
                signal.raise_signal(signal.SIGINT)  # handled at once, here in the main thread
            return real(*a, **k)
        return call

    bags = [write_bag(tmp_path / f"{n}.mcap", n=4) for n in ("a", "b")]
    if where == "outputs":
        monkeypatch.setattr(writer.BagWriter, "add_topic", interrupting(writer.BagWriter.add_topic,
                                                                        lambda _w, topic, *a: "/aerotrack/" in topic))
    else:
        monkeypatch.setattr(replay, "build_pipeline", interrupting(replay.build_pipeline))
    out = tmp_path / "out"
    assert batch_main([*map(str, bags), "--out", str(out), "--serial", "--no-progress"]) == 130
    cap = capsys.readouterr()
    assert sent and reason in cap.err, cap.err
    assert "interrupted twice" not in cap.err and "1 not run" in cap.out
    assert json.loads((out / "a.done").read_text())["exit_code"] == 130 and not (out / "b.log").exists()
    assert (out / "a.mcap").exists() == (where == "outputs")
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no hidden temporaries left


def test_ctrl_c_stops_a_ray_batch_with_a_summary(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    r = _interrupt_batch(tmp_path, ["--workers", "1"], ".*.aerotrack-tmp-*")
    assert r.returncode == 130, r.stderr
    assert "Traceback" not in r.stderr and "interrupted by SIGINT" in r.stderr, r.stderr
    assert "not run" in r.stdout
    out = tmp_path / "out"
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no hidden temporaries left
    shutil.rmtree(out)


def test_a_bag_whose_files_cannot_be_written_fails_alone(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bags = [write_bag(tmp_path / f"{n}.mcap", n=4) for n in ("a", "b")]
    out = tmp_path / "out"
    (out / "a.log").mkdir(parents=True)  # a's log cannot be written: a folder of the user's is in its place
    (out / "a.log" / "keep.txt").write_text("the user's")
    code = batch_main([*map(str, bags), "--out", str(out), "--serial", "--no-progress"])
    cap = capsys.readouterr()
    assert code == 1 and "2 bags: 1 replayed, 0 complete from before (skipped), 1 failed" in cap.out, cap
    failed = next(ln for ln in cap.err.splitlines() if ln.startswith("FAILED a:"))
    assert "a.log" in failed and "Traceback" not in cap.err
    assert (out / "a.log" / "keep.txt").read_text() == "the user's"
    assert json.loads((out / "b.done").read_text())["exit_code"] == 0
