"""Every benchmark that takes parameter overrides (``-p NAME:=VALUE``, ``--variant NAME=P:=V``, ``--variants``)
checks them before any scene runs: a bad one is one line on stderr and exit 2, as in the CLIs, never a
traceback from a worker or a run that fails later. The benchmarks are found by scanning benchmarks/, so a
new one cannot slip past."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FLAG = re.compile(r'add_argument\("(-p|--variant|--variants)"')
BAD = {"-p": ["-p", "segmenter.nope:=1"], "--variant": ["--variant", "x=segmenter.nope:=1"],
       "--variants": ["--variants", "nope"]}


def _benchmarks() -> list[tuple[str, str]]:
    out = []
    for f in sorted((ROOT / "benchmarks").glob("*.py")):
        flags = FLAG.findall(f.read_text(encoding="utf-8"))
        out += [(f.name, flag) for flag in dict.fromkeys(flags)]
    return out


def test_the_scan_finds_the_benchmarks_with_overrides() -> None:
    found = {name for name, _ in _benchmarks()}
    assert {"bench_drift.py", "bench_keyframe.py", "bench_quality.py", "bench_pipeline.py",
            "bench_association.py", "quality_prototypes.py", "bench_live.py", "bench_replay_memory.py"} <= found


@pytest.mark.parametrize(("script", "flag"), _benchmarks())
def test_a_bad_override_is_one_line_and_exit_2(script: str, flag: str, tmp_path: Path) -> None:
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *BAD[flag]], capture_output=True,
                         text=True, timeout=120, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)},
                         check=False)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "Traceback" not in run.stderr, run.stderr[-1500:]
    assert "nope" in lines[0] and run.stdout == ""
