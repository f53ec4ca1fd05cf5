"""Embedded CPU pipeline per stage on the bundled bags, against the physical floor measured in the same run.

Stages per frame (medians over the frames of one pass): JPEG decode, DIS flow, per-object propagation
(the segmenter's work besides the flow), keyframe masks (segmenter ``start``), LIA (assign +
end_segment), the rest of ``engine.push`` (ValidBBox, prompt post-processing, FrameResult) and RLE
encoding. The floor is what no implementation of this design can avoid: decode the JPEG and compute
one DIS flow field (grayscale conversion included), measured frame by frame in the same process.
``ratio`` = pipeline ms/frame / floor ms/frame. Per-object cost: least-squares slope of the
propagation-frame time (segmenter track + LIA + RLE) over the number of live objects, fitted over
the propagation frames of all bags together (light_pan has 12-28 objects, dense 120-131).

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_pipeline.py [--repeats 3] [--threads 1]
→ prints JSON, writes benchmarks/results/pipeline.{json,png}. The host may be shared: each figure is
the median over ``--repeats`` passes, and ratios are taken within a pass.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from aerotrack_ros import rle
from aerotrack_ros.bag import detections_from_msg, image_to_rgb, open_bag
from aerotrack_ros.params import resolve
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


@dataclass
class Pass:
    rows: list[dict] = field(default_factory=list)  # one per frame
    floor_ms: list[float] = field(default_factory=list)


def floor_pass(bag: Recorded) -> list[float]:
    """decode + gray + one DIS flow (the segmenter's preset) per frame."""
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST)
    prev = None
    out = []
    for msg in bag.images:
        t0 = time.perf_counter()
        gray = cv2.cvtColor(image_to_rgb(msg), cv2.COLOR_RGB2GRAY)
        if prev is not None:
            dis.calc(gray, prev, None)
        out.append(1e3 * (time.perf_counter() - t0))
        prev = gray
    return out[1:]


def pipeline_pass(bag: Recorded) -> list[dict]:
    pipe = build_pipeline(resolve({"query": bag.query, "recognizer.wait_s": 0.0}), threaded=False)
    engine, seg = pipe.engine, pipe.segmenter
    for stamp, dets in bag.detections:
        pipe.recognizer.add(stamp, dets)  # type: ignore[attr-defined]
    t_start, t_track, t_lia = Timer(), Timer(), Timer()
    seg.start = t_start.wrap(seg.start)  # type: ignore[method-assign]
    seg.track = t_track.wrap(seg.track)  # type: ignore[method-assign]
    rows = []
    for msg in bag.images:
        t0 = time.perf_counter()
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
        encoded = {inst.global_id: rle.encode(inst.mask) for inst in result.instances}
        t3 = time.perf_counter()
        start_ms, track_ms, lia_ms = t_start.take(), t_track.take(), t_lia.take()
        timings = getattr(seg, "timings", {}) if track_ms else {}
        flow_ms = float(timings.get("flow_ms", 0.0))
        rows.append({
            "objects": len(result.instances), "encoded": len(encoded), "keyframe_masks": start_ms > 0,
            "decode": 1e3 * (t1 - t0), "flow": flow_ms, "propagation": max(0.0, track_ms - flow_ms),
            "keyframe": start_ms, "lia": lia_ms,
            "engine_other": max(0.0, 1e3 * (t2 - t1) - start_ms - track_ms - lia_ms),
            "rle": 1e3 * (t3 - t2), "total": 1e3 * (t3 - t0),
        })
    engine.finish()
    return rows


STAGES = ("decode", "flow", "propagation", "keyframe", "lia", "engine_other", "rle")


def summarise(rows: list[dict], floor: list[float]) -> dict:
    track = [r for r in rows[1:] if not r["keyframe_masks"]]
    out: dict[str, Any] = {"frames": len(rows), "objects_median": float(np.median([r["objects"] for r in rows]))}
    out["stage_ms_mean"] = {s: round(float(np.mean([r[s] for r in rows])), 3) for s in STAGES}
    out["stage_ms_median_propagation_frames"] = {s: round(float(np.median([r[s] for r in track])), 3)
                                                 for s in STAGES}
    out["pipeline_ms_mean"] = round(float(np.mean([r["total"] for r in rows])), 3)
    out["pipeline_ms_median"] = round(float(np.median([r["total"] for r in rows])), 3)
    out["floor_ms_median"] = round(float(np.median(floor)), 3)
    out["ratio_mean_over_floor"] = round(out["pipeline_ms_mean"] / out["floor_ms_median"], 3)
    out["ratio_median_over_floor"] = round(out["pipeline_ms_median"] / out["floor_ms_median"], 3)
    return out


def per_object_fit(rows_by_bag: dict[str, list[dict]]) -> dict:
    n, t = [], []
    for rows in rows_by_bag.values():
        for r in rows[1:]:
            if not r["keyframe_masks"] and r["objects"] > 0:
                n.append(r["objects"])
                t.append(r["flow"] + r["propagation"] + r["lia"] + r["rle"])
    slope, icpt = np.polyfit(np.asarray(n, float), np.asarray(t, float), 1)
    prop_slope = float(np.polyfit(np.asarray(n, float), np.asarray(
        [r["propagation"] for rows in rows_by_bag.values() for r in rows[1:]
         if not r["keyframe_masks"] and r["objects"] > 0], float), 1)[0])
    return {"per_object_ms": round(float(slope), 4), "fixed_ms": round(float(icpt), 3),
            "per_object_propagation_only_ms": round(prop_slope, 4), "points": len(n),
            "objects_range": [int(min(n)), int(max(n))]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="cv2.setNumThreads (1 = the one-core figures)")
    ap.add_argument("--bags", nargs="*", default=list(BAGS), choices=list(BAGS))
    ap.add_argument("--label", default="", help="stored in the JSON (e.g. the commit)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "pipeline"),
                    help="output path without extension (.json and .png are written)")
    args = ap.parse_args()
    cv2.setNumThreads(args.threads)
    bags = {name: load(BAGS[name]) for name in args.bags}
    passes: list[dict] = []
    for _ in range(args.repeats):
        rows_by_bag, result = {}, {}
        for name, bag in bags.items():
            floor = floor_pass(bag)
            rows = pipeline_pass(bag)
            rows_by_bag[name] = rows
            result[name] = summarise(rows, floor)
        result["fit"] = per_object_fit(rows_by_bag)
        passes.append(result)

    def med(get: Callable[[dict], float]) -> float:
        return round(float(np.median([get(p) for p in passes])), 4)

    report: dict[str, Any] = {"label": args.label, "threads": args.threads, "repeats": args.repeats}
    for name in bags:
        report[name] = {
            "pipeline_ms_mean": med(lambda p, n=name: p[n]["pipeline_ms_mean"]),
            "floor_ms_median": med(lambda p, n=name: p[n]["floor_ms_median"]),
            "ratio_mean_over_floor": med(lambda p, n=name: p[n]["ratio_mean_over_floor"]),
            "ratio_median_over_floor": med(lambda p, n=name: p[n]["ratio_median_over_floor"]),
            "objects_median": passes[0][name]["objects_median"],
            "stage_ms_mean": {s: med(lambda p, n=name, s=s: p[n]["stage_ms_mean"][s]) for s in STAGES},
            "stage_ms_median_propagation_frames": {
                s: med(lambda p, n=name, s=s: p[n]["stage_ms_median_propagation_frames"][s]) for s in STAGES},
        }
    report["per_object_ms"] = med(lambda p: p["fit"]["per_object_ms"])
    report["per_object_propagation_only_ms"] = med(lambda p: p["fit"]["per_object_propagation_only_ms"])
    report["fit_fixed_ms"] = med(lambda p: p["fit"]["fixed_ms"])
    report["fit_objects_range"] = passes[0]["fit"]["objects_range"]
    report["passes"] = passes
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(report, indent=2))
    print(json.dumps({k: v for k, v in report.items() if k != "passes"}, indent=2))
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
        ax.hlines(report[n]["floor_ms_median"], i - 0.4, i + 0.4, colors="k", linestyles="--")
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
