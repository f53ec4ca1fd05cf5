"""The drift study (benchmarks/bench_drift.py) runs as a user runs it, on one small generated scene: its JSON
has the per-age curves of ours and of the rigid bounds, and its plot is written (bad arguments: test_bench_args.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_drift_study_runs_and_reports_the_rigid_bound(tmp_path: Path) -> None:
    out = tmp_path / "drift"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_drift.py"), "--sets", "mech",
                          "--mechanisms", "mech_stopgo", "--frames", "30", "--jobs", "1", "--workdir",
                          str(tmp_path / "work"), "--out", str(out)], capture_output=True, text=True, env=env,
                         timeout=600, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    s = json.loads(out.with_suffix(".json").read_text())["summary"]["defaults"]["mech_stopgo"]
    by = s["by_age"]
    assert s["pairs_at_keyframe"] > 5
    # the GT keyframe mask matches itself at the keyframe; later it can only lose (shape, sub-pixel motion)
    assert by["rigid_gt"][0] == 1.0 and all(v is None or 0.0 <= v <= 1.0 for v in by["rigid_gt"])
    assert by["rigid_ours"][0] == by["iou"][0] == s["keyframe_iou"] and 0.3 < s["keyframe_iou"] < 1.0
    assert s["last_age"] >= 20 and 0.0 < s["last_over_keyframe"] <= 1.2 and 0.0 <= s["ghost_share"] <= 1.0
    assert out.with_suffix(".png").stat().st_size > 10_000
