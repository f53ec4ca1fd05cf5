"""Cost of the geo-referenced track outputs per frame against the number of tracks (issue 24: core + both
messages <= 0.5 ms at 60).

A frame of a 640x512 stream holds ``n`` car-sized masks (8-13 x 16-27 px, each its own); the stage has a fix and an attitude
sample every 33 ms (interpolated), an oblique camera (30° off nadir) at 100 m. Measured per frame:
``core`` = GeoStage.compute (wall time; ``core_cpu`` its thread CPU time, less sensitive to a busy host) (contact points, undistortion, ground projection with covariance Jacobians,
WGS84, pose interpolation, velocity), ``messages`` = ~/tracks/geo + ~/tracks/geojson as the frame path
writes them (CDR bytes straight from the frame: ``geo_encode``), ``messages_rosbags`` = the same bytes the
older way (message objects built and serialised by rosbags, GeoJSON text through ``json.dumps`` of a
document); and, for scale in the same run, the frame's ~/instances message (CDR bytes, as the frame path writes it) that
the frame path publishes anyway. Per frame, the median of the fastest of 3 passes counts (shared host); the
timing loop is benchmarks/timing.py's (shared with bench_lia: the garbage collector off while timing).
The geo core is a fixed number of small numpy operations, so its cost scales with the host's per-call
overhead: the run also times one 10-element numpy add (``numpy_add10_us``, the faster of before and
after the run) and reports the core's
cost in those units (``core_in_numpy_ops``), comparable across hosts.

``--ab REV`` also times git revision REV's geo code (imported under other module names) on the same frames,
alternating with this tree's frame by frame: ``previous_*_ms``, ``*_speedup_vs_previous`` (per pass the ratio
of the medians, the median over the passes) and ``vs_previous`` (the largest differences of the outputs, and
whether REV's encoders write the same bytes for this tree's frames).

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_geo.py [--ab REV]  → prints JSON, writes
benchmarks/results/geo.{json,png} (``--counts`` other than the default: printed only).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from timing import time_steps

from aerotrack_ros import rle
from aerotrack_ros.core.types import CropMask, FrameResult, Instance
from aerotrack_ros.geo.config import GeoConfig
from aerotrack_ros.geo.rotations import matrix_quat, rpy_matrix
from aerotrack_ros.geo.stage import GeoFrame, GeoStage
from aerotrack_ros.geo_encode import geo_tracks_cdr
from aerotrack_ros.geo_frames import (
    GEO_TRACKS_TYPE,
    GEOJSON_TYPE,
    geo_tracks_msg,
    geojson_message,
    geojson_reference,
    geojson_text,
)
from aerotrack_ros.messages import MessageFactory

H, W = 512, 640
FRAMES, PASSES = 150, 3
COUNTS = (1, 10, 30, 60, 120)
BUDGET_MS = 0.5
INFO = SimpleNamespace(k=[500.0, 0, 320.0, 0, 500.0, 256.0, 0, 0, 1], d=[-0.1, 0.01, 0, 0, 0],
                       distortion_model="plumb_bob", width=W, height=H)


def frames(n: int, rng: np.random.Generator) -> list[FrameResult]:
    """``n`` tracks moving across the image, each with its own car-sized mask (8-13 x 16-27 px, a segmenter's
    ragged outline: 85 % of its box)."""
    crops = [rng.random((int(rng.integers(8, 14)), int(rng.integers(16, 28)))) < 0.85 for _ in range(n)]
    xy = rng.uniform([0, 0], [W - 28, H - 14], (n, 2))
    out = []
    for k in range(FRAMES):
        insts = []
        for i, (x, y) in enumerate(xy + k * np.array([0.6, 0.2])):
            m = CropMask.from_crop(crops[i], int(x) % (W - 28), int(y) % (H - 14), (H, W))
            insts.append(Instance(i + 1, i + 1, "car", 0.9, m, m.box))
        out.append(FrameResult(k, k * 33_333_333, "camera", (H, W), k % 25 == 0, k // 25, insts))
    return out


def stage(mod: SimpleNamespace | None = None) -> GeoStage:
    """The benchmark's stream state: this tree's GeoStage, or ``mod``'s (an earlier revision, ``--ab``)."""
    cfg_t, stage_t, rot = ((mod.config.GeoConfig, mod.stage.GeoStage, mod.rotations) if mod is not None else
                           (GeoConfig, GeoStage, SimpleNamespace(matrix_quat=matrix_quat, rpy_matrix=rpy_matrix)))
    s = stage_t(cfg_t(fix_topic="f", attitude_topic="a", mount_rpy_deg=(0.0, 60.0, 0.0), ground_altitude=400.0))
    for k in range(-5, FRAMES + 5):
        t = k * 33_333_333 + 16_000_000
        s.inputs.fix.add(t, [47.0 + k * 1e-6, 8.0, 500.0, math.nan, math.nan, math.nan])
        s.inputs.attitude.add(t, rot.matrix_quat(rot.rpy_matrix(0.0, 0.0, 0.3 + 1e-3 * k)))
    return s


def load_revision(rev: str) -> SimpleNamespace:
    """The geo code of git revision ``rev`` (aerotrack_ros/geo/, geo_encode.py, geo_frames.py), imported under
    other names next to this tree's, to time both in one process (``--ab REV``)."""
    repo = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str:
        run = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, check=False)
        if run.returncode:
            last = (run.stderr.strip().splitlines() or ["?"])[-1]
            raise SystemExit(f"bench_geo: --ab {rev}: git {args[0]} failed: {last}")
        return run.stdout

    root = Path(tempfile.mkdtemp(prefix="bench_geo_ab_"))
    (root / "_ab_geo").mkdir()
    for path in git("ls-tree", "--name-only", rev, "aerotrack_ros/geo/").split():
        (root / "_ab_geo" / Path(path).name).write_text(git("show", f"{rev}:{path}"))
    for name in ("geo_encode", "geo_frames"):
        text = git("show", f"{rev}:aerotrack_ros/{name}.py")
        text = text.replace("aerotrack_ros.geo.", "_ab_geo.").replace("aerotrack_ros.geo_encode", "_ab_geo_encode")
        (root / f"_ab_{name}.py").write_text(text)
    sys.path.insert(0, str(root))
    mods = {m: importlib.import_module(f"_ab_geo.{m}") for m in ("config", "stage", "rotations")}
    return SimpleNamespace(rev=git("rev-parse", "--short", rev).strip(), encode=importlib.import_module("_ab_geo_encode"),
                           frames=importlib.import_module("_ab_geo_frames"), **mods)


def compare(new: list[GeoFrame], old: list[object], prev: SimpleNamespace) -> dict[str, float]:
    """How far this tree's geo frames are from ``prev``'s on the same input (largest differences), and whether
    ``prev``'s encoders write the same bytes / text for this tree's frames."""
    diff = {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0, "covariance_rel": 0.0, "velocity_mps": 0.0}
    same_msgs = True
    for g, o in zip(new, old, strict=True):
        assert g.ids == o.ids and g.labels == o.labels and (g.velocity_valid == o.velocity_valid).all()
        for key, a, b in (("lat_deg", g.lat, o.lat), ("lon_deg", g.lon, o.lon), ("alt_m", g.alt, o.alt)):
            diff[key] = max(diff[key], float(np.abs(a - b).max(initial=0.0)))
        rel = np.abs(g.covariance - o.covariance) / np.abs(o.covariance).max(axis=(1, 2), keepdims=True)
        diff["covariance_rel"] = max(diff["covariance_rel"], float(rel.max(initial=0.0)))
        ok = g.velocity_valid
        diff["velocity_mps"] = max(diff["velocity_mps"], float(np.abs(g.velocity[ok] - o.velocity[ok]).max(initial=0.0)))
        same_msgs &= prev.encode.geo_tracks_cdr(g) == geo_tracks_cdr(g) and prev.frames.geojson_text(g) == geojson_text(g)
    return {**{k: float(f"{v:.3g}") for k, v in diff.items()}, "same_message_bytes_as_previous_encoders": same_msgs}


def measure(n: int, prev: SimpleNamespace | None = None) -> dict[str, float]:
    rng = np.random.default_rng(n)
    fr = frames(n, rng)
    f = MessageFactory()
    encoded = [dict(zip([i.global_id for i in r.instances], rle.encode_many([i.mask for i in r.instances]),
                        strict=True)) for r in fr]
    best: dict[str, list[float]] = {}
    prev_out: list[object] = []

    def messages(item: tuple, g: GeoFrame) -> None:
        geo_tracks_cdr(g)
        geojson_message(g)

    def instances_msg(item: tuple, g: GeoFrame) -> None:
        f.instances_cdr(*item)

    def via_rosbags(item: tuple, g: GeoFrame) -> None:
        f.serialize(geo_tracks_msg(f, g), GEO_TRACKS_TYPE)
        f.serialize(f.store.types[GEOJSON_TYPE](geojson=geojson_reference(g)), GEOJSON_TYPE)

    steps = [messages, instances_msg, via_rosbags]
    keys = [("core_ms", 0), ("messages_ms", 1), ("instances_msg_ms", 2), ("messages_rosbags_ms", 3)]
    if prev is not None:  # the earlier revision's core and messages, alternating with ours frame by frame
        def prev_core(item: tuple, g: GeoFrame) -> None:
            prev_out.append(prev_compute(item[0], INFO))

        def prev_messages(item: tuple, g: GeoFrame) -> None:
            o = prev_out[-1]
            prev.encode.geo_tracks_cdr(o)
            prev.encode.geojson_cdr(prev.frames.geojson_text(o))

        steps += [prev_core, prev_messages]
        keys += [("previous_core_ms", 4), ("previous_messages_ms", 5)]
    for _ in range(PASSES):
        compute = stage().compute
        prev_compute = stage(prev).compute if prev is not None else None
        prev_out.clear()
        # per frame: the core, then the ways of writing its messages (timing.time_steps, gc off)
        geo, wall, cpu = time_steps(zip(fr, encoded, strict=True), lambda item, c=compute: c(item[0], INFO), *steps)
        assert all(len(g.tracks) == n for g in geo)
        best.setdefault("core_cpu_ms", []).append(float(np.median(cpu[:, 0])))
        for key, col in keys:
            best.setdefault(key, []).append(float(np.median(wall[:, col])))
    out = {k: round(min(v), 4) for k, v in best.items()}
    out["total_ms"] = round(out["core_ms"] + out["messages_ms"], 4)
    out["core_vs_instances_msg"] = round(out["core_ms"] / out["instances_msg_ms"], 3)
    out["messages_speedup_vs_rosbags"] = round(out["messages_rosbags_ms"] / out["messages_ms"], 2)
    if prev is not None:
        out["previous_total_ms"] = round(out["previous_core_ms"] + out["previous_messages_ms"], 4)
        # per pass the ratio of the medians (both timed in the same frames), then the median over the passes
        for name, a, b in (("core", "previous_core_ms", "core_ms"), ("messages", "previous_messages_ms", "messages_ms")):
            out[f"{name}_speedup_vs_previous"] = round(float(np.median(np.divide(best[a], best[b]))), 2)
        tot = np.add(best["previous_core_ms"], best["previous_messages_ms"]) / np.add(best["core_ms"], best["messages_ms"])
        out["total_speedup_vs_previous"] = round(float(np.median(tot)), 2)
        out["vs_previous"] = compare(geo, prev_out, prev)
    return out


def numpy_op_us() -> float:
    """Host speed reference measured in the same run: one 10-element numpy add, µs (fastest of 5)."""
    a = np.ones(10)
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(20_000):
            a + a
        best = min(best, (time.perf_counter() - t0) / 20_000 * 1e6)
    return round(best, 3)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ab", metavar="REV", help="also time git revision REV's geo code, alternating frame by frame")
    ap.add_argument("--counts", default=",".join(map(str, COUNTS)), help="tracks per frame (comma separated; 60 needed)")
    args = ap.parse_args(argv)
    prev = load_revision(args.ab) if args.ab else None
    counts = [int(v) for v in args.counts.split(",")]
    op0 = numpy_op_us()
    load0 = os.getloadavg()[0]
    rows = {n: measure(n, prev) for n in counts}
    op = min(op0, numpy_op_us())  # before and after the run: the faster (the host's own speed, less its load)
    for r in rows.values():
        r["core_in_numpy_ops"] = round(1e3 * r["core_ms"] / op)
        r["total_in_numpy_ops"] = round(1e3 * r["total_ms"] / op)
    doc = {"frames": FRAMES, "passes": PASSES, "budget_ms_at_60": BUDGET_MS, "per_tracks": rows,
           "at_60": rows[60], "total_within_budget_at_60": rows[60]["total_ms"] <= BUDGET_MS,
           "previous_revision": prev.rev if prev is not None else None,
           "load_average_1min": round(os.getloadavg()[0], 2), "load_average_1min_start": round(load0, 2),
           "cpus": os.cpu_count(), "numpy_add10_us": op}
    print(json.dumps(doc, indent=2))
    if tuple(counts) != COUNTS:
        return 0  # a partial run: printed only (the results files keep the full one)
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "geo.json").write_text(json.dumps(doc, indent=2) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    x = list(rows)
    curves = [("total_ms", "geo total (core + messages)", "-"), ("core_ms", "geo core (GeoStage.compute)", "-"),
              ("messages_ms", "geo messages (geo + geojson, CDR)", "-"),
              ("messages_rosbags_ms", "the messages via rosbags + json.dumps", ":"),
              ("instances_msg_ms", "~/instances message (for scale)", ":")]
    if prev is not None:
        curves.append(("previous_total_ms", f"geo total, previous code ({prev.rev})", "--"))
    for key, label, ls in curves:
        ax.plot(x, [rows[n][key] for n in x], marker="o", ls=ls, label=label)
    ax.axhline(BUDGET_MS, color="red", ls="--", lw=1, label="0.5 ms budget")
    ax.set_xlabel("tracks per frame")
    ax.set_ylabel("ms per frame (median)")
    ax.set_title("Geo-referenced tracks: cost per frame")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(res / "geo.png", dpi=100)
    return 0


if __name__ == "__main__":
    sys.exit(main())
