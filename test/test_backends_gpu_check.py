"""scripts/gpu_check.py: the list of runs covers every model back-end; no GPU is reported; a CPU run works."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from aerotrack_ros.backends import RECOGNIZERS, SEGMENTERS

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "gpu_check.py"


def run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=timeout,
                          check=False, cwd=SCRIPT.parents[1])


def test_dry_run_lists_every_backend_in_fp32_and_fp16() -> None:
    proc = run("--dry-run")
    assert proc.returncode == 0, proc.stderr
    runs = json.loads(proc.stdout)["runs"]
    model_recs = set(RECOGNIZERS) - {"detections"}
    model_segs = set(SEGMENTERS) - {"flow"}
    assert {r["recognizer"] for r in runs} == model_recs and {r["segmenter"] for r in runs} == model_segs
    for r in runs:
        p = r["params"]
        assert (p["recognizer.backend"], p["segmenter.backend"]) == (r["recognizer"], r["segmenter"])
        assert p["recognizer.device"] == p["segmenter.device"] == "cuda"
        assert p["recognizer.half"] == p["segmenter.half"] == r["half"]
    assert sorted(r["half"] for r in runs) == [False] * (len(runs) // 2) + [True] * (len(runs) // 2)
    native = [r for r in runs if r["name"].startswith("native_sam3")]
    assert native and all(r["params"]["segmenter.reset_per_segment"] is False for r in native)
    cpu = json.loads(run("--dry-run", "--device", "cpu").stdout)["runs"]
    assert {r["status"] for r in cpu if r["half"]} == {"skipped"}
    assert run("--dry-run", "--only", "nope").returncode == 2
    swept = json.loads(run("--dry-run", "--only", "native_sam3", "-p", "recognizer.budget:=7").stdout)["runs"]
    assert len(swept) == 2 and all(r["params"]["recognizer.budget"] == 7 for r in swept)


def test_no_gpu_is_said_and_exits_cleanly() -> None:
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is present")
    proc = run("--only", "owlv2+sam3/fp32")
    assert proc.returncode == 0 and proc.stdout.startswith("gpu_check: no CUDA GPU here") and not proc.stderr


def test_tiny_cpu_run_through_replay() -> None:
    pytest.importorskip("transformers")
    proc = run("--device", "cpu", "--only", "grounding_dino+sam2/fp32", "yolo_world+sam2/fp32", "--frames", "4",
               "--delta", "2")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout)
    by_name = {r["name"]: r for r in report["runs"]}
    ok = by_name["grounding_dino+sam2/fp32"]
    assert ok["status"] == "ok" and ok["exit_code"] == 0 and ok["fps"] > 0 and ok["tracks"] >= 1
    assert ok["recognizer_errors"] == 0 and ok["peak_gpu_mib"] is None
    yolo = by_name["yolo_world+sam2/fp32"]
    if yolo["status"] != "ok":  # not installable here: a clear one-line reason, not a failure
        assert yolo["status"] == "unavailable" and "yolo_world is unavailable" in yolo["error"]
