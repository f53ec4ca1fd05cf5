"""Node overhead per frame outside the model calls, and stamp-to-publish latency (640x512, 50 instances).

Stages timed on the node's own code path (worker.FrameWorker): deserialise the Image CDR (rosbags),
convert to RGB, engine bookkeeping (LIA) with a box-mask stub Segmenter (no model), RLE-encode 50
masks, build + serialise InstanceArray and the mono16 label image (MessageFactory), publish raw
bytes (rclpy). Also compares serialising the InstanceArray through rclpy message objects.
Then the live node in-process (run_node) gets 640x512 images at 30 Hz stamped with the wall clock;
a subscriber in the same process measures stamp → instances received.

    .venv/bin/python benchmarks/bench_node.py [--frames 200]
Prints JSON and writes benchmarks/results/node.json and node.png.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from aerotrack_msgs.msg import DetectionArray, Instance, InstanceArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

from aerotrack_ros.bag import image_to_rgb, make_image_msg
from aerotrack_ros.core.types import Detection
from aerotrack_ros.messages import IMAGE_TYPE, INSTANCES_TYPE, MessageFactory, encode_instances
from aerotrack_ros.pipeline import build_pipeline
from aerotrack_ros.ros.node import run_node

H, W, N_INST = 512, 640, 50
OUT = Path(__file__).resolve().parent / "results"
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class BoxSegmenter:
    """No model: every prompt's mask is its box (so only the node's own work is timed)."""

    def __init__(self) -> None:
        self._masks: dict[int, np.ndarray] = {}

    @property
    def state_frames(self) -> int:
        return 1

    def reset(self) -> None:
        self._masks = {}

    def start(self, image: np.ndarray, prompts: list[Detection]) -> dict[int, np.ndarray]:
        self._masks = {}
        for j, p in enumerate(prompts):
            m = np.zeros(image.shape[:2], bool)
            x1, y1, x2, y2 = (round(v) for v in p.box)
            m[y1:y2, x1:x2] = True
            self._masks[j + 1] = m
        return dict(self._masks)

    def track(self, image: np.ndarray) -> dict[int, np.ndarray]:
        return dict(self._masks)


def boxes(rng: np.random.Generator) -> list[Detection]:
    out = []
    for k in range(N_INST):
        x, y = (k % 10) * 62 + 5, (k // 10) * 100 + 5
        w, h = int(rng.integers(15, 55)), int(rng.integers(15, 90))
        out.append(Detection((float(x), float(y), float(x + w), float(y + h)), "car", 0.9))
    return out


def pct(a: list[float]) -> dict[str, float]:
    v = np.array(a) * 1e3
    return {"p50_ms": round(float(np.percentile(v, 50)), 3), "p99_ms": round(float(np.percentile(v, 99)), 3)}


def stage_timings(frames: int) -> dict[str, object]:
    rng = np.random.default_rng(0)
    f = MessageFactory()
    img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    dets = boxes(rng)
    pipe = build_pipeline({"query": "car", "keyframe_interval": 25, "recognizer.budget": N_INST,
                           "recognizer.max_detections": N_INST, "recognizer.nms_iou": 1.0},
                          segmenter=BoxSegmenter(), threaded=False)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=random.randint(60, 101))
    node = rclpy.create_node("bench_stages", context=ctx)
    pub_i = node.create_publisher(InstanceArray, "/bench/instances", RELIABLE)
    pub_l = node.create_publisher(Image, "/bench/label_image", RELIABLE)
    t: dict[str, list[float]] = {k: [] for k in ("deserialise", "convert", "engine_lia", "rle_encode",
                                                 "build_serialise", "publish", "total", "rclpy_objects_serialise")}
    for i in range(frames):
        stamp = 1_000_000_000 + i * 33_333_333
        raw = f.serialize(make_image_msg(f.store, img, stamp, "cam"), IMAGE_TYPE)
        pipe.recognizer.add(stamp, dets)  # type: ignore[attr-defined]
        t0 = time.perf_counter()
        msg = f.store.deserialize_cdr(raw, IMAGE_TYPE)
        t1 = time.perf_counter()
        rgb = image_to_rgb(msg)
        t2 = time.perf_counter()
        result = pipe.engine.push(rgb, stamp, "cam")
        t3 = time.perf_counter()
        enc = encode_instances(result)  # what the node does
        t4 = time.perf_counter()
        b_inst = f.serialize(f.instances(result, enc), INSTANCES_TYPE)
        b_lab = f.serialize(f.label_image(result), IMAGE_TYPE)
        t5 = time.perf_counter()
        pub_i.publish(b_inst)
        pub_l.publish(b_lab)
        t6 = time.perf_counter()
        for k, a, b in (("deserialise", t0, t1), ("convert", t1, t2), ("engine_lia", t2, t3),
                        ("rle_encode", t3, t4), ("build_serialise", t4, t5), ("publish", t5, t6), ("total", t0, t6)):
            t[k].append(b - a)
        t7 = time.perf_counter()  # the alternative: rclpy message objects, serialised by rclpy
        arr = InstanceArray(image_height=H, image_width=W, frame_index=i, instances=[
            Instance(global_id=x.global_id, label=x.label, score=float(x.score), x1=float(x.box[0]),
                     y1=float(x.box[1]), x2=float(x.box[2]), y2=float(x.box[3]), mask_height=H, mask_width=W,
                     mask_counts=enc[x.global_id]["counts"]) for x in result.instances])
        serialize_message(arr)
        lab = Image(height=H, width=W, encoding="mono16", step=2 * W, data=result.label_image().tobytes())
        serialize_message(lab)
        t["rclpy_objects_serialise"].append(time.perf_counter() - t7)
    n_inst = len(result.instances)
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    return {"instances_per_frame": n_inst, **{k: pct(v) for k, v in t.items()}}


def live_latency(frames: int) -> dict[str, object]:
    rng = np.random.default_rng(1)
    f = MessageFactory()
    img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    dets = boxes(rng)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=random.randint(60, 101))
    client = rclpy.create_node("bench_client", context=ctx)
    lat: list[float] = []
    counts: list[int] = []

    def on_inst(msg: InstanceArray) -> None:
        lat.append(time.time() - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))
        counts.append(len(msg.instances))
    client.create_subscription(InstanceArray, "/aerotrack/instances", on_inst, RELIABLE)
    stop = threading.Event()
    params = {"query": "car", "keyframe_interval": 25, "recognizer.budget": N_INST, "recognizer.max_detections": N_INST,
              "recognizer.nms_iou": 1.0, "image_qos.reliability": "reliable", "image_qos.depth": 50,
              "publish_overlay": False, "recognizer.wait_s": 1.0}
    th = threading.Thread(target=run_node, args=(params,),
                          kwargs={"stop": stop, "context": ctx, "segmenter": BoxSegmenter()}, daemon=True)
    th.start()
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(client)
    spin_stop = threading.Event()
    spinner = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.02) for _ in iter(spin_stop.is_set, True)],
                               daemon=True)
    spinner.start()
    img_pub = client.create_publisher(Image, "/camera/image_raw", RELIABLE)
    det_pub = client.create_publisher(DetectionArray, "/detections", RELIABLE)
    t_end = time.monotonic() + 20
    while time.monotonic() < t_end and not (img_pub.get_subscription_count() and det_pub.get_subscription_count()
                                            and client.count_publishers("/aerotrack/instances")):
        time.sleep(0.05)
    time.sleep(1.0)
    t_arr = f.store.types["aerotrack_msgs/msg/DetectionArray"]
    t_det = f.store.types["aerotrack_msgs/msg/Detection"]
    for i in range(frames):
        stamp = time.time_ns()
        det_pub.publish(f.serialize(t_arr(header=f.header(stamp, "cam"), detections=[
            t_det(x1=d.box[0], y1=d.box[1], x2=d.box[2], y2=d.box[3], label=d.label, score=d.score) for d in dets]),
            "aerotrack_msgs/msg/DetectionArray"))
        img_pub.publish(f.serialize(make_image_msg(f.store, img, stamp, "cam"), IMAGE_TYPE))
        time.sleep(max(0.0, 1 / 30 - (time.time_ns() - stamp) / 1e9))
    t_end = time.monotonic() + 10
    while len(lat) < frames and time.monotonic() < t_end:
        time.sleep(0.05)
    stop.set()
    th.join(10)
    spin_stop.set()
    spinner.join(2)
    ex.shutdown()
    client.destroy_node()
    rclpy.shutdown(context=ctx)
    return {"frames_sent": frames, "frames_received": len(lat), "rate_hz": 30,
            "instances_per_frame_median": int(np.median(counts)) if counts else 0,
            "stamp_to_receive": pct(lat[5:] or [0.0])}


def plot(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ["deserialise", "convert", "engine_lia", "rle_encode", "build_serialise", "publish"]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.bar(keys, [res["stages"][k]["p50_ms"] for k in keys], color="#4477aa")
    ax.set_ylabel("ms per frame (p50)")
    ax.set_title(f"node overhead per frame, {W}x{H}, {res['stages']['instances_per_frame']} instances "
                 f"(total p50 {res['stages']['total']['p50_ms']:.1f} ms)")
    plt.xticks(rotation=20)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    res = {"image": f"{W}x{H}", "cpu_count": os.cpu_count(), "stages": stage_timings(args.frames),
           "live": live_latency(args.frames)}
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "node.json").write_text(json.dumps(res, indent=2))
    plot(res, OUT / "node.png")
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
