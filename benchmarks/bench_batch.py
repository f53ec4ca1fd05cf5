"""Batch replay throughput: bags/hour with 1 vs 2 Ray workers on this machine, Ray's per-task overhead, per-bag cost.

N copies (symlinks) of one bundled bag, each replayed to ``--max-frames`` frames, on an embedded Ray
instance with 1 and with 2 workers (start-up timed apart):
- bags/hour of the batch itself and including the start-up;
- per-bag cost: median replay time measured inside the task (``JobResult.seconds``);
- per-task Ray overhead (1 worker): (batch wall time - sum of in-task replay times) / N: scheduling,
  argument/result transfer, worker start-up and the package import in the worker, amortised;
- a no-op Ray task's round trip (scheduling alone).

Prints JSON, writes benchmarks/results/bench_batch.json and .png. About 1-2 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import tempfile
import time
from pathlib import Path

from aerotrack_ros.batch import BatchOptions, ReplayJob, run_jobs

ROOT = Path(__file__).resolve().parents[1]


def _jobs(bags: list[Path], out: Path, max_frames: int) -> list[ReplayJob]:
    return [ReplayJob(b.stem, str(b), str(out), ("--max-frames", str(max_frames)), "bench") for b in bags]


def _ray_run(ray, bags: list[Path], out: Path, max_frames: int, workers: int) -> dict:
    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=workers, include_dashboard=False, logging_level=logging.ERROR,
             log_to_driver=False)
    t1 = time.perf_counter()
    noop = ray.remote(num_cpus=1)(lambda: None)
    ray.get(noop.remote())  # warm one worker
    trips = []
    for _ in range(20):
        s = time.perf_counter()
        ray.get(noop.remote())
        trips.append(time.perf_counter() - s)
    t2 = time.perf_counter()
    res = run_jobs(_jobs(bags, out, max_frames), BatchOptions(force=True, progress=False))
    t3 = time.perf_counter()
    ray.shutdown()
    assert all(r.ok for r in res), [r.reason for r in res if not r.ok]
    run_s = t3 - t2
    in_task = [r.seconds for r in res]
    return {"workers": workers, "init_s": round(t1 - t0, 3), "batch_s": round(run_s, 3),
            "replay_s_median": round(statistics.median(in_task), 3),
            "overhead_s_per_task": round((workers * run_s - sum(in_task)) / len(res), 3),
            "bags_per_hour": round(3600 * len(bags) / run_s, 1),
            "bags_per_hour_with_start": round(3600 * len(bags) / (run_s + t1 - t0), 1),
            "noop_task_roundtrip_ms": round(1e3 * statistics.median(trips), 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bag", default=str(ROOT / "bags" / "occlusion"), help="bag to copy (default: bags/occlusion)")
    ap.add_argument("--bags", type=int, default=8, help="number of copies in the batch")
    ap.add_argument("--max-frames", type=int, default=45, help="frames replayed per bag")
    args = ap.parse_args()
    import ray

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(args.bag).resolve()
        bags = []
        for i in range(args.bags):
            link = Path(tmp, "in", f"bag{i:02d}" + (".mcap" if src.is_file() else ""))
            link.parent.mkdir(exist_ok=True)
            link.symlink_to(src, target_is_directory=src.is_dir())
            bags.append(link)
        one = _ray_run(ray, bags, Path(tmp, "ray1"), args.max_frames, 1)
        two = _ray_run(ray, bags, Path(tmp, "ray2"), args.max_frames, 2)
    out = {"bag": os.path.relpath(src, ROOT), "bags": args.bags, "frames_per_bag": args.max_frames,
           "cpus": os.cpu_count(), "affinity": len(os.sched_getaffinity(0)),
           "ray_1_worker": one, "ray_2_workers": two,
           "ratio_2_vs_1_workers": round(two["bags_per_hour"] / one["bags_per_hour"], 3),
           "per_bag_replay_s": one["replay_s_median"],
           "ray_task_overhead_s": one["overhead_s_per_task"],
           "ray_start_s": one["init_s"],
           # this machine is shared: the 1-minute load average tells how many cores were really free
           "loadavg_1min_before_after": [round(load_before, 2), round(os.getloadavg()[0], 2)]}
    print(json.dumps(out))
    res_dir = Path(__file__).parent / "results"
    res_dir.mkdir(exist_ok=True)
    (res_dir / "bench_batch.json").write_text(json.dumps(out, indent=2) + "\n")
    _plot(out, res_dir / "bench_batch.png")


def _plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ["Ray, 1 worker", "Ray, 2 workers"]
    vals = [out["ray_1_worker"]["bags_per_hour"], out["ray_2_workers"]["bags_per_hour"]]
    with_start = [out["ray_1_worker"]["bags_per_hour_with_start"], out["ray_2_workers"]["bags_per_hour_with_start"]]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.bar(names, vals, color=["tab:blue", "tab:green"], label="batch")
    ax.scatter([0, 1], with_start, color="k", zorder=3, label="incl. Ray start-up")
    for i, v in enumerate(vals):
        ax.text(i, v, f"{v:.0f}", ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("bags / hour")
    ax.set_title(f"{out['bags']} x {out['bag']} ({out['frames_per_bag']} frames): 2 vs 1 workers "
                 f"x{out['ratio_2_vs_1_workers']:.2f}; replay {out['per_bag_replay_s']:.2f} s/bag, "
                 f"Ray overhead {out['ray_task_overhead_s']:.2f} s/bag",
                 fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
