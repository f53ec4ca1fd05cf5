"""Results of many replay runs → one YouTube-VIS results list against a dataset's GT → metrics + Table 1.

Replay writes ``video_id`` 1 and ``category_id`` = position of the phrase in its query. Each run
here says which dataset video it replayed; its tracks get that video id and the dataset category
whose name is the track's phrase (``label``, case-insensitive), or the run's single category.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

from aerotrack_ros.eval import evaluate
from aerotrack_ros.eval.dataset import truncate
from aerotrack_ros.eval.io import load_json
from aerotrack_ros.eval.report import format_table
from aerotrack_ros.eval.table import table1, write
from aerotrack_ros.outputs import write_text

LOG = logging.getLogger(__name__)


@dataclass
class RunOutput:
    """One replay's YouTube-VIS results file and what it replayed."""

    results: Path
    video_id: int  # id in the dataset GT
    category_id: int | None = None  # single-category run: every track is this category


def merge_results(runs: list[RunOutput], gt: dict) -> tuple[list[dict], int]:
    """All tracks with dataset ids; returns (results, tracks dropped for a phrase not in the GT)."""
    cat_ids = {c["name"].strip().lower(): c["id"] for c in gt["categories"]}
    lengths = {v["id"]: v["length"] for v in gt["videos"]}
    merged: list[dict] = []
    dropped = 0
    for run in runs:
        tracks = load_json(run.results, "results")
        if not isinstance(tracks, list):
            raise ValueError(f"results {run.results}: expected a JSON list")
        for i, tr in enumerate(tracks):
            if not isinstance(tr, dict) or "segmentations" not in tr:
                raise ValueError(f"results {run.results}: [{i}] is not a YouTube-VIS track")
            label = str(tr.get("label", "")).strip().lower()
            if run.category_id is not None:
                cid = run.category_id
                if label and cat_ids.get(label) not in (None, cid):
                    raise ValueError(f"results {run.results}: [{i}] has phrase {label!r}, the run queried "
                                     f"category {cid} only")
            elif label in cat_ids:
                cid = cat_ids[label]
            else:
                dropped += 1
                continue
            n = len(tr["segmentations"])
            if n != lengths[run.video_id]:
                raise ValueError(f"results {run.results}: {n} frames, but GT video {run.video_id} has "
                                 f"{lengths[run.video_id]} (use the same --max-frames / the bag of that video)")
            merged.append({**tr, "video_id": run.video_id, "category_id": cid})
    return merged, dropped


def restrict_to_gt_videos(results: list[dict], gt: dict) -> list[dict]:
    """Keep tracks of a category only in the videos whose GT has a non-crowd track of it (the paper's scoring)."""
    have = {(a["video_id"], a["category_id"]) for a in gt["annotations"] if not a.get("iscrowd", 0)}
    return [r for r in results if (r["video_id"], r["category_id"]) in have]


def evaluate_runs(runs: list[RunOutput], gt: dict, out_dir: str | Path, model: str, *,
                  max_frames: int = 0, restrict: bool = False, info: dict | None = None) -> dict:
    """Merge, evaluate and write OUT/{gt,results,METRICS}.json and OUT/table.{md,json,png}; returns METRICS."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gt_used = truncate(gt, max_frames) if max_frames else gt
    results, dropped = merge_results(runs, gt_used)
    if dropped:
        LOG.warning("%d tracks have a phrase that is no GT category; not scored", dropped)
    if restrict:
        results = restrict_to_gt_videos(results, gt_used)
    metrics = evaluate(gt_used, results)
    write_text(out / "gt.json", json.dumps(gt_used))  # each whole or not at all (aerotrack_ros.outputs)
    write_text(out / "results.json", json.dumps(results))
    write_text(out / "METRICS.json", json.dumps(metrics, indent=2))
    write_text(out / "metrics.txt", format_table(metrics) + "\n")
    extra = dict(info or {})
    extra["videos"] = len(gt_used["videos"])
    extra["runs"] = len(runs)
    write(table1(metrics, model, **extra), out / "table")
    return metrics
