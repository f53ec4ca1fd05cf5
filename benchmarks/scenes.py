"""The scenes the quality benchmarks share (bench_quality, bench_drift, bench_association, quality_prototypes):
the bundled bags, UAVDT renders and generated presets, rendered with the CLI users run and cached; and the
benchmarks' one check of their ``-p`` / ``--variant`` arguments (:func:`check_params`).

A render is cached in a work folder under a name holding a hash of its arguments (and, for
``uavdt_bag`` / ``mech_bag``, of the renderer's code): a cached bag is reused while both are unchanged.
Only complete files land in the cache (an interrupted render caches nothing).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from aerotrack_ros.bag.names import gt_beside

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = os.environ.get("UAVDT_GT_DIR", "data/uavdt")  # UAVDT M####_gt_whole.txt files (not shipped)
DEFAULT_SCENES = ("M0101:0", "M0206:300", "M0401:0")
BUNDLED = ("light_pan.mcap", "occlusion", "dense.mcap")
RENDERER = ("uavdt.py", "generator.py", "world.py", "objects.py", "paths.py", "config.py", "export.py", "gt.py",
            "detections.py")  # a cached bag is reused while these are unchanged
JPEG = ["--compressed", "jpeg", "--jpeg-quality", "75"]


def fail(message: str) -> None:
    """A benchmark's bad argument: one line on stderr, exit 2 (the CLIs' rule), before any scene runs."""
    print(message, file=sys.stderr)
    raise SystemExit(2)


def check_params(params: list[str], flag: str = "-p") -> None:
    """A benchmark's ``NAME:=VALUE`` overrides checked as the CLIs check them (name, value, range) up front,
    so a bad one is :func:`fail`'s one line, never a traceback from a worker or a failed run later."""
    from aerotrack_ros.params import parse_overrides, resolve

    try:
        resolve(parse_overrides(params))
    except ValueError as exc:
        fail(f"{flag}: {exc}")


def renderer_code() -> bytes:
    """The renderer's source (part of a cache key)."""
    return b"".join((ROOT / "aerotrack_ros" / "sim" / f).read_bytes() for f in RENDERER)


def render_bag(bag: Path, args: list[str]) -> tuple[Path, Path]:
    """``aerotrack-generate-bag ARGS --out BAG`` unless BAG and its GT are there; returns (bag, GT)."""
    gt = gt_beside(bag)
    if not (bag.is_file() and gt.is_file()):
        with tempfile.TemporaryDirectory(dir=bag.parent) as d:  # complete files only
            tmp = Path(d) / bag.name
            subprocess.run([sys.executable, "-m", "aerotrack_ros.sim.cli", *args, "--out", str(tmp)], check=True,
                           cwd=ROOT, capture_output=True, text=True)
            gt_beside(tmp).replace(gt)
            tmp.replace(bag)
    return bag, gt


def uavdt_bag(data: Path, scene: str, frames: int, seed: int, workdir: Path) -> tuple[Path, Path]:
    """Render one UAVDT scene (``SEQ:START``) with the CLI users run, unless the cache already has it."""
    seq, _, start = scene.partition(":")
    src = data / f"{seq}_gt_whole.txt"
    args = ["--uavdt", str(src), "--frames", str(frames), "--start-frame", start or "0", "--seed", str(seed), *JPEG]
    key = hashlib.sha1(json.dumps(args).encode() + src.read_bytes() + renderer_code()).hexdigest()[:10]
    return render_bag(workdir / f"{seq}_{start or 0}_{frames}_{key}.mcap", args)


def mech_bag(preset: str, frames: int, seed: int, workdir: Path) -> tuple[Path, Path]:
    """Render a generator preset (e.g. a ``mech_*`` failure mechanism), unless the cache already has it."""
    args = ["--preset", preset, "--seed", str(seed), "--frames", str(frames), *JPEG]
    key = hashlib.sha1(json.dumps(args).encode() + renderer_code()).hexdigest()[:10]
    return render_bag(workdir / f"{preset}_{frames}_{seed}_{key}.mcap", args)


def scene_bag(group: str, source: tuple | str, workdir: Path) -> tuple[Path, Path]:
    """(bag, ground truth) of one scene of a benchmark's sets: ``mech`` (source = mech_bag's arguments),
    ``uavdt`` (uavdt_bag's arguments) or a bag file with its ground truth beside it."""
    if group == "mech":
        return mech_bag(*source, workdir)
    if group == "uavdt":
        return uavdt_bag(*source, workdir)
    bag = Path(source)
    return bag, gt_beside(bag)
