"""Embedded CPU pipeline per stage on the bundled bags, against the physical floor measured in the same run.

Stages per frame (means over the frames, and medians over the propagation frames): JPEG decode, DIS flow, per-object propagation
(the segmenter's work besides the flow), keyframe masks (segmenter ``start``), LIA (assign +
end_segment), the rest of ``engine.push`` (ValidBBox, prompt post-processing, FrameResult) and RLE
encoding. The floor is what no implementation of this design can avoid: decode the JPEG and compute
one DIS flow field (grayscale conversion included), measured on every frame just before the pipeline
processes that frame, with its own DIS instance. ``ratio`` = mean pipeline ms/frame over mean floor
ms/frame. Per frame, the fastest of ``--repeats`` passes counts. Per-object cost: least-squares slope of the
propagation-frame time (segmenter track + LIA + RLE) over the number of live objects, fitted over
the propagation frames of all bags together (light_pan has about 10-28 live objects, dense up to 60).

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_pipeline.py [--repeats 3] [--threads 1]
→ prints JSON, writes benchmarks/results/pipeline.{json,png}. The host may be shared: floor and
pipeline are timed side by side on each frame, so a slower host moves both.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scenes import check_params  # (this folder: the script's own)

from aerotrack_ros.bag import detections_from_msg, image_to_rgb, open_bag
from aerotrack_ros.messages import encode_instances
from aerotrack_ros.params import parse_overrides, resolve
from aerotrack_ros.pipeline import build_pipeline

ROOT = Path(__file__).resolve().parents[1]
BAGS = {"light_pan": ROOT / "bags" / "light_pan.mcap", "dense": ROOT / "bags" / "dense.mcap"}
IMAGE_TOPIC, DET_TOPIC, QUERY_TOPIC = "/camera/image_raw/compressed", "/detections", "/aerotrack/query"


@dataclass
class Recorded:
    """A bag held in memory: compressed image messages, detections per stamp, the query."""

    images: list[Any]
    detections: list[tuple[int, list]]
    query: str


def load(path: Path) -> Recorded:
    reader = open_bag(str(path))
    topics = reader.list_topics()
    image_topic = IMAGE_TOPIC if IMAGE_TOPIC in topics else next(t for t in topics if "image" in t)
    images, dets, query = [], [], ""
    for m in reader.messages([image_topic, DET_TOPIC, QUERY_TOPIC]):
        if m.topic == DET_TOPIC:
            dets.append(detections_from_msg(m.msg))
        elif m.topic == QUERY_TOPIC:
            query = query or str(m.msg.data)
        else:
            images.append(m.msg)
    return Recorded(images, dets, query)


class Timer:
    """Accumulates the wall time of wrapped calls since the last ``take``."""

    def __init__(self) -> None:
        self.ms = 0.0

    def wrap(self, fn: Callable) -> Callable:
        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.ms += 1e3 * (time.perf_counter() - t0)

        return timed

    def take(self) -> float:
        ms, self.ms = self.ms, 0.0
        return ms


def pipeline_pass(bag: Recorded, overrides: dict[str, Any] | None = None) -> list[dict]:
    pipe = build_pipeline(resolve({"query": bag.query, "recognizer.wait_s": 0.0, **(overrides or {})}), threaded=False)
    engine, seg = pipe.engine, pipe.segmenter
    for stamp, dets in bag.detections:
        pipe.recognizer.add(stamp, dets)  # type: ignore[attr-defined]
    floor_dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST)  # the floor's own flow
    floor_prev = None
    t_start, t_track, t_lia = Timer(), Timer(), Timer()
    seg.start = t_start.wrap(seg.start)  # type: ignore[method-assign]
    seg.track = t_track.wrap(seg.track)  # type: ignore[method-assign]
    rows = []
    for msg in bag.images:
        tf = time.perf_counter()  # the floor of this frame, measured just before the pipeline does it
        gray = cv2.cvtColor(image_to_rgb(msg), cv2.COLOR_RGB2GRAY)
        if floor_prev is not None:
            floor_dis.calc(gray, floor_prev, None)
        floor_prev = gray
        t0 = time.perf_counter()
        floor_ms = 1e3 * (t0 - tf)
        rgb = image_to_rgb(msg)
        t1 = time.perf_counter()
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if engine.lia is None:  # created on the first push: time its methods from then on
            result = engine.push(rgb, stamp, "camera")
            engine.lia.assign = t_lia.wrap(engine.lia.assign)  # type: ignore[union-attr, method-assign]
            engine.lia.end_segment = t_lia.wrap(engine.lia.end_segment)  # type: ignore[union-attr, method-assign]
        else:
            result = engine.push(rgb, stamp, "camera")
        t2 = time.perf_counter()
        encoded = encode_instances(result)  # what the frame path does
        t3 = time.perf_counter()
        start_ms, track_ms, lia_ms = t_start.take(), t_track.take(), t_lia.take()
        timings = getattr(seg, "timings", {}) if track_ms else {}
        flow_ms = float(timings.get("flow_ms", 0.0))
        rows.append({
            "objects": len(result.instances), "encoded": len(encoded), "keyframe_masks": start_ms > 0,
            "decode": 1e3 * (t1 - t0), "flow": flow_ms, "propagation": max(0.0, track_ms - flow_ms),
            "keyframe": start_ms, "lia": lia_ms,
            "engine_other": max(0.0, 1e3 * (t2 - t1) - start_ms - track_ms - lia_ms),
            "rle": 1e3 * (t3 - t2), "total": 1e3 * (t3 - t0), "floor": floor_ms,
        })
    engine.finish()
    return rows


STAGES = ("decode", "flow", "propagation", "keyframe", "lia", "engine_other", "rle")


def best_of(passes: list[list[dict]]) -> list[dict]:
    """Per frame, the pass where the frame was fastest (the host is shared: a preempted frame is not the
    pipeline's cost); its floor is that frame's fastest floor."""
    out = []
    for frames in zip(*passes, strict=True):
        row = dict(min(frames, key=lambda r: r["total"]))
        row["floor"] = min(r["floor"] for r in frames)
        out.append(row)
    return out


def summarise(rows: list[dict]) -> dict:
    rows = rows[1:]  # frame 0 has no flow in the floor
    track = [r for r in rows if not r["keyframe_masks"]]
    out: dict[str, Any] = {"frames": len(rows), "objects_median": float(np.median([r["objects"] for r in rows]))}
    out["stage_ms_mean"] = {s: round(float(np.mean([r[s] for r in rows])), 3) for s in STAGES}
    out["stage_ms_median_propagation_frames"] = {s: round(float(np.median([r[s] for r in track])), 3)
                                                 for s in STAGES}
    out["pipeline_ms_mean"] = round(float(np.mean([r["total"] for r in rows])), 3)
    out["pipeline_ms_median"] = round(float(np.median([r["total"] for r in rows])), 3)
    out["floor_ms_mean"] = round(float(np.mean([r["floor"] for r in rows])), 3)
    out["floor_ms_median"] = round(float(np.median([r["floor"] for r in rows])), 3)
    out["ratio_mean_over_floor"] = round(out["pipeline_ms_mean"] / out["floor_ms_mean"], 3)
    out["ratio_median_over_floor"] = round(out["pipeline_ms_median"] / out["floor_ms_median"], 3)
    return out


def per_object_fit(rows_by_bag: dict[str, list[dict]]) -> dict:
    """Least squares over the propagation frames of all bags: ms = fixed + per_object * live objects."""
    rows = [r for rs in rows_by_bag.values() for r in rs[1:] if not r["keyframe_masks"] and r["objects"] > 0]
    n = np.asarray([r["objects"] for r in rows], float)
    total = np.asarray([r["flow"] + r["propagation"] + r["lia"] + r["rle"] for r in rows], float)
    prop = np.asarray([r["propagation"] for r in rows], float)
    slope, icpt = np.polyfit(n, total, 1)
    return {"per_object_ms": round(float(slope), 4), "fixed_ms": round(float(icpt), 3),
            "per_object_propagation_only_ms": round(float(np.polyfit(n, prop, 1)[0]), 4), "points": len(rows),
            "objects_range": [int(n.min()), int(n.max())]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="cv2.setNumThreads (1 = the one-core figures)")
    ap.add_argument("--bags", nargs="*", default=list(BAGS), choices=list(BAGS))
    ap.add_argument("--label", default="", help="stored in the JSON (e.g. the commit)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "pipeline"),
                    help="output path without extension (.json and .png are written)")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                    help="pipeline parameter, e.g. -p segmenter.refine:=none (repeatable)")
    args = ap.parse_args()
    check_params(args.params)  # a bad -p: one line, before any run
    overrides = parse_overrides(args.params)
    cv2.setNumThreads(args.threads)
    bags = {name: load(BAGS[name]) for name in args.bags}
    per_bag: dict[str, list[list[dict]]] = {name: [] for name in bags}
    for _ in range(args.repeats):
        for name, bag in bags.items():
            per_bag[name].append(pipeline_pass(bag, overrides))
    best = {name: best_of(p) for name, p in per_bag.items()}
    report: dict[str, Any] = {"label": args.label, "threads": args.threads, "repeats": args.repeats, "params": args.params}
    for name in bags:
        report[name] = summarise(best[name])
        report[name]["ratio_mean_over_floor_per_pass"] = [summarise(p)["ratio_mean_over_floor"] for p in per_bag[name]]
    fit = per_object_fit(best)
    report["per_object_ms"] = fit["per_object_ms"]
    report["per_object_propagation_only_ms"] = fit["per_object_propagation_only_ms"]
    report["fit_fixed_ms"] = fit["fixed_ms"]
    report["fit_objects_range"] = fit["objects_range"]
    report["fit_points"] = fit["points"]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return 0
    fig, ax = plt.subplots(figsize=(7, 4))
    names = list(bags)
    bottom = np.zeros(len(names))
    for s in STAGES:
        v = np.array([report[n]["stage_ms_mean"][s] for n in names])
        ax.bar(names, v, bottom=bottom, label=s)
        bottom += v
    for i, n in enumerate(names):
        ax.hlines(report[n]["floor_ms_mean"], i - 0.4, i + 0.4, colors="k", linestyles="--")
        ax.text(i, bottom[i], f"{report[n]['ratio_mean_over_floor']:.2f}x floor", ha="center", va="bottom")
    ax.set_ylabel("ms / frame (mean)")
    ax.set_title(f"pipeline per stage, {args.threads} thread(s); dashed = decode + DIS floor "
                 f"{args.label}".strip())
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=100)
    return 0


if __name__ == "__main__":
    sys.exit(main())
