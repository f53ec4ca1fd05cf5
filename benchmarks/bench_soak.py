"""Soak: the live node over a long looped stream — memory stays flat, every frame is accounted for.

A bundled bag is published in a loop with ever-increasing stamps (and its detections re-stamped) at
twice its camera rate to ``aerotrack-node`` running as its own process; the node's RSS is read from
/proc every 500 frames. At the end the node's /diagnostics must satisfy frames_in = sent and
frames_in = frames_out + dropped + skipped exactly (drops: its drop-oldest queue at 2x real time).

    .venv/bin/python benchmarks/bench_soak.py [--frames 20000] [--bag bags/raw_short.mcap] [--rate-factor 2]
Prints JSON and writes benchmarks/results/soak.json and soak.png.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy

from aerotrack_ros.bag import detections_from_msg, make_detections_msg, open_bag, stamp_to_ns
from aerotrack_ros.bag.names import COMPRESSED_TYPE, IMAGE_TYPE
from aerotrack_ros.messages import MessageFactory
from aerotrack_ros.ros.msgtypes import VISION_DETECTIONS, rclpy_class

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).resolve().parent / "results"
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def load(bag: Path) -> tuple[str, str, list, dict]:
    """(image topic, type, [(stamp, image msg)], {stamp: detections}) from the bag."""
    with open_bag(bag) as r:
        topics = r.list_topics()
        topic = next(t for t, ty in topics.items() if ty in (IMAGE_TYPE, COMPRESSED_TYPE))
        images, dets = [], {}
        for m in r.messages([topic, "/detections"]):
            if m.topic == topic:
                images.append((stamp_to_ns(m.msg.header.stamp), m.msg))
            else:
                s, d = detections_from_msg(m.msg)
                dets[s] = d
    return topic, topics[topic], images, dets


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=20_000)
    ap.add_argument("--bag", default=str(ROOT / "bags" / "raw_short.mcap"))
    ap.add_argument("--rate-factor", type=float, default=2.0, help="publish at this multiple of the camera rate")
    ap.add_argument("--every", type=int, default=500, help="RSS sample period (frames)")
    a = ap.parse_args()
    topic, msgtype, images, dets = load(Path(a.bag))
    period_ns = images[1][0] - images[0][0]
    span = images[-1][0] - images[0][0] + period_ns
    factory = MessageFactory()
    domain = random.randint(1, 101)
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    node = subprocess.Popen([sys.executable, "-m", "aerotrack_ros.ros.node", "--ros-args", "-p", "query:=car, truck, bus",
                             "-p", f"image_topic:={topic}", "-p", "image_qos.reliability:=reliable",
                             "-p", "image_qos.depth:=100", "-p", "diagnostics_period:=0.5",
                             "-p", "recognizer.wait_s:=0.0", "-p", "publish_overlay:=false"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    client = rclpy.create_node("aerotrack_soak", context=ctx)
    diags: list = []
    client.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    img_pub = client.create_publisher(rclpy_class(msgtype), topic, RELIABLE)
    det_pub = client.create_publisher(rclpy_class(VISION_DETECTIONS), "/detections", RELIABLE)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(client)
    deadline = time.monotonic() + 60
    while not (img_pub.get_subscription_count() and det_pub.get_subscription_count()):
        ex.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise SystemExit("the node did not come up")
    samples: list[tuple[int, float]] = []
    dt = period_ns / 1e9 / a.rate_factor
    t0 = time.monotonic()
    for i in range(a.frames):
        loop, k = divmod(i, len(images))
        stamp0, msg = images[k]
        stamp = stamp0 + loop * span
        msg.header.stamp = factory.header(stamp, msg.header.frame_id).stamp
        if stamp0 in dets:
            det_pub.publish(factory.serialize(make_detections_msg(factory.store, dets[stamp0], stamp, "camera"),
                                              VISION_DETECTIONS))
        img_pub.publish(factory.serialize(msg, msgtype))
        if i % a.every == 0:
            samples.append((i, round(rss_mb(node.pid), 1)))
        ex.spin_once(timeout_sec=0)
        sleep = t0 + (i + 1) * dt - time.monotonic()
        if sleep > 0:
            time.sleep(sleep)
    samples.append((a.frames, round(rss_mb(node.pid), 1)))
    deadline = time.monotonic() + 120
    vals: dict[str, str] = {}
    while time.monotonic() < deadline:  # until every frame is out or counted (the queue drained)
        ex.spin_once(timeout_sec=0.1)
        if diags:
            vals = {kv.key: kv.value for kv in diags[-1].status[0].values}
            done = int(vals["frames_out"]) + int(vals["dropped_frames"]) + int(vals["skipped_inputs"])
            if vals["frames_in"] == str(a.frames) and done >= a.frames and vals["queue_depth"] == "0":
                break
    node.send_signal(2)
    node.wait(30)
    client.destroy_node()
    rclpy.shutdown(context=ctx)
    warm = [r for f, r in samples if f >= min(2000, a.frames // 4)]
    growth = (max(warm) - warm[0]) / warm[0] if warm else 0.0
    out = {
        "bag": Path(a.bag).name, "frames_sent": a.frames, "rate_hz": round(1 / dt, 1),
        "frames_in": int(vals.get("frames_in", 0)), "frames_out": int(vals.get("frames_out", 0)),
        "dropped": int(vals.get("dropped_frames", 0)), "skipped": int(vals.get("skipped_inputs", 0)),
        "accounted": int(vals.get("frames_out", 0)) + int(vals.get("dropped_frames", 0))
        + int(vals.get("skipped_inputs", 0)) == int(vals.get("frames_in", -1)) == a.frames,
        "rss_mb_first": samples[0][1], "rss_mb_after_warmup": warm[0] if warm else None,
        "rss_mb_max_after_warmup": max(warm) if warm else None,
        "rss_growth_after_warmup": round(growth, 4), "flat": growth <= 0.05,
        "wall_s": round(time.monotonic() - t0, 1), "samples": samples,
        "load_avg": os.getloadavg(),
    }
    print(json.dumps({k: v for k, v in out.items() if k != "samples"}, indent=1))
    OUT.mkdir(exist_ok=True)
    (OUT / "soak.json").write_text(json.dumps(out, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot([f for f, _ in samples], [r for _, r in samples], marker=".")
    ax.set_xlabel("frames sent")
    ax.set_ylabel("node RSS (MB)")
    ax.set_title(f"soak: {a.frames} frames at {1 / dt:.0f} Hz; growth after warm-up {100 * growth:.1f} %; "
                 f"in {out['frames_in']} = out {out['frames_out']} + dropped {out['dropped']} + skipped {out['skipped']}",
                 fontsize=8)
    ax.set_ylim(bottom=0)
    fig.tight_layout()
    fig.savefig(OUT / "soak.png", dpi=120)


if __name__ == "__main__":
    main()
