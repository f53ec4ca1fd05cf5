"""Mask quality of the CPU ``flow`` segmenter against exact GT, and HOTA of ours vs an ideal segmenter.

Scenes: real UAVDT trajectories rendered by ``aerotrack-generate-bag --uavdt`` (default M0101 from
frame 0, M0206 from frame 300, M0401 from frame 0; 300 frames each; cached in --workdir) and the
bundled bags (light_pan, occlusion, dense); see scenes.py. Per scene (quality_harness.measure):

- ours: ``python -m aerotrack_ros.cli.replay BAG --output O --ytvis R --no-progress`` (the replay's
  default parameters, the query recorded in the bag); the harness repeats the same loop through the
  Python API with the segmenter recorded and checks that its results equal the CLI's byte for byte;
- ideal: GT masks as the Segmenter's output, same prompts, same LIA (build_pipeline(segmenter=...));
- ladder: ideal → gt_masks → rigid_gt → keyframe → no_loss → ours (one error source added per rung:
  false-positive masks, shape changes a rigid mask cannot follow, ours' keyframe masks, drift, early loss);
- mask IoU over segment age, survival, in-segment loss and its reasons, split by object size
  (< 300 px GT visible area at the keyframe / larger); HOTA, DetA, AssA, LocA overall and by size.

Run: .venv/bin/python benchmarks/bench_quality.py [--data UAVDT_GT_DIR] [--frames 300] [--jobs 2]
     [-p segmenter.NAME:=VALUE ...] [--out benchmarks/results/quality]
→ prints JSON, writes OUT.json and OUT.png. Without the UAVDT folder only the bundled bags run.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from quality_harness import LADDER, SMALL_PX, measure, ratio, summarise
from scenes import BUNDLED, DEFAULT_DATA, DEFAULT_SCENES, ROOT, check_params, uavdt_bag

from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.params import parse_overrides

KEYS = ("HOTA", "DetA", "AssA", "LocA")


def cli_replay(bag: Path, params: list[str], workdir: Path) -> tuple[list, float]:
    """The user's command; returns its YouTube-VIS results and wall seconds."""
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        out, res = Path(tmp) / "out.mcap", Path(tmp) / "results.json"
        cmd = [sys.executable, "-m", "aerotrack_ros.cli.replay", str(bag), "--output", str(out), "--ytvis", str(res),
               "--no-progress"] + [a for p in params for a in ("-p", p)]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True, text=True)
        return json.loads(res.read_text()), time.perf_counter() - t0


def one_scene(job: tuple) -> dict:
    name, source, params, cli, workdir = job
    if isinstance(source, tuple):  # (data folder, "SEQ:START", frames, seed): render it first
        bag, gt = uavdt_bag(*source, Path(workdir))
    else:
        bag = Path(source)
        gt = gt_beside(bag)
    r = measure(bag, gt, parse_overrides(params))
    r["name"] = name
    r["bag"] = str(bag.relative_to(ROOT)) if bag.is_relative_to(ROOT) else bag.name  # cached renders: by name
    if cli:
        cli_results, secs = cli_replay(Path(bag), params, Path(workdir))
        r["cli_equals_api"] = cli_results == r["results"]
        r["cli_seconds"] = round(secs, 2)
    del r["results"]
    return r


def pooled(scenes: list[dict]) -> dict:
    """Per-prompt statistics pooled over scenes; metrics as the mean over scenes (and their ratios)."""
    if not scenes:
        return {}
    trs = [t for s in scenes for t in s["traces"]]
    horizon = max(s["horizon"] for s in scenes)
    out: dict = {"scenes": [s["name"] for s in scenes],
                 "segments": {"all": summarise(trs, horizon), "small": summarise([t for t in trs if t.small], horizon),
                              "large": summarise([t for t in trs if not t.small], horizon)},
                 "metrics": {}}
    for rung in LADDER:
        out["metrics"][rung] = {}
        for cls in ("all", "small", "large"):
            vals = {k: [s["metrics"][rung][cls][k] for s in scenes
                        if cls in s["metrics"][rung] and s["metrics"][rung][cls][k] is not None] for k in KEYS}
            out["metrics"][rung][cls] = {k: round(float(np.mean(v)), 3) if v else None for k, v in vals.items()}
    out["ratio_ours_ideal"] = {cls: {k: ratio(out["metrics"]["ours"][cls][k], out["metrics"]["ideal"][cls][k])
                                     for k in KEYS} for cls in ("all", "small", "large")}
    return out


def plot(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [g for g in ("uavdt", "bundled") if report["summary"].get(g)]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    ax = axes[0, 0]
    styles = {"uavdt": "-", "bundled": "--"}
    for g in groups:
        seg = report["summary"][g]["segments"]
        for cls, colour in (("small", "tab:red"), ("large", "tab:blue")):
            by = seg[cls].get("by_age")
            if by:
                y = [np.nan if v is None else v for v in by["iou_alive"]]
                ax.plot(range(len(y)), y, styles[g], color=colour, label=f"{g} {cls} (alive)")
                y = [np.nan if v is None else v for v in by["iou_with_loss"]]
                ax.plot(range(len(y)), y, styles[g], color=colour, alpha=0.35, label=f"{g} {cls} (lost = 0)")
    ax.set_xlabel("segment age (frames since keyframe)")
    ax.set_ylabel("mask IoU vs exact GT")
    ax.set_title(f"ours: mask IoU over the segment (small < {SMALL_PX} px)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for g in groups:
        seg = report["summary"][g]["segments"]
        for cls, colour in (("small", "tab:red"), ("large", "tab:blue")):
            by = seg[cls].get("by_age")
            if by:
                y = [np.nan if v is None else v for v in by["survival"]]
                ax.plot(range(len(y)), y, styles[g], color=colour, label=f"{g} {cls}")
    ax.set_xlabel("segment age (frames since keyframe)")
    ax.set_ylabel("share of GT-visible prompted objects still tracked")
    ax.set_title("ours: in-segment survival")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    scenes = report["scenes"]
    x = np.arange(len(scenes))
    for i, (k, colour) in enumerate(zip(KEYS, ("tab:blue", "tab:orange", "tab:green", "tab:purple"), strict=True)):
        ours = [s["metrics"]["ours"]["all"][k] for s in scenes]
        ideal = [s["metrics"]["ideal"]["all"][k] for s in scenes]
        ax.bar(x + (i - 1.5) * 0.2, ideal, 0.2, color=colour, alpha=0.3)
        ax.bar(x + (i - 1.5) * 0.2, ours, 0.2, color=colour, label=f"{k} (pale: ideal)")
    ax.set_xticks(x, [s["name"] for s in scenes], rotation=20, fontsize=8)
    ax.set_ylabel("%")
    ax.set_title("ours vs ideal segmenter (same prompts, same LIA)")
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    width = 0.8 / max(1, 2 * len(groups))
    j = 0
    for g in groups:
        for cls in ("small", "large"):
            m = report["summary"][g]["metrics"]
            vals = [m[r][cls]["DetA"] if m[r][cls]["DetA"] is not None else np.nan for r in LADDER]
            ax.bar(np.arange(len(LADDER)) + (j - (2 * len(groups) - 1) / 2) * width, vals, width, label=f"{g} {cls}")
            j += 1
    ax.set_xticks(np.arange(len(LADDER)), ["ideal", "+ ours' FP\nmasks", "+ rigid\n(GT keyframe)",
                                           "+ ours'\nkeyframe masks", "+ drift", "+ early loss\n(= ours)"],
                  fontsize=8)
    ax.set_ylabel("DetA (%)")
    ax.set_title("where DetA is lost: one error source added per rung")
    ax.legend(fontsize=7)
    fig.suptitle(f"bench_quality ({report['label']}): flow segmenter, {report['params'] or 'replay defaults'}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA,
                    help="folder with UAVDT M####_gt_whole.txt files (default: $UAVDT_GT_DIR or data/uavdt)")
    ap.add_argument("--scenes", default=",".join(DEFAULT_SCENES), help="UAVDT SEQ:START_FRAME list ('' = none)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--bags", default=",".join(BUNDLED), help="bundled bags under bags/ ('' = none)")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                    help="replay parameter for ours (and the ideal's prompts), e.g. -p segmenter.mask_method:=grabcut")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-cli", action="store_true", help="skip the aerotrack-replay CLI runs (API only)")
    ap.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()) / "aerotrack_quality")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "quality")
    ap.add_argument("--label", default="before")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    args.workdir.mkdir(parents=True, exist_ok=True)
    check_params(args.params)  # a bad -p fails here, before any work
    jobs, skipped = [], []
    scenes = [s for s in args.scenes.split(",") if s.strip()]
    if scenes and not (args.data and Path(args.data).is_dir()):
        skipped.append(f"UAVDT scenes: no folder {args.data!r} (pass --data or set UAVDT_GT_DIR)")
        scenes = []
    args.data = Path(args.data)
    for sc in scenes:
        jobs.append((f"uavdt {sc}", (args.data, sc, args.frames, args.seed), args.params, not args.no_cli,
                     str(args.workdir)))
    for b in [b for b in args.bags.split(",") if b.strip()]:
        jobs.append((f"bag {b.removesuffix('.mcap')}", str(ROOT / "bags" / b), args.params, not args.no_cli,
                     str(args.workdir)))
    if args.jobs > 1:
        with Pool(min(args.jobs, len(jobs))) as pool:
            results = pool.map(one_scene, jobs, chunksize=1)
    else:
        results = [one_scene(j) for j in jobs]
    report = {
        "label": args.label, "params": args.params, "frames_per_uavdt_scene": args.frames, "small_px": SMALL_PX,
        "skipped": skipped,
        "summary": {"uavdt": pooled([r for r in results if r["name"].startswith("uavdt")]),
                    "bundled": pooled([r for r in results if r["name"].startswith("bag")])},
        "scenes": [{k: v for k, v in r.items() if k != "traces"} for r in results],
        "seconds": round(time.perf_counter() - t0, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(report, indent=1))
    plot(report, args.out.with_suffix(".png"))
    brief = {"seconds": report["seconds"], "skipped": skipped,
             **{g: {"ratio_ours_ideal": s["ratio_ours_ideal"], "ours": s["metrics"]["ours"],
                    "ideal": s["metrics"]["ideal"]} for g, s in report["summary"].items() if s},
             "scenes": {r["name"]: {"ours": r["metrics"]["ours"]["all"], "ideal": r["metrics"]["ideal"]["all"],
                                    "cli_equals_api": r.get("cli_equals_api")} for r in results}}
    print(json.dumps(brief, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
