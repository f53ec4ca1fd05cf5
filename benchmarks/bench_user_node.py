"""The live node with every output topic subscribed, as users run it, against the decode + DIS floor.

Three processes on this machine, as in ``bench_live.py``: ``aerotrack-play`` at 30 Hz (sensor-data QoS, as a
camera), ``aerotrack-node`` (defaults: every output built while subscribed, overlays at 5 Hz) and
``aerotrack-record`` subscribed to every output topic. Measured: the share of the bag's frames the node
published (``/aerotrack/instances`` recorded), and the node's CPU time (user + sys of all its threads, from
``/proc``) from just before the first frame to just after the last one was published, per frame published
— over the
floor's CPU per frame (``bench_user_replay.py --floor``: decode + gray + DIS, the loop only) measured in
the same run, alternating with the node runs.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_user_node.py [--runs 2] [--bags dense gen_dense]
Prints JSON and writes benchmarks/results/user_node.json and user_node.png.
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

from bench_user_replay import BUNDLED, GENERATED, bench_bags

from aerotrack_ros.bag import open_bag
from aerotrack_ros.bag.names import IMAGE_TYPES

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).resolve().parent / "results"
TOPICS = ["/aerotrack/instances", "/aerotrack/detections", "/aerotrack/tracks", "/aerotrack/label_image",
          "/aerotrack/overlay", "/aerotrack/overlay/compressed", "/aerotrack/annotations", "/diagnostics"]


def cpu_s(pid: int) -> float:
    """User + sys seconds of process ``pid`` (all threads) so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def floor_ms(bag: Path) -> float:
    r = subprocess.run([sys.executable, str(Path(__file__).with_name("bench_user_replay.py")), "--floor", str(bag)],
                       cwd=ROOT, check=True, capture_output=True, text=True)
    d = json.loads(r.stdout)
    return 1e3 * d["loop_cpu_s"] / d["frames"]


def one_run(bag: Path, tmp: Path) -> dict:
    env = {**os.environ, "ROS_DOMAIN_ID": str(random.randint(1, 101)), "PYTHONUNBUFFERED": "1"}
    with open_bag(bag) as r:
        image = next(t for t, ty in r.list_topics().items() if ty in IMAGE_TYPES)
        n = r.message_count(image)
    py = [sys.executable, "-m"]
    node = subprocess.Popen([*py, "aerotrack_ros.ros.node", "--ros-args", "-p", f"image_topic:={image}"], cwd=ROOT,
                            env=env, stdout=open(tmp / "node.log", "w"), stderr=subprocess.STDOUT)  # noqa: SIM115
    rec = subprocess.Popen([*py, "aerotrack_ros.ros.record", "-o", str(tmp / "rec.mcap"), *TOPICS, "--overwrite",
                            "--wait", "20"], cwd=ROOT, env=env,
                           stdout=open(tmp / "rec.log", "w"), stderr=subprocess.STDOUT)  # noqa: SIM115
    time.sleep(6)  # node and recorder up, every topic subscribed
    play = subprocess.Popen([*py, "aerotrack_ros.ros.play", str(bag), "--wait-subscribers", "30", "--settle", "3"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    c0, t0 = cpu_s(node.pid), time.monotonic()
    play_out, _ = play.communicate(timeout=600)
    time.sleep(2)  # the last frames through the node
    c1, wall = cpu_s(node.pid), time.monotonic() - t0
    for p in (rec, node):
        p.send_signal(signal.SIGINT)
        p.wait(60)
    with open_bag(tmp / "rec.mcap") as r:
        counts = {t: r.message_count(t) or 0 for t in TOPICS}
        diag = [m.msg for m in r.messages(["/diagnostics"])]
    last = {kv.key: kv.value for kv in diag[-1].status[0].values} if diag else {}
    out = max(1, counts[TOPICS[0]])
    return {"frames": n, "published": counts[TOPICS[0]], "share": round(counts[TOPICS[0]] / n, 4),
            "recorded": counts, "node_cpu_s": round(c1 - c0, 3), "node_cpu_ms_per_frame": round(1e3 * (c1 - c0) / out, 2),
            "last_diagnostics": {k: v for k, v in last.items() if k.startswith(("frames_", "dropped", "skipped"))},
            "play_rc": play.returncode, "window_s": round(wall, 1), "play_tail": play_out.strip()[-200:]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--bags", nargs="*", default=["dense", "gen_dense"], choices=[*BUNDLED, *GENERATED])
    ap.add_argument("--label", default="")
    a = ap.parse_args()
    res: dict = {"label": a.label, "cpus": os.cpu_count(), "rate_hz": 30, "bags": {}}
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        bags = bench_bags(a.bags, tmp)
        for name, bag in bags.items():
            runs, floors = [], []
            for _ in range(a.runs):
                floors.append(floor_ms(bag))
                d = tmp / f"{name}_run{len(runs)}"
                d.mkdir()
                runs.append(one_run(bag, d))
            fl = min(floors)
            res["bags"][name] = {
                "runs": runs, "floor_ms_per_frame": [round(f, 2) for f in floors],
                "min_share": min(r["share"] for r in runs),
                "cpu_ratio": round(min(r["node_cpu_ms_per_frame"] for r in runs) / fl, 3),
                "cpu_ratio_per_run": [round(r["node_cpu_ms_per_frame"] / f, 3) for r, f in zip(runs, floors, strict=True)],
            }
    res["load_avg"] = os.getloadavg()
    OUT.mkdir(exist_ok=True)
    (OUT / "user_node.json").write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(res["bags"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.4))
    a1.bar(names, [res["bags"][n]["cpu_ratio"] for n in names], color="#4477aa")
    a1.axhline(2.5, ls="--", c="k", lw=0.8)
    a1.set_ylabel("node CPU per frame / floor")
    a2.bar(names, [100 * res["bags"][n]["min_share"] for n in names], color="#228833")
    a2.axhline(99, ls="--", c="k", lw=0.8)
    a2.set_ylim(0, 105)
    a2.set_ylabel("% of frames published (worst run)")
    fig.suptitle("live node, every output subscribed, play + record at 30 Hz on the same cores", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "user_node.png", dpi=110)


if __name__ == "__main__":
    main()
