"""FlowSegmenter speed/quality on a synthetic 640×512 UAV-like clip, one core, segment loop Δ = 25.

Keyframes (every 25 frames) prompt with the true boxes of that frame (what a detector would give),
the other frames are propagated. Uses the clip generator of test/test_flow_segmenter.py.

Run: .venv/bin/python benchmarks/bench_segmenter.py  → prints JSON, writes
benchmarks/results/segmenter.{json,png}
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))
from test_flow_segmenter import grid_clip, iou, prompts

from aerotrack_ros.backends.flow_segmenter import FlowSegmenter, FlowSegmenterConfig

H, W, FRAMES, DELTA = 512, 640, 100, 25


def measure(n_objects: int, config: FlowSegmenterConfig | None = None, seed: int = 0,
            repeats: int = 3) -> dict:
    """Best (fastest) of ``repeats`` passes over one rendered clip: the 2-core host is shared."""
    clip = grid_clip(h=H, w=W, n=n_objects, n_frames=FRAMES, seed=seed, size=(6, 40))
    runs = [run_once(clip, n_objects, config) for _ in range(repeats)]
    return min(runs, key=lambda r: r["ms_per_frame"])


def run_once(clip, n_objects: int, config: FlowSegmenterConfig | None) -> dict:
    seg = FlowSegmenter(config)
    total, key_ms, track_ms, flow_ms, warp_ms, ious, live = [], [], [], [], [], [], []
    for t, frame in enumerate(clip.frames):
        if t % DELTA == 0:
            dets = prompts(clip, t)
            valid = [j for j, d in enumerate(dets) if d.box is not None]
            dets = [dets[j] for j in valid]
            t0 = time.perf_counter()
            out = seg.start(frame, dets)
            dt = 1000 * (time.perf_counter() - t0)
            key_ms.append(dt)
            key_area = {j: clip.masks[t][j].sum() for j in valid}
        else:
            t0 = time.perf_counter()
            out = seg.track(frame)
            dt = 1000 * (time.perf_counter() - t0)
            track_ms.append(dt)
            flow_ms.append(seg.timings["flow_ms"])
            warp_ms.append(seg.timings["warp_ms"])
        total.append(dt)
        live.append(len(out))
        for local, j in enumerate(valid, start=1):  # objects of this segment still >= 50 % visible
            truth = clip.masks[t][j]
            if truth.sum() >= 0.5 * key_area[j]:
                ious.append(iou(out[local], truth) if local in out else 0.0)
    ms = float(np.mean(total))
    return {"objects": n_objects, "fps": round(1000 / ms, 1), "ms_per_frame": round(ms, 2),
            "track_ms": round(float(np.mean(track_ms)), 2), "keyframe_ms": round(float(np.mean(key_ms)), 1),
            "flow_ms": round(float(np.mean(flow_ms)), 2), "warp_ms": round(float(np.mean(warp_ms)), 2),
            "mean_iou": round(float(np.mean(ious)), 3), "live_objects_mean": round(float(np.mean(live)), 1)}


def main() -> None:
    cv2.setNumThreads(1)
    sweep = [measure(n) for n in (10, 25, 50, 100)]
    main_run = next(r for r in sweep if r["objects"] == 50)
    grabcut = measure(50, FlowSegmenterConfig(mask_method="grabcut"))
    result = {**main_run, "size": [H, W], "frames": FRAMES, "delta": DELTA, "threads": 1,
              "mask_method": FlowSegmenterConfig().mask_method, "sweep": sweep, "grabcut_mask_50": grabcut}
    out_dir = ROOT / "benchmarks" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "segmenter.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["objects"] for r in sweep]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(n, [r["ms_per_frame"] for r in sweep], "o-", label="mean per frame (incl. keyframes)")
    ax.plot(n, [r["track_ms"] for r in sweep], "s-", label="propagation frame")
    ax.plot(n, [r["flow_ms"] for r in sweep], "^--", label="  of which DIS flow")
    ax.axhline(1000 / 30, color="gray", ls=":", label="30 frames/s")
    ax.set_xlabel("objects")
    ax.set_ylabel("ms")
    ax.set_title(f"FlowSegmenter, {W}x{H}, 1 thread, Δ={DELTA}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "segmenter.png", dpi=100)


if __name__ == "__main__":
    main()
