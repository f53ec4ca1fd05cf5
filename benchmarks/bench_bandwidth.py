"""Bandwidth of every output topic at a 30 Hz camera, to budget a radio link to a ground station.

Each bag goes through ``aerotrack-replay`` (the node's own frame path, so the same bytes a live node
publishes); the serialised (CDR) size of every message of each output channel of the output MCAP is
summed and divided by the stream's duration at 30 frames/s. The overlays follow ``overlay_max_rate``
(default 5 Hz); their every-frame cost is also given (mean size x 30). The input camera topic of the
bag is listed for comparison. Sweeps on the first frames of the first bag: JPEG quality of
``~/overlay/compressed`` and ``annotations_simplify_px`` of ``~/annotations`` (mean message bytes).

    .venv/bin/python benchmarks/bench_bandwidth.py [--bags bags/light_pan.mcap bags/dense.mcap] [--sweep-frames 60]
Prints JSON and writes benchmarks/results/bandwidth.json and bandwidth.png.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
from pathlib import Path

import numpy as np

from aerotrack_ros.bag import open_bag
from aerotrack_ros.cli.replay import main as replay_main

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).resolve().parent / "results"
FPS = 30.0


def replay(bag: Path, out: Path, *params: str, frames: int = 0) -> None:
    args = [str(bag), "-o", str(out), "--ytvis", str(out.with_suffix(".json")), "--no-progress"]
    args += ["--max-frames", str(frames)] if frames else []
    with contextlib.redirect_stdout(io.StringIO()):
        code = replay_main(args + [a for p in params for a in ("-p", p)])
    if code not in (0, 4):
        raise SystemExit(f"replay of {bag} failed with exit code {code}")


def sizes(path: Path) -> tuple[dict[str, list[int]], dict[str, str]]:
    with open_bag(path) as r:
        topics = r.list_topics()
        out: dict[str, list[int]] = {t: [] for t in topics}
        for m in r.messages(decode=False):
            out[m.topic].append(len(m.data))
    return out, topics


def measure(bag: Path, tmp: Path) -> dict[str, object]:
    out = tmp / f"{bag.stem}.mcap"
    replay(bag, out)
    per, types = sizes(out)
    inputs, in_types = sizes(bag)
    frames = len(per["/aerotrack/instances"])
    seconds = frames / FPS
    rows: dict[str, dict[str, object]] = {}
    image_in = next(t for t, ty in in_types.items() if ty.startswith("sensor_msgs/msg/"))
    for topic, n in [*per.items(), (f"{image_in} (input)", inputs[image_in])]:
        if not n:
            continue
        a = np.asarray(n, dtype=np.float64)
        rows[topic] = {
            "type": types.get(topic, in_types[image_in]), "messages": len(n), "hz": round(len(n) / seconds, 2),
            "mean_bytes": round(float(a.mean())), "p95_bytes": round(float(np.percentile(a, 95))),
            "bytes_per_s": round(float(a.sum()) / seconds), "kbit_per_s": round(8 * float(a.sum()) / seconds / 1e3, 1),
        }
        if "overlay" in topic:
            rows[topic]["kbit_per_s_every_frame"] = round(8 * float(a.mean()) * FPS / 1e3, 1)
    with open_bag(out) as r:
        insts = [m.msg for m in r.messages(["/aerotrack/instances"])]
    return {"bag": str(bag.relative_to(ROOT)), "frames": frames, "size": f"{insts[0].image_width}x{insts[0].image_height}",
            "instances_per_frame": round(float(np.mean([len(m.instances) for m in insts])), 1), "topics": rows}


def jpeg_sweep(bag: Path, tmp: Path, frames: int) -> dict[str, float]:
    out: dict[str, float] = {}
    for q in (30, 50, 80, 95):
        path = tmp / f"q{q}.mcap"
        replay(bag, path, f"overlay_jpeg_quality:={q}", "overlay_max_rate:=0", frames=frames)
        n = sizes(path)[0]["/aerotrack/overlay/compressed"]
        out[str(q)] = round(float(np.mean(n)))
    return out


def simplify_sweep(bag: Path, tmp: Path, frames: int) -> dict[str, float]:
    out: dict[str, float] = {}
    for eps in (0.0, 0.5, 1.0, 2.0):
        path = tmp / f"e{eps}.mcap"
        replay(bag, path, f"annotations_simplify_px:={eps}", frames=frames)
        out[str(eps)] = round(float(np.mean(sizes(path)[0]["/aerotrack/annotations"])))
    return out


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    topics = [t for t in results[0]["topics"] if t != "/diagnostics"]
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(topics) + 1.5))
    y = np.arange(len(topics))
    for k, res in enumerate(results):
        vals = [res["topics"].get(t, {}).get("kbit_per_s", 0) for t in topics]
        ax.barh(y + 0.4 * k - 0.2, vals, height=0.4, label=f"{res['bag']} ({res['instances_per_frame']} inst/frame)")
    ax.set_yticks(y, [t.replace("/aerotrack/", "~/") for t in topics])
    ax.set_xscale("log")
    ax.set_xlabel("kbit/s at a 30 Hz camera (overlays at overlay_max_rate 5 Hz)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bags", nargs="+", default=[str(ROOT / "bags" / "light_pan.mcap"), str(ROOT / "bags" / "dense.mcap")])
    ap.add_argument("--sweep-frames", type=int, default=60)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        results = [measure(Path(b).resolve(), tmp) for b in args.bags]
        sweep = jpeg_sweep(Path(args.bags[0]).resolve(), tmp, args.sweep_frames)
        simplify = simplify_sweep(Path(args.bags[0]).resolve(), tmp, args.sweep_frames)
    doc = {"fps": FPS, "results": results, "overlay_jpeg_bytes_by_quality": {"bag": results[0]["bag"], **sweep},
           "annotations_bytes_by_simplify_px": {"bag": results[0]["bag"], **simplify}}
    OUT.mkdir(exist_ok=True)
    (OUT / "bandwidth.json").write_text(json.dumps(doc, indent=2) + "\n")
    plot(results, OUT / "bandwidth.png")
    print(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
