"""aerotrack-benchmark's Table 1 in one command: each category's preset row per run, the paper beside ours."""

from __future__ import annotations

from pathlib import Path

from aerotrack_ros.batch.benchmark import _gt_paths, _parser, paper_beside_ours, plan
from aerotrack_ros.eval.dataset import load_dataset
from aerotrack_ros.eval.paper_tables import TABLE1, TABLE3, paper_row

BAGS = Path(__file__).resolve().parents[1] / "bags"


def _jobs(tmp_path: Path, *extra: str) -> dict[str, tuple[str, ...]]:
    args = _parser().parse_args([str(BAGS / "raw_short.gt.json"), "--out", str(tmp_path), *extra])
    ds = load_dataset(_gt_paths(args.dataset), None)
    return {job.name.partition("__")[2] or job.name: job.replay_args for job, _, _ in plan(ds, args, tmp_path)}


def test_each_category_run_takes_its_own_preset_row(tmp_path: Path) -> None:
    jobs = _jobs(tmp_path)
    assert jobs and all(f"recognizer.preset:={cat}" in args for cat, args in jobs.items())
    assert not any("recognizer.preset:=" in " ".join(a) for a in _jobs(tmp_path, "--no-category-presets").values())
    fixed = _jobs(tmp_path, "-p", "recognizer.preset:=bus")  # an explicit preset applies to every run instead
    assert all(list(args).count("recognizer.preset:=bus") == 1 and " ".join(args).count("preset") == 1
               for args in fixed.values())
    assert not any("recognizer.preset" in " ".join(a) for a in _jobs(tmp_path, "--protocol", "joint").values())


def test_paper_numbers_printed_beside_ours() -> None:
    assert TABLE1["YOLO-World + SAM3"]["HOTA"] == 55.82 and TABLE3["SAM3 + SAM3"] == (22.72, 54.43)
    assert paper_row("detections", "flow") is None
    metrics = {"per_category": {"car": {"HOTA": 50.0}, "bus": {"HOTA": None}},
               "overall": {"HOTA": 48.0, "DetA": 40.0, "AssA": 60.0, "mAP": 20.0, "MaskJ": 55.0}}
    text = paper_beside_ours(metrics, "grounding_dino", "sam3_video")
    lines = text.splitlines()
    assert "Grounding DINO + SAM3" in lines[0] and lines[2].split() == ["car", "HOTA", "65.69", "50.00"]
    assert ["overall", "HOTA", "55.39", "48.00"] in [x.split() for x in lines] and "bus" not in text
    assert paper_beside_ours(metrics, "detections", "flow") == ""
