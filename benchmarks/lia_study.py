"""LIA ablation on real UAV trajectories (UAVDT GT boxes): paper LIA, + camera motion, + motion model, baselines.

Simulated segmenter, real motion: every Δ frames a keyframe "detects" each GT object present with
probability 1 − miss; the detected ones get segment-local ids (random order) and are propagated with
their GT boxes plus jitter (a per-segment offset, σ = 3 % of the box size, and per-frame noise, σ = 1 %);
objects entering mid-segment are not seen before the next keyframe. Boxes go through the associator's
``assign`` per frame and ``end_segment`` at each boundary, exactly as the engine calls it.
Camera motion: images are not distributed with UAVDT's GT, so the frame-to-frame transform is a RANSAC
similarity (cv2.estimateAffinePartial2D) fitted to the centres of the GT boxes matched between
consecutive frames — a stand-in for aerotrack_ros.camera_motion's image-based estimate (it also sees
objects the simulated detector missed, and absorbs common traffic flow where most vehicles move alike).
Metrics: aerotrack_ros.eval's TrackEval-exact HOTA/IDF1 on box IoU (= IoU of box masks up to pixel
rounding; ``--check`` compares with evaluate() on box-mask RLE for one configuration), one class.

Run: .venv/bin/python benchmarks/lia_study.py --data DIR (UAVDT M*_gt_whole.txt files) [--frames N] [--check]
→ prints JSON, writes docs/lia_study.json and docs/lia_study.png
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import cv2
import numpy as np

from aerotrack_ros.core.baselines import make_associator
from aerotrack_ros.core.boxes import box_iou_matrix
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.eval.hota import SeqData, hota_combine, hota_sequence, identity_counts, idf1
from aerotrack_ros.params import LIA_PROFILES

SIZE = (540, 1024)  # UAVDT frames, H x W
# UAVDT ground truth is not redistributed with the project: pass --data or set UAVDT_GT_DIR
DEFAULT_DATA = Path(os.environ.get("UAVDT_GT_DIR", "data/uavdt"))
METHODS: dict[str, dict] = {
    "w/o LIA": {"enabled": False},
    "iou_first (G-SAM-2 rule)": {"method": "iou_first"},
    "greedy_iou (ByteTrack-style)": {"method": "greedy_iou"},
    "LIA (paper)": {},
    "LIA + camera motion": {"camera_motion": True},
    "LIA + motion model": {"motion_model": True},
    "LIA + both": {"camera_motion": True, "motion_model": True},
    # the node's lia.profile: uav (params.LIA_PROFILES: both switches, gate_growth 0)
    "LIA uav profile": {k.removeprefix("lia."): v for k, v in LIA_PROFILES["uav"].items()},
}
DELTAS = (10, 25, 50)
MISSES = (0.0, 0.1, 0.3)
FIELDS = ("HOTA", "DetA", "AssA", "IDF1")

Frames = list[dict[int, np.ndarray]]  # per frame: id -> box x1 y1 x2 y2


def load_sequence(path: Path, max_frames: int = 0) -> Frames:
    a = np.loadtxt(path, delimiter=",", dtype=np.float64, ndmin=2)
    n = int(a[:, 0].max()) if max_frames <= 0 else min(int(a[:, 0].max()), max_frames)
    frames: Frames = [{} for _ in range(n)]
    for f, tid, x, y, w, h in a[:, :6]:
        if f <= n and w > 0 and h > 0:
            frames[int(f) - 1][int(tid)] = np.array([x, y, x + w, y + h])
    return frames


def camera_motion_from_boxes(frames: Frames) -> list[np.ndarray]:
    """Previous → current 3x3 per frame (identity at 0): RANSAC similarity on matched GT box centres."""
    out = [np.eye(3)]
    for prev, cur in itertools.pairwise(frames):
        ids = sorted(set(prev) & set(cur))
        m = np.eye(3)
        if ids:
            a = np.array([0.5 * (prev[i][:2] + prev[i][2:]) for i in ids], np.float32)
            b = np.array([0.5 * (cur[i][:2] + cur[i][2:]) for i in ids], np.float32)
            est = None
            if len(ids) >= 3:
                est, _ = cv2.estimateAffinePartial2D(a, b, method=cv2.RANSAC, ransacReprojThreshold=2.0)
            if est is not None:
                m[:2] = est
            else:
                m[:2, 2] = np.median(b - a, axis=0)
        out.append(m)
    return out


def simulate(frames: Frames, delta: int, miss: float, seed: int) -> list[dict[int, np.ndarray]]:
    """The simulated Segmenter: per frame, local id -> jittered box (segment = frame // delta)."""
    rng = np.random.default_rng(seed)
    out: list[dict[int, np.ndarray]] = []
    h, w = SIZE
    for k in range(0, len(frames), delta):
        present = sorted(frames[k])
        detected = [i for i in present if rng.random() >= miss]
        order = rng.permutation(len(detected))
        local = {detected[j]: int(r) + 1 for j, r in enumerate(order)}
        bias = {i: rng.normal(0, 0.03, 4) for i in detected}
        for t in range(k, min(k + delta, len(frames))):
            boxes = {}
            for i, lo in local.items():
                g = frames[t].get(i)
                if g is None:
                    continue
                s = np.array([g[2] - g[0], g[3] - g[1]] * 2)
                b = g + s * (bias[i] + rng.normal(0, 0.01, 4))
                b = np.clip(b, 0, [w, h, w, h])
                if b[2] - b[0] >= 1 and b[3] - b[1] >= 1:
                    boxes[lo] = b
            out.append(boxes)
    return out


def run_method(cfg: LIAConfig, stream: list[dict[int, np.ndarray]], motion: list[np.ndarray],
               delta: int) -> list[dict[int, np.ndarray]]:
    """Global id -> box per frame from the associator."""
    assoc = make_associator(cfg, SIZE)
    out = []
    for t, boxes in enumerate(stream):
        seg = t // delta
        if cfg.camera_motion and t > 0:
            assoc.apply_motion(motion[t])
        ids = assoc.assign(seg, {lo: tuple(b) for lo, b in boxes.items()})
        out.append({g: boxes[lo] for lo, g in ids.items() if g > 0})
        if t % delta == delta - 1 or t == len(stream) - 1:
            assoc.end_segment(seg)
    return out


def seq_data(frames: Frames, pred: list[dict[int, np.ndarray]]) -> SeqData:
    gmap: dict[int, int] = {}
    pmap: dict[int, int] = {}
    g_ids, p_ids, sims = [], [], []
    for gt, pr in zip(frames, pred, strict=True):
        gk, pk = sorted(gt), sorted(pr)
        g_ids.append(np.array([gmap.setdefault(i, len(gmap)) for i in gk], dtype=int))
        p_ids.append(np.array([pmap.setdefault(i, len(pmap)) for i in pk], dtype=int))
        if gk and pk:
            sims.append(box_iou_matrix(np.array([gt[i] for i in gk]), np.array([pr[i] for i in pk])))
        else:
            sims.append(np.zeros((len(gk), len(pk))))
    return SeqData(g_ids, p_ids, sims, len(gmap), len(pmap))


def task(args: tuple) -> tuple:
    path, max_frames, delta, miss, seed = args
    frames = load_sequence(Path(path), max_frames)
    motion = camera_motion_from_boxes(frames)
    stream = simulate(frames, delta, miss, seed)
    res = {}
    for name, over in METHODS.items():
        d = seq_data(frames, run_method(LIAConfig(**over), stream, motion, delta))
        res[name] = (hota_sequence(d), identity_counts(d))
    return delta, miss, res


def summarise(parts: list[tuple]) -> dict:
    table: dict = {}
    for delta in DELTAS:
        for miss in MISSES:
            rows = [r for d, m, r in parts if d == delta and m == miss]
            if not rows:
                continue
            key = f"delta={delta},miss={miss:.0%}"
            table[key] = {}
            for name in METHODS:
                comb = hota_combine([r[name][0] for r in rows])
                counts = np.sum([r[name][1] for r in rows], axis=0)
                table[key][name] = {f: round(100 * float(np.mean(comb[f])), 2) for f in FIELDS[:3]}
                table[key][name]["IDF1"] = round(100 * idf1(counts), 2)
    return table


def check_against_eval(path: Path, max_frames: int) -> dict:
    """HOTA of one configuration via box IoU here vs aerotrack_ros.eval.evaluate on box-mask RLE."""
    from aerotrack_ros.eval import evaluate
    from aerotrack_ros.eval.boxmask import box_rle

    frames = load_sequence(path, max_frames)
    pred = run_method(LIAConfig(), simulate(frames, 25, 0.1, 0), camera_motion_from_boxes(frames), 25)
    h, w = SIZE
    n = len(frames)

    def tracks(per_frame: list[dict[int, np.ndarray]]) -> dict[int, list]:
        out: dict[int, list] = {}
        for t, d in enumerate(per_frame):
            for i, b in d.items():
                out.setdefault(i, [None] * n)[t] = box_rle(b[0], b[1], b[2] - b[0], b[3] - b[1], h, w)
        return out

    gt = {"videos": [{"id": 1, "length": n, "width": w, "height": h}], "categories": [{"id": 1, "name": "vehicle"}],
          "annotations": [{"id": k + 1, "video_id": 1, "category_id": 1, "segmentations": s, "iscrowd": 0}
                          for k, s in enumerate(tracks(frames).values())]}
    res = [{"video_id": 1, "category_id": 1, "segmentations": s, "score": 1.0} for s in tracks(pred).values()]
    ev = evaluate(gt, res)["overall"]
    here = hota_combine([hota_sequence(seq_data(frames, pred))])
    return {"sequence": path.stem, "frames": n, "HOTA_box_iou": round(100 * float(np.mean(here["HOTA"])), 2),
            "HOTA_eval_rle": round(ev["HOTA"], 2), "AssA_box_iou": round(100 * float(np.mean(here["AssA"])), 2),
            "AssA_eval_rle": round(ev["AssA"], 2)}


def camera_motion_stats(seqs: list[Path], max_frames: int) -> dict:
    """Per sequence: median and 90th-percentile frame-to-frame shift (px) of the image centre."""
    out = {}
    c = np.array([SIZE[1] / 2, SIZE[0] / 2, 1.0])
    for p in seqs:
        ms = camera_motion_from_boxes(load_sequence(p, max_frames))[1:]
        d = np.array([np.hypot(*((m @ c)[:2] / (m @ c)[2] - c[:2])) for m in ms])
        out[p.stem.split("_")[0]] = {"median_px": round(float(np.median(d)), 2),
                                     "p90_px": round(float(np.percentile(d, 90)), 2)}
    return out


def plot(table: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    names = list(METHODS)
    x = np.arange(len(MISSES))
    for j, name in enumerate(names):
        vals = [table.get(f"delta=25,miss={m:.0%}", {}).get(name, {}).get("HOTA", np.nan) for m in MISSES]
        axes[0].bar(x + (j - 3) * 0.11, vals, 0.11, label=name)
    axes[0].set_xticks(x, [f"{m:.0%}" for m in MISSES])
    axes[0].set_xlabel("keyframe detector miss rate (Δ = 25)")
    axes[0].set_ylabel("HOTA (%)")
    for name in names:
        vals = [table.get(f"delta={d},miss=10%", {}).get(name, {}).get("AssA", np.nan) for d in DELTAS]
        axes[1].plot(DELTAS, vals, "o-", label=name)
    axes[1].set_xlabel("Δ (frames per segment), miss rate 10 %")
    axes[1].set_ylabel("AssA (%)")
    axes[1].set_xticks(DELTAS)
    fig.suptitle("LIA ablation on UAVDT GT trajectories (simulated segmenter)")
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--frames", type=int, default=0, help="first N frames per sequence (0 = all)")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--check", action="store_true", help="also cross-check HOTA against aerotrack_ros.eval")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    args = ap.parse_args(argv)
    seqs = sorted(args.data.glob("M*_gt_whole.txt")) if args.data.is_dir() else []
    if not seqs:
        print(json.dumps({"skipped": f"no UAVDT M*_gt_whole.txt under {args.data} (pass --data DIR or set UAVDT_GT_DIR)"}))
        return 0
    t0 = time.perf_counter()
    jobs = [(str(p), args.frames, d, m, 1000 * s + 17 * k)
            for k, p in enumerate(seqs) for d in DELTAS for m in MISSES for s in range(args.seeds)]
    with Pool(args.workers) as pool:
        parts = pool.map(task, jobs, chunksize=1)
    report = {"sequences": [p.stem for p in seqs], "frames_per_sequence": args.frames or "all",
              "seeds": args.seeds, "camera_motion": camera_motion_stats(seqs, args.frames),
              "table": summarise(parts)}
    if args.check:
        report["eval_check"] = check_against_eval(seqs[0], min(args.frames or 200, 200))
    report["seconds"] = round(time.perf_counter() - t0, 1)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "lia_study.json").write_text(json.dumps(report, indent=2))
    plot(report["table"], args.out / "lia_study.png")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
