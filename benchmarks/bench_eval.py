"""Time the full AeroVIS evaluation on a synthetic 1,000-frame 540x960 video (100 GT / ~120 predicted tracks).

Prints JSON {seconds, load_seconds, metrics_seconds, ...}; saves benchmarks/results/bench_eval.png.
Run on one core: ``taskset -c 0 .venv/bin/python benchmarks/bench_eval.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from aerotrack_ros.eval import load
from aerotrack_ros.eval.metrics import compute
from aerotrack_ros.eval.synth import SynthConfig, make_synthetic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--gt-tracks", type=int, default=100)
    ap.add_argument("--fp-tracks", type=int, default=20)
    args = ap.parse_args()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    cfg = SynthConfig(n_videos=1, length=args.frames, height=540, width=960, n_gt=args.gt_tracks,
                      n_fp=args.fp_tracks, n_categories=3, min_size=16.0, max_size=80.0, jitter=3.0,
                      p_miss=0.05, p_fragment=0.0, n_switches=5, empty_frames=5, speed=0.15,
                      full_length=True)
    t0 = time.perf_counter()
    gt, results = make_synthetic(cfg, seed=0)
    gen_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        gt_path, res_path = Path(tmp, "gt.json"), Path(tmp, "results.json")
        gt_path.write_text(json.dumps(gt))
        res_path.write_text(json.dumps(results))
        t0 = time.perf_counter()
        data = load(gt_path, res_path)
        t1 = time.perf_counter()
        metrics = compute(data)
        t2 = time.perf_counter()
    n_masks = sum(s is not None for a in gt["annotations"] for s in a["segmentations"])
    n_pred_masks = sum(s is not None for r in results for s in r["segmentations"])
    out = {"seconds": round(t2 - t0, 3), "load_seconds": round(t1 - t0, 3), "metrics_seconds": round(t2 - t1, 3),
           "generate_seconds": round(gen_s, 3), "frames": args.frames, "size": [540, 960],
           "gt_tracks": len(gt["annotations"]), "pred_tracks": len(results), "gt_masks": n_masks,
           "pred_masks": n_pred_masks, "affinity": sorted(os.sched_getaffinity(0)),
           "overall_HOTA": round(metrics["overall"]["HOTA"], 3), "overall_mAP": round(metrics["overall"]["mAP"], 3),
           "target_seconds": 30.0}
    print(json.dumps(out))
    _plot(out, Path(__file__).parent / "results" / "bench_eval.png")


def _plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.barh(["load + validate", "metrics", "total"], [out["load_seconds"], out["metrics_seconds"], out["seconds"]])
    ax.axvline(out["target_seconds"], color="r", linestyle="--", label="target 30 s")
    ax.set_xlabel("seconds (one core)")
    ax.set_title(f"eval: {out['frames']} frames, {out['gt_tracks']} GT / {out['pred_tracks']} pred tracks",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
