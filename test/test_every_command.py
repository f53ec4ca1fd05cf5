"""Every console script of the package (setup.cfg's entry points): `--help` and a missing input without a
traceback, and the output rules of ``aerotrack_ros/outputs.py`` on each one that writes.

The rules: an output that is, contains, lies inside or resolves (symlink) to an input is refused; an
existing folder is replaced only when it is a bag this project wrote; a failed run leaves an existing
output as it was; nothing hidden is left behind. A new command must be listed here (the test fails
otherwise), so it cannot skip them.
"""

from __future__ import annotations

import configparser
import hashlib
import importlib
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from test_replay import write_bag

from aerotrack_ros.bag import BagWriter

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
MOT = "1,1,10,20,30,15,1,3,1\n2,1,12,21,30,15,1,3,1\n"


def console_scripts() -> dict[str, str]:
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    lines = [ln.strip() for ln in cfg["options.entry_points"]["console_scripts"].splitlines() if ln.strip()]
    return {name.strip(): target.strip() for name, _, target in (ln.partition("=") for ln in lines)}


SCRIPTS = console_scripts()
# a missing input for each command (file names under the test's tmp folder)
MISSING = {
    "aerotrack-demo": ["--bag", "{tmp}/missing.mcap", "--out", "{tmp}/o"],
    "aerotrack-replay": ["{tmp}/missing.mcap", "-o", "{tmp}/o.mcap", "--ytvis", "{tmp}/r.json"],
    "aerotrack-eval": ["--gt", "{tmp}/missing.json", "--results", "{tmp}/missing2.json"],
    "aerotrack-build-dataset": ["{tmp}/missing.txt", "--format", "mot", "-o", "{tmp}/o.json"],
    "aerotrack-batch": ["{tmp}/missing.mcap", "--out", "{tmp}/o", "--serial"],
    "aerotrack-benchmark": ["{tmp}/missing.json", "--out", "{tmp}/o", "--serial"],
    "aerotrack-node": ["--ros-args", "--params-file", "{tmp}/missing.yaml"],
    "aerotrack-play": ["{tmp}/missing.mcap"],
    "aerotrack-record": ["-o", "{tmp}/o.mcap"],  # no topic given
    "aerotrack-generate-bag": ["--uavdt", "{tmp}/missing.txt", "--out", "{tmp}/o.mcap"],
    "aerotrack-view": ["tracks", "{tmp}/missing.mcap"],
}
NON_WRITERS = {"aerotrack-node", "aerotrack-play"}  # they publish; they write no file


def test_every_console_script_is_covered() -> None:
    assert set(SCRIPTS) == set(MISSING), "a console script without a --help / missing-input case"
    assert set(SCRIPTS) == set(WRITERS) | NON_WRITERS, "a console script without its output-rule cases"


def _run(script: str, argv: list[str]) -> subprocess.CompletedProcess:
    mod, _, func = SCRIPTS[script].partition(":")
    code = f"import sys; from {mod} import {func}; sys.exit({func}())"  # what the console script runs
    return subprocess.run([sys.executable, "-c", code, *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=60, check=False)


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_help_and_a_missing_input_without_a_traceback(script: str, tmp_path: Path) -> None:
    r = _run(script, ["--help"])
    assert r.returncode == 0 and script in r.stdout and "Traceback" not in r.stderr, r.stderr
    r = _run(script, [a.format(tmp=tmp_path) for a in MISSING[script]])
    assert r.returncode != 0 and "Traceback" not in r.stderr + r.stdout, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1, r.stderr
    assert not any(tmp_path.iterdir()), "a failed command left files behind"


# ---- the output rules, per writing command ------------------------------------------------------------------

def digest(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted([path] if not path.is_dir() else path.rglob("*")):
        if f.is_file():
            h.update(str(f.relative_to(path.parent)).encode() + f.read_bytes())
    return h.hexdigest()


def user_folder(tmp: Path) -> Path:
    """The issue's reproduction: a folder holding a user's bags (every file ends in .mcap)."""
    d = tmp / "d"
    d.mkdir()
    (d / "dense.mcap").write_bytes(b"the user's dense bag")
    (d / "light_pan.mcap").write_bytes(b"the user's light_pan bag")
    return d


def old_file(path: Path) -> Path:
    path.write_bytes(b"an earlier good output")
    return path


def empty_image_bag(path: Path) -> Path:
    with BagWriter(path) as w:
        w.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        w.add_topic("/detections", "vision_msgs/msg/Detection2DArray")
    return path


Case = tuple[str, list[str], list[Path]]  # (what, argv, paths that must stay exactly as they were)


def replay_cases(t: Path) -> list[Case]:
    bag = write_bag(t / "in.mcap", n=6)
    (t / "link.mcap").symlink_to(bag)
    d = user_folder(t)
    outs = [old_file(t / "o.mcap"), old_file(t / "r.json")]
    empty = empty_image_bag(t / "empty.mcap")
    return [("a symlink to the input", [str(bag), "-o", str(t / "link.mcap"), "--ytvis", str(t / "x.json")], [bag]),
            ("a folder of the user's bags", [str(bag), "--format", "rosbag2", "-o", str(d), "--ytvis",
                                             str(t / "x.json")], [d, bag]),
            ("a bag with no image (exit 2)", [str(empty), "-o", str(outs[0]), "--ytvis", str(outs[1])], outs),
            ("--max-frames -5", [str(bag), "-o", str(outs[0]), "--ytvis", str(outs[1]), "--max-frames", "-5"], outs)]


def eval_cases(t: Path) -> list[Case]:
    gt = Path(shutil.copy(BAGS / "raw_short.gt.json", t / "G.json"))
    res = t / "R.json"
    res.write_text("[]")
    (t / "link.json").symlink_to(gt)
    bad = t / "bad.json"
    bad.write_text("[{")
    old = old_file(t / "METRICS.json")
    base = ["--gt", str(gt), "--results", str(res)]
    return [("--json the GT", [*base, "--json", str(gt)], [gt, res]),
            ("--json the results", [*base, "--json", str(res)], [gt, res]),
            ("--plot a symlink to the GT", [*base, "--plot", str(t / "link.json")], [gt]),
            ("--json a folder of the user's", [*base, "--json", str(user_folder(t))], [t / "d"]),
            ("unreadable results", ["--gt", str(gt), "--results", str(bad), "--json", str(old)], [old])]


def build_dataset_cases(t: Path) -> list[Case]:
    src = t / "in.txt"
    src.write_text(MOT)
    (t / "link.json").symlink_to(src)
    old = old_file(t / "out.json")
    opts = ["--format", "mot", "--width", "64", "--height", "48"]
    return [("-o the input", [str(src), *opts, "-o", str(src)], [src]),
            ("-o a symlink to the input", [str(src), *opts, "-o", str(t / "link.json")], [src]),
            ("-o a folder of the user's", [str(src), *opts, "-o", str(user_folder(t))], [t / "d"]),
            ("a second input that is missing", [str(src), str(t / "nope.txt"), *opts, "-o", str(old)], [old])]


def batch_cases(t: Path) -> list[Case]:
    bags = t / "bags"
    bags.mkdir()
    bag = write_bag(bags / "a.mcap", n=6)
    (t / "link").symlink_to(bags)
    out = t / "out"
    out.mkdir()
    olds = [old_file(out / "e.mcap"), old_file(out / "e.json")]
    empty = empty_image_bag(t / "e.mcap")
    afile = old_file(t / "afile")
    return [("--out holds the bag", [str(bag), "--out", str(bags), "--serial"], [bags]),
            ("--out a symlink to the bags' folder", [str(bag), "--out", str(t / "link"), "--serial"], [bags]),
            ("--out a file", [str(bag), "--out", str(afile), "--serial"], [afile]),
            ("a bag with no image", [str(empty), "--out", str(out), "--serial", "--no-progress"], olds)]


def benchmark_cases(t: Path) -> list[Case]:
    ds = t / "ds"
    ds.mkdir()
    gt = Path(shutil.copy(BAGS / "raw_short.gt.json", ds / "raw_short.gt.json"))
    shutil.copy(BAGS / "raw_short.mcap", ds / "raw_short.mcap")
    afile = old_file(t / "afile")
    return [("--out the dataset folder", [str(gt), "--out", str(ds), "--serial"], [ds]),
            ("--out a file", [str(gt), "--out", str(afile), "--serial"], [afile, ds])]


def generate_bag_cases(t: Path) -> list[Case]:
    src = t / "M0101_gt_whole.txt"
    src.write_text("1,1,10,20,30,15,1,1,1\n")
    (t / "link.mcap").symlink_to(src)
    old = old_file(t / "g.mcap")
    base = ["--frames", "2", "--size", "64x48"]
    return [("--out a symlink to the --uavdt input", ["--uavdt", str(src), "--out", str(t / "link.mcap")], [src]),
            ("--force onto a folder of the user's", [*base, "--format", "rosbag2", "--force", "--out",
                                                     str(user_folder(t))], [t / "d"]),
            ("an existing bag without --force", [*base, "--out", str(old)], [old]),
            ("--jpeg-quality 500", [*base, "--force", "--compressed", "jpeg", "--jpeg-quality", "500",
                                    "--out", str(old)], [old])]


def view_cases(t: Path) -> list[Case]:
    old = old_file(t / "layout.json")
    return [("-o a folder of the user's", ["layout", "-o", str(user_folder(t))], [t / "d"]),
            ("a bad namespace", ["layout", "-n", "1bad", "-o", str(old)], [old])]


def record_cases(t: Path) -> list[Case]:
    old = old_file(t / "rec.mcap")
    return [("an existing output", ["-o", str(old), "/camera/image_raw"], [old]),
            ("--overwrite onto a folder of the user's", ["-o", str(user_folder(t)), "--format", "rosbag2",
                                                         "--overwrite", "/camera/image_raw"], [t / "d"])]


def demo_cases(t: Path) -> list[Case]:
    d = t / "x"
    d.mkdir()
    bag = write_bag(d / "b.mcap", n=6)
    afile = old_file(t / "afile")
    return [("--out holds the bag", ["--bag", str(bag), "--out", str(d)], [d]),
            ("--out a file", ["--bag", str(bag), "--out", str(afile)], [afile])]


IN_A_PROCESS = {"aerotrack-record"}
WRITERS: dict[str, Callable[[Path], list[Case]]] = {
    "aerotrack-replay": replay_cases, "aerotrack-eval": eval_cases, "aerotrack-build-dataset": build_dataset_cases,
    "aerotrack-batch": batch_cases, "aerotrack-benchmark": benchmark_cases,
    "aerotrack-generate-bag": generate_bag_cases, "aerotrack-view": view_cases, "aerotrack-record": record_cases,
    "aerotrack-demo": demo_cases,
}


@pytest.mark.parametrize("script", sorted(WRITERS))
def test_outputs_never_lose_data(script: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    mod, _, func = SCRIPTS[script].partition(":")
    main = getattr(importlib.import_module(mod), func)
    for what, argv, keep in WRITERS[script](tmp_path):
        before = [digest(p) for p in keep]
        listing = sorted(str(p) for p in tmp_path.rglob("*"))
        if script in IN_A_PROCESS:  # one that ran on would record until stopped: a timeout, not a hang
            r = _run(script, argv)
            code, err = r.returncode, r.stderr
        else:
            code = main(argv)
            err = capsys.readouterr().err
        assert code != 0, f"{script}: {what}: accepted"
        assert "Traceback" not in err, f"{script}: {what}: {err}"
        assert [digest(p) for p in keep] == before, f"{script}: {what}: an input or an earlier output changed"
        left = sorted(str(p) for p in tmp_path.rglob("*") if str(p) not in listing and ".log" not in p.name
                      and ".done" not in p.name)
        assert not [p for p in left if "aerotrack-tmp" in p], f"{script}: {what}: temporaries left: {left}"
