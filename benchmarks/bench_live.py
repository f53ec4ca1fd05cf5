"""Live node at the camera's rate: ``aerotrack-play`` (30 Hz, sensor-data QoS as a camera), ``aerotrack-node`` and
``aerotrack-record`` as three processes on this machine; the share of the bag's frames the node publishes.

    .venv/bin/python benchmarks/bench_live.py [--bag bags/light_pan.mcap] [--runs 2]
Prints JSON and writes benchmarks/results/live.json and live.png.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from scenes import check_params  # (this folder: the script's own)

from aerotrack_ros.bag import open_bag
from aerotrack_ros.bag.names import IMAGE_TYPES

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).resolve().parent / "results"


def one_run(bag: Path, tmp: Path, extra: list[str]) -> dict:
    domain = random.randint(1, 101)
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONUNBUFFERED": "1"}
    with open_bag(bag) as r:
        topics = r.list_topics()
        image = next(t for t, ty in topics.items() if ty in IMAGE_TYPES)
        n = r.message_count(image)
    py = [sys.executable, "-m"]
    node = subprocess.Popen([*py, "aerotrack_ros.ros.node", "--ros-args", "-p", f"image_topic:={image}",
                             "-p", "publish_overlay:=false", *extra], cwd=ROOT, env=env,
                            stdout=open(tmp / "node.log", "w"), stderr=subprocess.STDOUT)  # noqa: SIM115
    rec = subprocess.Popen([*py, "aerotrack_ros.ros.record", "-o", str(tmp / "rec.mcap"), "/aerotrack/instances",
                            "--reliable", "--overwrite"], cwd=ROOT, env=env,
                           stdout=open(tmp / "rec.log", "w"), stderr=subprocess.STDOUT)  # noqa: SIM115
    time.sleep(3)  # the node and recorder come up (play then waits for its subscribers itself)
    t0 = time.monotonic()
    play = subprocess.run([*py, "aerotrack_ros.ros.play", str(bag), "--wait-subscribers", "30", "--settle", "3"],
                          check=False, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.monotonic() - t0
    time.sleep(3)  # the last frames through the node and into the recorder
    for p in (rec, node):
        p.send_signal(signal.SIGINT)
        p.wait(30)
    with open_bag(tmp / "rec.mcap") as r:
        out = r.message_count("/aerotrack/instances") or 0
    return {"frames": n, "published": out, "share": round(out / n, 4), "play_rc": play.returncode,
            "play_wall_s": round(wall, 1)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bag", default=str(ROOT / "bags" / "light_pan.mcap"))
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("-p", dest="params", action="append", default=[], help="extra node parameter name:=value")
    a = ap.parse_args()
    check_params(a.params)  # a bad -p: one line, before any run
    extra = [x for p in a.params for x in ("-p", p)]
    runs = []
    for _ in range(a.runs):
        with tempfile.TemporaryDirectory() as tmp:
            runs.append(one_run(Path(a.bag), Path(tmp), extra))
    res = {"bag": Path(a.bag).name, "runs": runs, "min_share": min(r["share"] for r in runs),
           "load_avg": os.getloadavg(), "cpus": os.cpu_count()}
    print(json.dumps(res, indent=1))
    OUT.mkdir(exist_ok=True)
    (OUT / "live.json").write_text(json.dumps(res, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3))
    ax.bar(range(len(runs)), [100 * r["share"] for r in runs])
    ax.axhline(99, ls="--", c="k", lw=0.8)
    ax.set_ylim(0, 105)
    ax.set_xlabel("run")
    ax.set_ylabel("% of frames published")
    ax.set_title(f"live node + play + record, {res['bag']} at 30 Hz", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "live.png", dpi=120)


if __name__ == "__main__":
    main()
