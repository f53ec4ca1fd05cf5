"""Memory stress benchmark (paper: segmented vs native SAM3) with a tiny random SAM2.1 video model on CPU.

The dense bundled bag ``bags/dense.mcap`` (≥ 120 visible vehicles; or a synthetic clip of moving boxes)
is fed through the Segmenter with its ground-truth boxes as oracle prompts every Δ frames, for target
budgets N:
- segmented: reset per segment + in-segment pruning (this project's default);
- segmented_unpruned: reset per segment, session keeps every frame (the released code);
- native: one session, never reset or pruned; at each keyframe only never-seen objects are added.
Each (mode, N) runs in its own process: peak RSS (ru_maxrss), per-frame RSS, fps. A run is stopped and
counted as failed when its RSS grows past ``--cap-mb`` over its post-load baseline (a simulated memory
cap; the machine never gets near OOM). Prints JSON, writes benchmarks/results/bench_memory.{json,png}.

    .venv/bin/python benchmarks/bench_memory.py            # full run (a few minutes on 2 cores)
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))
MODES = ("segmented", "segmented_unpruned", "native")


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20


def synthetic_clip(n_frames: int, n_objects: int, h: int = 120, w: int = 160, seed: int = 0):
    """Frames with ``n_objects`` moving boxes, each alive for a random interval; per-frame {id: box}."""
    rng = np.random.default_rng(seed)
    start = rng.integers(0, max(1, n_frames // 2), n_objects)
    life = rng.integers(n_frames // 3, n_frames + 1, n_objects)
    pos = rng.uniform([0, 0], [w - 16, h - 16], (n_objects, 2))
    vel = rng.uniform(-1.5, 1.5, (n_objects, 2))
    size = rng.uniform(6, 16, (n_objects, 2))
    colours = rng.integers(0, 255, (n_objects, 3))
    frames, boxes = [], []
    for t in range(n_frames):
        img = np.full((h, w, 3), 90, np.uint8)
        cur = {}
        for i in range(n_objects):
            if not start[i] <= t < start[i] + life[i]:
                continue
            x, y = (pos[i] + vel[i] * t) % [w - size[i][0] - 1, h - size[i][1] - 1]
            x2, y2 = x + size[i][0], y + size[i][1]
            img[int(y):int(y2), int(x):int(x2)] = colours[i]
            cur[i] = (float(x), float(y), float(x2), float(y2))
        frames.append(img)
        boxes.append(cur)
    return frames, boxes


DENSE_BAG = ROOT / "bags" / "dense.mcap"


def bag_clip(n_frames: int, path: Path = DENSE_BAG):
    """The dense bundled bag's images and, as oracle prompts, its ground-truth boxes per frame."""
    from aerotrack_ros.bag import image_to_rgb, open_bag
    from aerotrack_ros.bag.names import gt_beside

    gt = json.loads(gt_beside(path).read_text())
    with open_bag(path) as r:
        topic = next(t for t, ty in r.list_topics().items() if ty.startswith("sensor_msgs/msg/"))
        frames = [image_to_rgb(m.msg) for _, m in zip(range(n_frames), r.messages([topic]))]
    boxes = []
    for t in range(len(frames)):
        cur = {}
        for a in gt["annotations"]:
            b = a["bboxes"][t]
            if b is not None:
                cur[a["id"]] = (float(b[0]), float(b[1]), float(b[0] + b[2]), float(b[1] + b[3]))
        boxes.append(cur)
    return frames, boxes


def worker(args: argparse.Namespace) -> None:
    import torch

    from aerotrack_ros.backends.hf_sam2 import Sam2Segmenter
    from aerotrack_ros.core.types import Detection

    torch.set_num_threads(2)
    if args.clip == "dense":
        frames, boxes = bag_clip(args.frames)
    else:
        frames, boxes = synthetic_clip(args.frames, args.objects)
    seg = Sam2Segmenter(Sam2Segmenter.Config(
        model=args.model, local_files_only=True, mask_nms_iou=1.0,
        prune_history=args.mode == "segmented", reset_per_segment=args.mode != "native"))
    warm = [Detection(b, "car", 1.0) for b in list(boxes[0].values())[:2]] or [Detection((1, 1, 9, 9), "car", 1.0)]
    seg.start(frames[0], warm)  # warm-up (first-call allocations, lazy init) outside the measurement
    for img in frames[1:4]:
        seg.track(img)
    seg.clear()
    base = rss_mb()
    seen: set[int] = set()
    traj, ok, t0 = [], True, time.perf_counter()
    for t, img in enumerate(frames):
        if t % args.delta == 0:
            ids = sorted(boxes[t])[: args.budget]
            if args.mode == "native":  # oracle matching: existing tracks continue, only new ones are added
                ids = [i for i in ids if i not in seen]  # dead tracks stay in the session, as in native SAM3
            seen.update(ids)
            seg.reset()
            seg.start(img, [Detection(boxes[t][i], "car", 1.0) for i in ids])
        else:
            seg.track(img)
        traj.append(round(rss_mb() - base, 2))
        if traj[-1] > args.cap_mb:
            ok = False
            break
    dt = time.perf_counter() - t0
    print(json.dumps({"mode": args.mode, "budget": args.budget, "completed": ok, "frames_done": len(traj),
                      "fps": round(len(traj) / dt, 2), "baseline_mb": round(base, 1),
                      "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
                      "peak_growth_mb": max(traj), "objects_in_session": seg.num_objects,
                      "state_frames": seg.state_frames, "rss_growth_mb": traj}))


def run_one(model: str, mode: str, budget: int, a: argparse.Namespace) -> dict:
    cmd = [sys.executable, __file__, "--worker", "--model", model, "--mode", mode, "--budget", str(budget),
           "--frames", str(a.frames), "--delta", str(a.delta), "--objects", str(a.objects), "--cap-mb", str(a.cap_mb),
           "--clip", a.clip]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=900)
    return json.loads(out.stdout.strip().splitlines()[-1])


def plot(results: list[dict], fixed_n: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for mode in MODES:
        rs = [r for r in results if r["mode"] == mode]
        a.plot([r["budget"] for r in rs], [r["peak_growth_mb"] for r in rs], "o-", label=mode)
        for r in rs:
            if r["budget"] == fixed_n:
                b.plot(r["rss_growth_mb"], label=mode)
    a.set(xlabel="target budget N", ylabel="peak RSS growth (MB)", title="peak memory vs N")
    a.set_xscale("log", base=2)
    budgets = sorted({r["budget"] for r in results})
    a.set_xticks(budgets, [str(n) for n in budgets])
    a.minorticks_off()
    for r in results:
        if not r["completed"]:
            a.plot(r["budget"], r["peak_growth_mb"], "kx", ms=9)
    b.set(xlabel="frame", ylabel="RSS growth (MB)", title=f"per-frame RSS, N={fixed_n}")
    a.legend()
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--model", default="")
    p.add_argument("--mode", choices=MODES, default="segmented")
    p.add_argument("--budget", type=int, default=8)
    p.add_argument("--budgets", default="2,8,32")
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--delta", type=int, default=10)
    p.add_argument("--objects", type=int, default=96, help="objects of the synthetic clip")
    p.add_argument("--clip", choices=("dense", "synthetic"), default="dense" if DENSE_BAG.exists() else "synthetic",
                   help="bags/dense.mcap (GT boxes as oracle prompts) or a synthetic clip")
    p.add_argument("--image-size", type=int, default=128, help="tiny model input size (multiple of 32)")
    p.add_argument("--cap-mb", type=float, default=100.0, help="simulated memory cap: RSS growth per run")
    a = p.parse_args()
    if a.worker:
        worker(a)
        return
    import tiny_models as tm

    budgets = [int(x) for x in a.budgets.split(",")]
    results = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        model = str(tm.build_sam2_video(Path(tmp) / "sam2", a.image_size))
        for mode in MODES:
            for n in budgets:
                r = run_one(model, mode, n, a)
                results.append(r)
                print(f"{mode:20s} N={n:3d} peak growth {r['peak_growth_mb']:7.1f} MB  fps {r['fps']:6.2f}  "
                      f"objects {r['objects_in_session']:3d}  completed {r['completed']}", file=sys.stderr)
    largest = {m: max([r["budget"] for r in results if r["mode"] == m and r["completed"]], default=0)
               for m in MODES}
    # A run aborts at the first frame over the cap, so "completes under cap C" == peak growth <= C for C <= cap.
    by_cap = {str(c): {m: max([r["budget"] for r in results if r["mode"] == m and r["completed"]
                               and r["peak_growth_mb"] <= c], default=0) for m in MODES}
              for c in sorted({25.0, 50.0, 100.0, a.cap_mb}) if c <= a.cap_mb}
    summary = {"clip": a.clip, "frames": a.frames, "delta": a.delta, "image_size": a.image_size, "cap_mb": a.cap_mb,
               "largest_n_under_cap": largest, "largest_n_by_cap_mb": by_cap,
               "ratio_segmented_over_native": round(largest["segmented"] / max(largest["native"], 1), 2),
               "wall_s": round(time.perf_counter() - t0, 1), "runs": results}
    out_dir = ROOT / "benchmarks" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "bench_memory.json").write_text(json.dumps(summary, indent=1))
    fixed = budgets[len(budgets) // 2]
    plot(results, fixed, out_dir / "bench_memory.png")
    print(json.dumps({k: v for k, v in summary.items() if k != "runs"}
                     | {"peak_growth_mb": {f"{r['mode']}@{r['budget']}": r["peak_growth_mb"] for r in results},
                        "fps": {f"{r['mode']}@{r['budget']}": r["fps"] for r in results}}, indent=1))


if __name__ == "__main__":
    main()
