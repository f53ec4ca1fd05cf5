"""``aerotrack-benchmark DATASET... --out DIR``: the paper's evaluation protocol over a YouTube-VIS dataset.

DATASET: YouTube-VIS GT JSON file(s) (several are merged) whose videos' frames are bags or image
folders (see ``aerotrack_ros.eval.dataset``), or a bag with ``NAME.gt.json`` beside it.

``--protocol per-category`` (the paper's ``evaluate.py``): per video, every category with a
non-crowd GT track in it is replayed on its own with that single phrase as the query, and scored on
the videos that contain it. ``--protocol joint``: one replay per video with all dataset categories
in one query (what the streaming node does), scored on every video. The replays run through
``aerotrack_ros.batch`` (Ray, resumable); results are merged with the dataset's video and category
ids, evaluated, and written as METRICS.json and a Table 1 row (Markdown, JSON, PNG).

Per-category protocol: each category's run applies that category's own row of the paper's settings
(``recognizer.preset:=CATEGORY``: N, max detections, the back-ends' thresholds), so the paper's Table 1
row is one command; ``--no-category-presets`` (or an explicit ``-p recognizer.preset:=...``) turns it
off. The paper's reported numbers (``aerotrack_ros.eval.paper_tables``) are printed beside ours for the
matching back-end pair.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import re
import shutil
import sys
from pathlib import Path

from aerotrack_ros.backends.presets import CATEGORY_PRESETS
from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.batch.dispatch import NOT_RUN, BatchError, run_jobs
from aerotrack_ros.batch.jobs import JobResult, ReplayJob, completed, input_key
from aerotrack_ros.batch.options import (
    add_run_arguments,
    batch_options,
    check_run_arguments,
    params_key,
    prepare_out_folder,
    replay_args,
)
from aerotrack_ros.eval.dataset import Dataset, DatasetVideo, is_bag, load_dataset
from aerotrack_ros.eval.frames_bag import images_to_bag
from aerotrack_ros.eval.paper_tables import paper_row
from aerotrack_ros.eval.runs import RunOutput, evaluate_runs
from aerotrack_ros.eval.table import to_markdown

LOG = logging.getLogger("aerotrack_ros.benchmark")
PROTOCOLS = ("per-category", "joint")


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"


def _gt_paths(items: list[str]) -> list[Path]:
    out = []
    for item in items:
        p = Path(item)
        if is_bag(p):
            gt = gt_beside(p)
            if not gt.is_file():
                raise ValueError(f"{p} is a bag but {gt} does not exist (give the GT JSON)")
            out.append(gt)
        elif p.is_file():
            out.append(p)
        else:
            raise ValueError(f"dataset {p}: no such GT JSON file or bag")
    return out


def _video_key(v: DatasetVideo, pkey: str) -> str:
    assert v.frames is not None
    if v.frames.kind == "bag":
        k = input_key(v.frames.path)
    else:
        h = hashlib.sha256()
        for p in v.frames.images:
            h.update(f"{p}\0{input_key(p)}\n".encode())
        k = "images:" + h.hexdigest()[:32]
    return f"{k}|params:{pkey}"


def plan(ds: Dataset, args: argparse.Namespace, out: Path) -> list[tuple[ReplayJob, RunOutput, DatasetVideo]]:
    """The replays of the protocol: (job, how to read its results, video)."""
    names = {cid: name for cid, name in ds.categories}
    for name in names.values():
        if "," in name:
            raise ValueError(f"category name {name!r} contains a comma, which separates query phrases")
    pkey = params_key(args)
    runs_dir = out / "runs"
    frames_dir = out / "frames"
    plans = []
    for v in ds.videos:
        assert v.frames is not None
        bag = v.frames.path if v.frames.kind == "bag" else frames_dir / f"{slug(v.name)}.mcap"
        key = _video_key(v, pkey)
        if args.protocol == "joint":
            query = ", ".join(names[c] for c in sorted(names))
            groups: list[tuple[str, str, int | None]] = [(slug(v.name), query, None)]
        else:
            groups = [(f"{slug(v.name)}__{slug(names[c])}", names[c], c) for c in ds.video_categories(v.id)]
        for name, query, cid in groups:
            extra = [f"query:={json.dumps(query)}"]  # an explicit query beats one recorded in the bag
            if cid is not None and category_presets(args) and query.lower() in CATEGORY_PRESETS:
                extra.append(f"recognizer.preset:={query.lower()}")  # the category's own row of the paper
            job = ReplayJob(name, str(Path(bag).resolve()), str(runs_dir.resolve()), replay_args(args, extra), key)
            plans.append((job, RunOutput(job.json, v.id, cid), v))
    return plans


def category_presets(args: argparse.Namespace) -> bool:
    """Whether per-category runs take their category's preset row (not with an explicit preset)."""
    explicit = any(p.partition(":=")[0].strip() == "recognizer.preset" for p in args.params)
    return not getattr(args, "no_category_presets", False) and not explicit


def paper_beside_ours(metrics: dict, recognizer: str, segmenter: str) -> str:
    """Lines comparing our per-category and overall HOTA (and overall DetA, AssA, mAP, Mask J) with the
    paper's Table 1 row of the same back-end pair; '' when the pair has no row."""
    row = paper_row(recognizer, segmenter)
    if row is None:
        return ""
    name, paper = row
    lines = [f"paper (Table 1, {name}) beside ours:", f"{'':<16}{'paper':>8}{'ours':>8}"]
    for cat, ours in metrics["per_category"].items():
        if cat in paper and ours.get("HOTA") is not None:
            lines.append(f"{cat + ' HOTA':<16}{paper[cat]:>8.2f}{ours['HOTA']:>8.2f}")
    for key in ("HOTA", "DetA", "AssA", "mAP", "MaskJ"):
        if metrics["overall"].get(key) is not None:
            lines.append(f"{'overall ' + key:<16}{paper[key]:>8.2f}{metrics['overall'][key]:>8.2f}")
    return "\n".join(lines)


def _prepare_frames(plans: list, args: argparse.Namespace, topic: str) -> list[Path]:
    """Image folders of videos with replays still to do → temporary bags; returns the bags written."""
    written: list[Path] = []
    videos = {v.id: v for _, _, v in plans if v.frames is not None and v.frames.kind == "images"}
    for vid, v in videos.items():
        jobs = [j for j, _, w in plans if w.id == vid]
        if not args.force and all(completed(j) is not None for j in jobs):
            continue
        bag = Path(jobs[0].bag)
        bag.parent.mkdir(parents=True, exist_ok=True)
        images = v.frames.images[: args.max_frames] if args.max_frames else v.frames.images
        images_to_bag(images, bag, topic, args.fps, (v.width, v.height))
        written.append(bag)
    return written


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="aerotrack-benchmark", description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", nargs="+", help="YouTube-VIS GT JSON(s), or bag(s) with NAME.gt.json beside")
    ap.add_argument("--out", required=True, help="output folder (runs/, METRICS.json, table.md/.json/.png)")
    ap.add_argument("--frames", help="folder holding the videos' bags or image folders (default: each GT's folder)")
    ap.add_argument("--protocol", choices=PROTOCOLS, default="per-category",
                    help="per-category: one single-phrase run per (video, category), as the paper; "
                         "joint: one run per video with every category in the query")
    ap.add_argument("--score-gt-videos-only", action="store_true",
                    help="joint: score a category only on the videos whose GT has it (per-category always does)")
    ap.add_argument("--name", help="model name in the table (default: RECOGNIZER + SEGMENTER back-ends)")
    ap.add_argument("--fps", type=float, default=30.0, help="frame rate given to image folders (stamps)")
    ap.add_argument("--keep-frames", action="store_true", help="keep the bags made from image folders")
    ap.add_argument("--no-category-presets", action="store_true",
                    help="per-category: do not apply each category's recognizer.preset row (the paper does)")
    add_run_arguments(ap)
    return ap


def _report_failures(failed: list[JobResult]) -> None:
    for r in failed:
        print(f"FAILED {r.name}: {r.reason} (replay exit code {r.exit_code})", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = _parser().parse_args(argv)
    out = Path(args.out)
    try:
        settings = check_run_arguments(args)
        if any(p.partition(":=")[0].strip() in ("query", "query_topic") for p in args.params):
            raise ValueError("the benchmark sets the query of every run itself (see --protocol); drop -p query")
        if args.fps <= 0:
            raise ValueError(f"--fps must be positive, got {args.fps}")
        gt_paths = _gt_paths(args.dataset)
        ds = load_dataset(gt_paths, args.frames)
        frames = [p for v in ds.videos if v.frames for p in ([v.frames.path] if v.frames.kind == "bag"
                                                               else v.frames.images)]
        prepare_out_folder([*gt_paths, *frames, *(p for p in (args.params_file,) if p)], out)
        images = [v for v in ds.videos if v.frames and v.frames.kind == "images"]
        if images and settings.recognizer_backend == "detections":
            raise ValueError(f"video {images[0].name!r} is an image folder, which has no /detections for the "
                             "default recognizer.backend 'detections': pass a model recognizer, e.g. "
                             "-p recognizer.backend:=grounding_dino -p recognizer.model:=PATH")
        plans = plan(ds, args, out)
        if not plans:
            raise ValueError("the dataset has no non-crowd GT track: nothing to benchmark")
        # a relative image_topic resolves in the root namespace here, where a bag's topics live
        made = _prepare_frames(plans, args, "/" + str(settings.node["image_topic"]).lstrip("/"))
    except (ValueError, OSError) as exc:
        print(f"aerotrack-benchmark: error: {exc}", file=sys.stderr)
        return 2
    model = args.name or f"{settings.recognizer_backend} + {settings.segmenter_backend}"
    print(f"{len(ds.videos)} videos, {len(ds.categories)} categories, protocol {args.protocol}: "
          f"{len(plans)} replays -> {out / 'runs'}")
    try:
        results = run_jobs([p[0] for p in plans], batch_options(args))
    except BatchError as exc:
        print(f"aerotrack-benchmark: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if not args.keep_frames:
            for bag in made:
                bag.unlink(missing_ok=True)
            if (out / "frames").is_dir() and not any((out / "frames").iterdir()):
                shutil.rmtree(out / "frames", ignore_errors=True)
    failed = [r for r in results if not r.ok and r.exit_code != NOT_RUN]
    not_run = sum(r.exit_code == NOT_RUN for r in results)
    skipped = sum(r.skipped for r in results)
    print(f"replays: {len(results) - skipped - len(failed) - not_run} run, {skipped} complete from before, "
          f"{len(failed)} failed" + (f", {not_run} not run" if not_run else ""))
    if results.stopped:
        _report_failures(failed)
        print(f"aerotrack-benchmark: error: the benchmark stopped: {results.stopped}; not evaluated "
              "(run the same command again: complete replays are kept)", file=sys.stderr)
        return results.stop_exit
    if failed:
        _report_failures(failed)
        print(f"aerotrack-benchmark: error: {len(failed)} of {len(results)} replays failed; not evaluated "
              "(fix them and run the same command again: complete replays are kept)", file=sys.stderr)
        return 1
    restrict = args.protocol == "per-category" or args.score_gt_videos_only
    try:
        evaluate_runs([p[1] for p in plans], ds.gt, out, model, max_frames=args.max_frames,
                                restrict=restrict,
                                info={"dataset": ", ".join(args.dataset), "protocol": args.protocol})
    except (ValueError, OSError) as exc:
        print(f"aerotrack-benchmark: error: {exc}", file=sys.stderr)
        return 1
    print(to_markdown(json.loads((out / "table.json").read_text(encoding="utf-8"))))
    beside = paper_beside_ours(json.loads((out / "METRICS.json").read_text(encoding="utf-8")),
                               settings.recognizer_backend, settings.segmenter_backend)
    if beside:
        print(beside)
    print(f"wrote {out / 'METRICS.json'}, {out / 'table.md'}, {out / 'table.json'}, {out / 'table.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
