"""aerotrack-batch: Ray batch replay of the bundled bags, equal to single replays, resumable, failures isolated."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

from aerotrack_ros.batch.cli import main
from aerotrack_ros.cli import replay
from aerotrack_ros.eval import evaluate_files

pytest.importorskip("ray")

BAGS = Path(__file__).resolve().parents[1] / "bags"
MAX_FRAMES = "30"


def _topic_diff(a: Path, b: Path) -> str:
    """Which topics' messages differ between two MCAPs (for a precise failure message)."""
    from mcap.reader import make_reader

    def msgs(p: Path) -> list:
        with open(p, "rb") as fh:
            return [(ch.topic, m.log_time, bytes(m.data)) for _, ch, m in make_reader(fh).iter_messages()]

    ma, mb = msgs(a), msgs(b)
    if len(ma) != len(mb):
        return f"{len(ma)} vs {len(mb)} messages"
    topics = sorted({x[0] for x, y in zip(ma, mb) if x != y})
    return f"messages differ on {topics}" if topics else "same messages, different container bytes"


def test_ray_outputs_equal_single_replays(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bags = [BAGS / "raw_short.mcap", BAGS / "occlusion", BAGS / "dense.mcap"]  # bare, rosbag2 dir, bare
    out = tmp_path / "batch"
    assert main([*map(str, bags), "--out", str(out), "--workers", "2", "--max-frames", MAX_FRAMES,
                 "--no-progress"]) == 0
    assert "3 bags: 3 replayed" in capsys.readouterr().out
    for bag in bags:
        name = bag.name.removesuffix(".mcap")
        ref = tmp_path / "single" / name
        assert replay.main([str(bag), "--output", str(ref) + ".mcap", "--ytvis", str(ref) + ".json",
                            "--max-frames", MAX_FRAMES, "--no-progress"]) == 0
        done = json.loads((out / f"{name}.done").read_text())
        assert done["exit_code"] == 0 and done["reason"] == ""
        assert (out / f"{name}.json").read_bytes() == Path(str(ref) + ".json").read_bytes(), name
        same = (out / f"{name}.mcap").read_bytes() == Path(str(ref) + ".mcap").read_bytes()
        assert same, f"{name}.mcap: {_topic_diff(out / f'{name}.mcap', Path(str(ref) + '.mcap'))}"


def test_corrupt_bag_fails_alone_and_resume_skips(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    corrupt = tmp_path / "in" / "corrupt.mcap"
    corrupt.parent.mkdir()
    corrupt.write_bytes((BAGS / "raw_short.mcap").read_bytes()[:1_000_000])  # cut inside a chunk
    out = tmp_path / "batch"
    good = [str(BAGS / "raw_short.mcap"), str(BAGS / "occlusion")]
    argv = ["--out", str(out), "--workers", "2", "--max-frames", "20", "--no-progress"]
    assert main([good[0], str(corrupt), good[1], *argv]) == 1
    cap = capsys.readouterr()
    assert "3 bags: 2 replayed, 0 complete from before (skipped), 1 failed" in cap.out
    failed = [ln for ln in cap.err.splitlines() if ln.startswith("FAILED")]
    assert len(failed) == 1 and failed[0].startswith("FAILED corrupt: ") and "replay exit code 3" in failed[0]
    assert "truncated or corrupt" in failed[0]
    assert json.loads((out / "corrupt.done").read_text())["exit_code"] == 3
    for name in ("raw_short", "occlusion"):
        assert json.loads((out / f"{name}.done").read_text())["exit_code"] == 0
    stamps = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}

    # same command again: the complete bags are skipped, the failed one is tried again (and fails again);
    # serially this time (the executor is not part of a job's identity: Ray's outputs count as complete)
    assert main([good[0], str(corrupt), good[1], *argv, "--serial"]) == 1
    assert "3 bags: 0 replayed, 2 complete from before (skipped), 1 failed" in capsys.readouterr().out
    for name in ("raw_short", "occlusion"):
        for suffix in (".mcap", ".json", ".done", ".log"):
            assert (out / f"{name}{suffix}").stat().st_mtime_ns == stamps[f"{name}{suffix}"], name + suffix

    # without the corrupt bag: nothing to replay (Ray not even started), then the GT beside each bag is used
    assert main([*good, *argv]) == 0
    assert "2 bags: 0 replayed, 2 complete from before (skipped), 0 failed" in capsys.readouterr().out
    metrics = json.loads((out / "eval" / "METRICS.json").read_text())
    gt = json.loads((out / "eval" / "gt.json").read_text())
    assert [v["length"] for v in gt["videos"]] == [12, 20]  # cut to --max-frames like the replays
    assert metrics == evaluate_files(str(out / "eval" / "gt.json"), str(out / "eval" / "results.json"))
    results = json.loads((out / "eval" / "results.json").read_text())
    singles = [json.loads((out / f"{n}.json").read_text()) for n in ("raw_short", "occlusion")]
    assert len(results) == sum(map(len, singles))
    assert sorted({r["video_id"] for r in results}) == [1, 2]
    assert (out / "eval" / "table.md").read_text().startswith("| Model | person | car |")

    # a changed parameter is a different job: replayed again
    assert main([good[0], *argv, "--serial", "-p", "lia.enabled:=false"]) == 0
    assert "1 bags: 1 replayed" in capsys.readouterr().out


def test_list_file_glob_and_folder_inputs_serial(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = tmp_path / "bags"
    folder.mkdir()
    shutil.copy(BAGS / "raw_short.mcap", folder / "a.mcap")
    shutil.copy(BAGS / "raw_short.mcap", folder / "b.mcap")
    shutil.copytree(BAGS / "occlusion", folder / "c")
    (tmp_path / "list.txt").write_text("# bags\nbags/a.mcap\n\nbags/c  # rosbag2 folder\n")
    out = tmp_path / "out"
    base = ["--out", str(out), "--serial", "--max-frames", "2", "--no-progress"]
    assert main([f"@{tmp_path / 'list.txt'}", *base]) == 0
    assert sorted(p.name for p in out.glob("*.done")) == ["a.done", "c.done"]
    assert main([str(folder / "*.mcap"), *base]) == 0  # a glob: a is complete, b is new
    assert "2 bags: 1 replayed, 1 complete from before" in capsys.readouterr().out
    assert main([str(folder), *base]) == 0  # a folder of bags
    assert "3 bags: 0 replayed, 3 complete from before" in capsys.readouterr().out


@pytest.mark.parametrize("case,pattern", [
    ("missing", "no such bag"),
    ("duplicate", "would both write raw_short.mcap"),
    ("param", "unknown parameter 'lia.nope'"),
    ("empty_glob", "the pattern matches no bag"),
])
def test_bad_input_one_line(tmp_path: Path, capsys: pytest.CaptureFixture, case: str, pattern: str) -> None:
    dup = tmp_path / "raw_short.mcap"
    shutil.copy(BAGS / "raw_short.mcap", dup)
    (tmp_path / "notes.json").write_text("{}")  # matched by the glob case, but not a bag
    args = {"missing": [str(tmp_path / "nope.mcap")],
            "duplicate": [str(BAGS / "raw_short.mcap"), str(dup)],
            "param": [str(dup), "-p", "lia.nope:=1"],
            "empty_glob": [str(tmp_path / "*.json")]}[case]
    assert main([*args, "--out", str(tmp_path / "out"), "--serial"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aerotrack-batch: error: ") and pattern in err[0]
    assert not (tmp_path / "out").exists()


def test_without_ray_installed_says_how(tmp_path: Path, capsys: pytest.CaptureFixture,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray → ImportError
    assert main([str(BAGS / "raw_short.mcap"), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Ray is not installed" in err[0] and "pip install" in err[0]
