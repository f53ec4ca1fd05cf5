"""Shared helpers of the test_ros_* files (no tests here): per-test DDS domain, in-process client, message bytes."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_domains import random_domain

from aerotrack_ros.bag import make_compressed_msg, make_detections_msg, make_image_msg
from aerotrack_ros.core.types import Detection
from aerotrack_ros.messages import MessageFactory
from aerotrack_ros.ros.msgtypes import AEROTRACK_DETECTIONS, VISION_DETECTIONS, rclpy_class

ROOT = Path(__file__).resolve().parents[1]
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
FACTORY = MessageFactory()


def domain_env() -> tuple[int, dict[str, str]]:
    """A random ROS_DOMAIN_ID so parallel test runs (and pytest-xdist workers) do not hear each other
    (test/ros_domains.py: 1-101 only, one block per worker)."""
    domain = random_domain()
    return domain, {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONUNBUFFERED": "1"}


def spawn(module: str, args: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    fh = open(log, "w")  # noqa: SIM115 - lives as long as the process
    return subprocess.Popen([sys.executable, "-m", module, *args], env=env, cwd=ROOT, stdout=fh,
                            stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen, timeout: float = 15.0) -> int:
    if proc.poll() is None:
        proc.send_signal(2)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(5)


def wait_until(pred: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Client:
    """An rclpy node in the test process (own context and domain), spinning in a thread."""

    def __init__(self, domain: int, name: str = "aerotrack_test_client") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}
        self._lock = threading.Lock()
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def listen(self, topic: str, cls: type, qos: QoSProfile = RELIABLE) -> list:
        box: list = self.received.setdefault(topic, [])

        def cb(msg: object) -> None:
            with self._lock:
                box.append(msg)
        self.node.create_subscription(cls, topic, cb, qos)
        return box

    def publisher(self, topic: str, cls: type, qos: QoSProfile = RELIABLE):
        return self.node.create_publisher(cls, topic, qos)

    def close(self) -> None:
        self._stop = True
        self._thread.join(2)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def diag_values(msg: object) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}  # type: ignore[attr-defined]


def stamp_ns(header: object) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec  # type: ignore[attr-defined]


def image_bytes(img: np.ndarray, stamp: int, frame_id: str = "cam", **override: object) -> bytes:
    msg = make_image_msg(FACTORY.store, img, stamp, frame_id)
    for k, v in override.items():
        setattr(msg, k, v)
    return FACTORY.serialize(msg, "sensor_msgs/msg/Image")


def jpeg_bytes(img: np.ndarray, stamp: int, corrupt: bool = False) -> bytes:
    msg = make_compressed_msg(FACTORY.store, img, stamp, "cam")
    if corrupt:
        msg.data = np.frombuffer(b"\xff\xd8garbage" * 20, np.uint8)
    return FACTORY.serialize(msg, "sensor_msgs/msg/CompressedImage")


def det_class() -> type:
    """The detections type the node subscribes to when nothing is advertised yet: vision_msgs if importable."""
    return rclpy_class(VISION_DETECTIONS) or rclpy_class(AEROTRACK_DETECTIONS)  # type: ignore[return-value]


def detections_bytes(dets: list[Detection], stamp: int) -> bytes:
    """CDR of ``det_class()``'s type."""
    if rclpy_class(VISION_DETECTIONS) is not None:
        return FACTORY.serialize(make_detections_msg(FACTORY.store, dets, stamp, "cam"), VISION_DETECTIONS)
    t = FACTORY.store.types
    arr = t["aerotrack_msgs/msg/DetectionArray"](header=FACTORY.header(stamp, "cam"), detections=[
        t["aerotrack_msgs/msg/Detection"](x1=d.box[0], y1=d.box[1], x2=d.box[2], y2=d.box[3], label=d.label,
                                          score=d.score) for d in dets])
    return FACTORY.serialize(arr, "aerotrack_msgs/msg/DetectionArray")
