"""The node in-process (run_node / AeroTrackNode) with test doubles: slow Recognizer, lifecycle, params."""

from __future__ import annotations

import threading
import time

import pytest
from aerotrack_msgs.msg import InstanceArray
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image
from test_embedded_pair import make_clip
from test_ros_common import (
    Client,
    det_class,
    detections_bytes,
    diag_values,
    domain_env,
    image_bytes,
    jpeg_bytes,
    stamp_ns,
    wait_until,
)

from aerotrack_ros.backends.detections import DetectionsRecognizer, DetectionsRecognizerConfig
from aerotrack_ros.core.types import Detection
from aerotrack_ros.ros.node import AeroTrackNode, run_node

STAMP0, DT = 1_000_000_000, 33_333_333


class SlowRecognizer:
    """TEST DOUBLE: the real DetectionsRecognizer, made ``delay`` seconds slower per keyframe."""

    def __init__(self, delay: float) -> None:
        self.inner = DetectionsRecognizer(DetectionsRecognizerConfig(wait_s=1.0))
        self.delay = delay

    def add(self, stamp: int, dets: list[Detection]) -> None:
        self.inner.add(stamp, dets)

    def detect(self, image, phrases, stamp):  # the Recognizer protocol
        time.sleep(self.delay)
        return self.inner.detect(image, phrases, stamp)


@pytest.fixture(scope="module")
def clip() -> tuple[list, list]:
    return make_clip()


BASE = {"query": "car", "keyframe_interval": 5, "image_qos.reliability": "reliable", "image_qos.depth": 200,
        "diagnostics_period": 0.2, "publish_overlay": False}


def start_node(client: Client, params: dict, **kw: object) -> threading.Event:
    stop = threading.Event()
    t = threading.Thread(target=run_node, args=(params,), kwargs={"stop": stop, "context": client.context, **kw},
                         daemon=True)
    t.start()
    wait_until(lambda: client.node.count_publishers("/aerotrack/instances") > 0, 20, "the node")
    stop.join = lambda: t.join(10)  # type: ignore[attr-defined]
    return stop


def send(client: Client, clip: tuple[list, list], n: int, period: float, topic: str = "/camera/image_raw",
         jpeg: bool = False) -> list[float]:
    frames, truth = clip
    img_pub = client.publisher(topic, CompressedImage if jpeg else Image)
    det_pub = client.publisher("/detections", det_class())
    wait_until(lambda: img_pub.get_subscription_count() and det_pub.get_subscription_count(), 20, "discovery")
    times = []
    for i in range(n):
        stamp = STAMP0 + i * DT
        det_pub.publish(detections_bytes([Detection(tuple(map(float, b)), "car", 0.9) for b in truth[i]], stamp))
        t0 = time.perf_counter()
        img_pub.publish(jpeg_bytes(frames[i], stamp) if jpeg else image_bytes(frames[i], stamp))
        times.append(time.perf_counter() - t0)
        time.sleep(period)
    return times


@pytest.mark.parametrize("threaded", [False, True])
def test_slow_recognizer_never_blocks_input(clip: tuple[list, list], threaded: bool) -> None:
    domain, _ = domain_env()
    client = Client(domain)
    n = 90
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        stop = start_node(client, {**BASE, "queue_size": 3, "recognizer.threaded": str(threaded).lower()},
                          recognizer=SlowRecognizer(0.3))
        times = send(client, clip, n, 0.01 if not threaded else 1 / 30)
        wait_until(lambda: diags and diag_values(diags[-1])["frames_in"] == str(n), 5, "all frames received")
        received_at = diag_values(diags[-1])
        wait_until(lambda: diags and int(diag_values(diags[-1])["frames_out"])
                   + int(diag_values(diags[-1]).get("dropped.queue_full", 0)) == n, 20, "every frame accounted for")
        time.sleep(0.5)
        vals = diag_values(diags[-1])
        rss = [float(diag_values(d)["rss_mb"]) for d in diags]
        stop.set()
        stop.join()
    finally:
        client.close()
    assert max(times) < 0.05  # publishing never waits for the node
    out = int(vals["frames_out"])
    assert len(got) == out
    stamps = [stamp_ns(m.header) for m in got]
    assert stamps == sorted(set(stamps)) and set(stamps) <= {STAMP0 + i * DT for i in range(n)}
    if not threaded:  # the inline Recognizer stalls processing: the queue overflows, oldest dropped, counted
        assert int(vals["dropped.queue_full"]) == n - out > 0
        assert int(received_at["frames_out"]) < n  # all input was taken while processing lagged behind
    else:  # the worker thread keeps processing going: every frame out, results applied late (catch-up)
        assert out == n and "dropped.queue_full" not in vals
        assert int(vals["late_results"]) >= 1
    assert max(rss) - rss[len(rss) // 4] < 60  # bounded memory (MB) while frames keep coming


def test_compressed_input_and_corrupt_jpeg(clip: tuple[list, list]) -> None:
    domain, _ = domain_env()
    client = Client(domain)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        stop = start_node(client, {**BASE, "image_topic": "/camera/image_raw/compressed"})
        send(client, clip, 4, 0.02, "/camera/image_raw/compressed", jpeg=True)
        pub = client.publisher("/camera/image_raw/compressed", CompressedImage)
        pub.publish(jpeg_bytes(clip[0][4], STAMP0 + 4 * DT, corrupt=True))
        wait_until(lambda: diags and diag_values(diags[-1]).get("skipped.corrupt_compressed") == "1", 10,
                   "the corrupt JPEG counted")
        stop.set()
        stop.join()
    finally:
        client.close()
    assert len(got) == 4 and all(m.instances for m in got)  # decoded JPEGs segment the cars


def test_lifecycle_and_runtime_parameters(clip: tuple[list, list]) -> None:
    domain, _ = domain_env()
    client = Client(domain)
    node = AeroTrackNode({**BASE, "auto_start": False}, context=client.context)
    ex = SingleThreadedExecutor(context=client.context)
    ex.add_node(node)
    spin = threading.Event()
    t = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.02) for _ in iter(spin.is_set, True)],
                         daemon=True)
    t.start()
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        assert node.pipeline is None and client.node.count_publishers("/aerotrack/instances") == 0
        # unconfigured: structural parameters may change; bad values are refused with a reason
        assert node.set_parameters([Parameter("keyframe_interval", value=3)])[0].successful
        r = node.set_parameters([Parameter("recognizer.score_threshold", value=2.0)])[0]
        assert not r.successful and "score_threshold" in r.reason
        node.trigger_configure()
        assert node.pipeline is not None and node.pipeline.engine.config.keyframe_interval == 3
        r = node.set_parameters([Parameter("keyframe_interval", value=7)])[0]
        assert not r.successful and "cannot change while configured" in r.reason
        node.trigger_activate()
        assert node.worker is not None
        assert node.set_parameters([Parameter("lia.gamma", value=3.0),
                                    Parameter("recognizer.budget", value=2)])[0].successful
        send(client, clip, 4, 0.02)
        wait_until(lambda: len(got) == 4, 10, "4 outputs")
        assert node.worker.engine.lia_config.gamma == 3.0 and node.worker.engine.lia.config.gamma == 3.0
        assert all(len(m.instances) <= 2 for m in got) and len(got[0].instances) == 2  # budget N = 2
        node.trigger_deactivate()
        assert node.worker is None and node.diagnostics_values()["state"] == "inactive"
        node.trigger_cleanup()
        assert node.pipeline is None
    finally:
        spin.set()
        t.join(2)
        node.shutdown()
        ex.shutdown()
        node.destroy_node()
        client.close()


def test_detections_subscription_follows_the_published_type(clip: tuple[list, list]) -> None:
    """The node subscribes vision_msgs when installed; a DetectionArray publisher makes it switch."""
    from aerotrack_msgs.msg import DetectionArray

    from aerotrack_ros.ros.msgtypes import rclpy_class

    if rclpy_class("vision_msgs/msg/Detection2DArray") is None:
        pytest.skip("vision_msgs is not built into this venv")
    domain, _ = domain_env()
    client = Client(domain)
    camera = Client(domain, "aerotrack_test_camera")  # own participant: one type per topic in each
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        stop = start_node(client, BASE)

        def sub_types() -> list[str]:
            return [i.topic_type for i in client.node.get_subscriptions_info_by_topic("/detections")]

        wait_until(lambda: sub_types() == ["vision_msgs/msg/Detection2DArray"], 10, "a Detection2DArray subscription")
        frames, truth = clip
        img_pub = camera.publisher("/camera/image_raw", Image)
        det_pub = camera.publisher("/detections", DetectionArray)
        wait_until(lambda: sub_types() == ["aerotrack_msgs/msg/DetectionArray"], 10, "the switch to DetectionArray")
        wait_until(lambda: img_pub.get_subscription_count() and det_pub.get_subscription_count(), 20, "discovery")
        dets = [Detection(tuple(float(v) for v in b), "car", 0.9) for b in truth[0]]
        det_pub.publish(DetectionArray(header=rclpy_header(STAMP0), detections=[
            rclpy_class("aerotrack_msgs/msg/Detection")(x1=d.box[0], y1=d.box[1], x2=d.box[2], y2=d.box[3],
                                                        label=d.label, score=d.score) for d in dets]))
        time.sleep(0.2)
        img_pub.publish(image_bytes(frames[0], STAMP0))
        wait_until(lambda: len(got) == 1, 10, "one output")
        assert len(got[0].instances) == len(truth[0])  # the DetectionArray reached the Recognizer
        stop.set()
        stop.join()
    finally:
        camera.close()
        client.close()


def rclpy_header(stamp: int):
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    return Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="cam")
