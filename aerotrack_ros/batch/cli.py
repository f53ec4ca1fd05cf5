"""``aerotrack-batch BAG... --out DIR``: replay many bags on Ray, one task (and engine) per bag.

BAG: a bare .mcap file or rosbag2 directory, a glob (quoted: ``'bags/*.mcap'``), a folder of bags,
or a list file (``@bags.txt`` or ``bags.txt``: one bag per line, ``#`` comments, paths relative to
the list file). Each bag gives ``DIR/NAME.mcap`` and ``DIR/NAME.json`` exactly as
``aerotrack-replay BAG --output DIR/NAME.mcap --ytvis DIR/NAME.json`` with the same parameters,
``DIR/NAME.log`` (the replay's output) and ``DIR/NAME.done`` (manifest, written last). Bags with
complete outputs are skipped on the next run; a failing bag is reported and the others go on; the
exit code is 1 when any bag failed. With ground truth (``--gt`` or ``NAME.gt.json`` beside each bag)
the results are merged and evaluated into ``DIR/eval/`` (METRICS.json, table.md/.json/.png).
"""

from __future__ import annotations

import argparse
import glob
import json
import logging
import sys
from pathlib import Path

from aerotrack_ros.bag.names import bag_stem, gt_beside
from aerotrack_ros.batch.dispatch import NOT_RUN, BatchError, run_jobs
from aerotrack_ros.batch.jobs import JobResult, ReplayJob, input_key
from aerotrack_ros.batch.options import (
    add_run_arguments,
    batch_options,
    check_run_arguments,
    params_key,
    prepare_out_folder,
    replay_args,
)
from aerotrack_ros.batch.task import EXIT_DISK_FULL
from aerotrack_ros.eval.dataset import is_bag, load_dataset, subset
from aerotrack_ros.eval.runs import RunOutput, evaluate_runs
from aerotrack_ros.eval.table import to_markdown

LOG = logging.getLogger("aerotrack_ros.batch")


def _from_list(path: Path) -> list[Path]:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"list file {path}: cannot read ({exc})") from None
    out = []
    for ln in lines:
        ln = ln.split("#", 1)[0].strip()
        if ln:
            p = Path(ln).expanduser()
            out.extend(expand([str(p if p.is_absolute() else path.parent / p)]))
    return out


def expand(items: list[str]) -> list[Path]:
    """Paths, globs, folders of bags and list files → bag paths (in the order given, duplicates once)."""
    bags: list[Path] = []
    for item in items:
        if item.startswith("@"):
            bags.extend(_from_list(Path(item[1:])))
            continue
        p = Path(item)
        if is_bag(p):
            bags.append(p)
        elif p.is_file() and p.suffix == ".txt":
            bags.extend(_from_list(p))
        elif p.is_dir():
            inside = sorted(q for q in p.iterdir() if is_bag(q))
            if not inside:
                raise ValueError(f"{p}: a folder with no bag (.mcap files or rosbag2 folders) in it")
            bags.extend(inside)
        elif glob.has_magic(item):
            found = [q for q in sorted(Path(g) for g in glob.glob(item)) if is_bag(q)]
            if not found:
                raise ValueError(f"{item}: the pattern matches no bag")
            bags.extend(found)
        elif p.exists():
            raise ValueError(f"{p}: not a bag (a .mcap file or a rosbag2 folder with metadata.yaml) nor a list file")
        else:
            raise ValueError(f"{p}: no such bag")
    unique: list[Path] = []
    for b in bags:
        if b.resolve() not in {u.resolve() for u in unique}:
            unique.append(b)
    return unique


def _check_names(bags: list[Path]) -> None:
    seen: dict[str, Path] = {}
    for b in bags:
        n = bag_stem(b)
        if n in seen:
            raise ValueError(f"bags {seen[n]} and {b} would both write {n}.mcap: rename one")
        seen[n] = b


def _evaluate(args: argparse.Namespace, jobs: list[ReplayJob], bags: list[Path], out: Path) -> int:
    """Merge + evaluate when GT is given or beside every successful bag; 0 when done or not applicable."""
    if args.gt:
        ds = load_dataset([args.gt], need_frames=False)
        by_name = {v.name: v.id for v in ds.videos}
        runs = []
        for job, bag in zip(jobs, bags):
            vid = by_name.get(bag_stem(bag))
            if vid is None and len(ds.videos) == 1 and len(bags) == 1:
                vid = ds.videos[0].id
            if vid is None:
                raise ValueError(f"--gt {args.gt}: no video named {bag_stem(bag)!r} for bag {bag} "
                                 f"(videos: {', '.join(sorted(by_name))})")
            runs.append(RunOutput(job.json, vid))
    else:
        with_gt = [(job, bag) for job, bag in zip(jobs, bags) if gt_beside(bag).is_file()]
        if not with_gt:
            return 0
        if len(with_gt) < len(jobs):
            missing = [bag_stem(b) for j, b in zip(jobs, bags) if not gt_beside(b).is_file()]
            print(f"note: no NAME.gt.json beside {', '.join(missing)}: evaluating the other bags only")
        ds = load_dataset([gt_beside(b) for _, b in with_gt], need_frames=False)
        by_source: dict[Path, list[int]] = {}
        for v in ds.videos:
            by_source.setdefault(v.source, []).append(v.id)
        runs = []
        for job, bag in with_gt:
            ids = by_source[gt_beside(bag)]
            if len(ids) != 1:
                raise ValueError(f"{gt_beside(bag)} has {len(ids)} videos; a bag is one video (use --gt)")
            runs.append(RunOutput(job.json, ids[0]))
    gt = subset(ds.gt, {r.video_id for r in runs})  # GT videos whose bag was not given are not scored
    settings = check_run_arguments(args)
    model = args.name or f"{settings.recognizer_backend} + {settings.segmenter_backend}"
    evaluate_runs(runs, gt, out / "eval", model, max_frames=args.max_frames,
                  info={"dataset": args.gt or "NAME.gt.json beside each bag", "protocol": "as replayed"})
    print(to_markdown(json.loads((out / "eval" / "table.json").read_text(encoding="utf-8"))))
    print(f"wrote {out / 'eval'}/METRICS.json, table.md, table.json, table.png")
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="aerotrack-batch", description=__doc__.split("\n\n")[0])
    ap.add_argument("bags", nargs="+", metavar="BAG", help="bags, globs, folders of bags, or @list files")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--gt", help="YouTube-VIS GT of the bags (videos named like the bags); "
                                 "default: NAME.gt.json beside each bag, when present")
    ap.add_argument("--name", help="model name in the evaluation table")
    add_run_arguments(ap)
    return ap


def _summary(results: list[JobResult]) -> int:
    not_run = [r for r in results if r.exit_code == NOT_RUN]
    failed = [r for r in results if not r.ok and r.exit_code != NOT_RUN]
    skipped = sum(r.skipped for r in results)
    print(f"{len(results)} bags: {len(results) - skipped - len(failed) - len(not_run)} replayed, {skipped} complete "
          f"from before (skipped), {len(failed)} failed" + (f", {len(not_run)} not run" if not_run else ""))
    for r in failed:
        print(f"FAILED {r.name}: {r.reason} (replay exit code {r.exit_code}; log {r.name}.log)", file=sys.stderr)
    return len(failed) + len(not_run)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = _parser().parse_args(argv)
    out = Path(args.out)
    try:
        check_run_arguments(args)
        bags = expand(args.bags)
        _check_names(bags)
        inputs = [*bags, *(gt_beside(b) for b in bags if gt_beside(b).exists()),
                  *(p for p in (args.gt, args.params_file) if p)]
        prepare_out_folder(inputs, out)
        pkey = params_key(args)
        tail = replay_args(args)
        jobs = [ReplayJob(bag_stem(b), str(b.resolve()), str(out.resolve()), tail, f"{input_key(b)}|params:{pkey}")
                for b in bags]
    except (ValueError, OSError) as exc:
        print(f"aerotrack-batch: error: {exc}", file=sys.stderr)
        return 2
    try:
        results = run_jobs(jobs, batch_options(args))
    except BatchError as exc:
        print(f"aerotrack-batch: error: {exc}", file=sys.stderr)
        return 2
    n_failed = _summary(results)
    if results.stopped:
        print(f"aerotrack-batch: error: the batch stopped: {results.stopped}"
              + "".join(f"; {r.name}: {r.reason}" for r in results if r.exit_code == EXIT_DISK_FULL)
              + " (run the same command again: complete bags are kept)", file=sys.stderr)
        return results.stop_exit
    if n_failed:
        if args.gt or any(gt_beside(b).is_file() for b in bags):
            print("not evaluated: fix the failed bags and run the same command again (complete bags are kept)")
        return 1
    try:
        _evaluate(args, jobs, bags, out)
    except (ValueError, OSError) as exc:
        print(f"aerotrack-batch: error: evaluation: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
