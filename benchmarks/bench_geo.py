"""Cost of the geo-referenced track outputs per frame against the number of tracks (issue 24: <= 0.5 ms at 60).

A frame of a 640x512 stream holds ``n`` car-sized masks (22 x 10 px); the stage has a fix and an attitude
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

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_geo.py   → prints JSON, writes
benchmarks/results/geo.{json,png}.
"""

from __future__ import annotations

import json
import math
import os
import sys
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
from aerotrack_ros.geo_encode import geo_tracks_cdr, geojson_cdr
from aerotrack_ros.geo_frames import (
    GEO_TRACKS_TYPE,
    GEOJSON_TYPE,
    geo_tracks_msg,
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
    crop = np.ones((10, 22), bool)
    xy = rng.uniform([0, 0], [W - 22, H - 10], (n, 2))
    out = []
    for k in range(FRAMES):
        insts = []
        for i, (x, y) in enumerate(xy + k * np.array([0.6, 0.2])):
            m = CropMask.from_crop(crop, int(x) % (W - 22), int(y) % (H - 10), (H, W))
            insts.append(Instance(i + 1, i + 1, "car", 0.9, m, m.box))
        out.append(FrameResult(k, k * 33_333_333, "camera", (H, W), k % 25 == 0, k // 25, insts))
    return out


def stage() -> GeoStage:
    s = GeoStage(GeoConfig(fix_topic="f", attitude_topic="a", mount_rpy_deg=(0.0, 60.0, 0.0), ground_altitude=400.0))
    for k in range(-5, FRAMES + 5):
        t = k * 33_333_333 + 16_000_000
        s.inputs.fix.add(t, [47.0 + k * 1e-6, 8.0, 500.0, math.nan, math.nan, math.nan])
        s.inputs.attitude.add(t, matrix_quat(rpy_matrix(0.0, 0.0, 0.3 + 1e-3 * k)))
    return s


def measure(n: int) -> dict[str, float]:
    rng = np.random.default_rng(n)
    fr = frames(n, rng)
    f = MessageFactory()
    encoded = [dict(zip([i.global_id for i in r.instances], rle.encode_many([i.mask for i in r.instances]),
                        strict=True)) for r in fr]
    best: dict[str, list[float]] = {}

    def messages(item: tuple, g: GeoFrame) -> None:
        geo_tracks_cdr(g)
        geojson_cdr(geojson_text(g))

    def instances_msg(item: tuple, g: GeoFrame) -> None:
        f.instances_cdr(*item)

    def via_rosbags(item: tuple, g: GeoFrame) -> None:
        f.serialize(geo_tracks_msg(f, g), GEO_TRACKS_TYPE)
        f.serialize(f.store.types[GEOJSON_TYPE](geojson=geojson_reference(g)), GEOJSON_TYPE)

    for _ in range(PASSES):
        compute = stage().compute
        # per frame: the core, then the three ways of writing its messages (timing.time_steps, gc off)
        geo, wall, cpu = time_steps(zip(fr, encoded, strict=True), lambda item, c=compute: c(item[0], INFO),
                                    messages, instances_msg, via_rosbags)
        assert all(len(g.tracks) == n for g in geo)
        for key, vals in (("core_ms", wall[:, 0]), ("core_cpu_ms", cpu[:, 0]), ("messages_ms", wall[:, 1]),
                          ("messages_rosbags_ms", wall[:, 3]), ("instances_msg_ms", wall[:, 2])):
            best.setdefault(key, []).append(float(np.median(vals)))
    out = {k: round(min(v), 4) for k, v in best.items()}
    out["total_ms"] = round(out["core_ms"] + out["messages_ms"], 4)
    out["core_vs_instances_msg"] = round(out["core_ms"] / out["instances_msg_ms"], 3)
    out["messages_speedup_vs_rosbags"] = round(out["messages_rosbags_ms"] / out["messages_ms"], 2)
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


def main() -> int:
    op0 = numpy_op_us()
    load0 = os.getloadavg()[0]
    rows = {n: measure(n) for n in COUNTS}
    op = min(op0, numpy_op_us())  # before and after the run: the faster (the host's own speed, less its load)
    for r in rows.values():
        r["core_in_numpy_ops"] = round(1e3 * r["core_ms"] / op)
    doc = {"frames": FRAMES, "passes": PASSES, "budget_ms_at_60": BUDGET_MS, "per_tracks": rows,
           "at_60": rows[60], "core_within_budget_at_60": rows[60]["core_ms"] <= BUDGET_MS,
           "load_average_1min": round(os.getloadavg()[0], 2), "load_average_1min_start": round(load0, 2), "cpus": os.cpu_count(), "numpy_add10_us": op}
    print(json.dumps(doc, indent=2))
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "geo.json").write_text(json.dumps(doc, indent=2) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    x = list(rows)
    for key, label in (("core_ms", "geo core (GeoStage.compute)"), ("messages_ms", "geo messages (geo + geojson, CDR)"),
                       ("messages_rosbags_ms", "the same via rosbags + json.dumps"),
                       ("instances_msg_ms", "~/instances message (for scale)")):
        ax.plot(x, [rows[n][key] for n in x], marker="o", label=label)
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
