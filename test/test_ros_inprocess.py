"""The node in-process (run_node / AeroTrackNode) with test doubles: slow Recognizer, lifecycle, params."""

from __future__ import annotations

import threading
import time

import pytest
from aerotrack_msgs.msg import InstanceArray
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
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


class GatedRecognizer:
    """TEST DOUBLE: the real DetectionsRecognizer behind a gate the test opens (time is controlled, not slept).

    ``entered`` is set when a keyframe's ``detect`` starts; it then blocks until ``release`` is set.
    """

    def __init__(self) -> None:
        self.inner = DetectionsRecognizer(DetectionsRecognizerConfig(wait_s=1.0))
        self.entered = threading.Event()
        self.release = threading.Event()
        self.calls = 0

    def add(self, stamp: int, dets: list[Detection]) -> None:
        self.inner.add(stamp, dets)

    def detect(self, image, phrases, stamp):  # the Recognizer protocol
        self.calls += 1
        self.entered.set()
        assert self.release.wait(120), "the test never opened the gate"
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


class Camera:
    """Image and detections publishers of one test (created once, matched before the first frame)."""

    def __init__(self, client: Client, clip: tuple[list, list], topic: str = "/camera/image_raw",
                 jpeg: bool = False) -> None:
        self.clip, self.jpeg = clip, jpeg
        self.img_pub = client.publisher(topic, CompressedImage if jpeg else Image)
        self.det_pub = client.publisher("/detections", det_class())
        wait_until(lambda: self.img_pub.get_subscription_count() and self.det_pub.get_subscription_count(), 20,
                   "discovery")

    def send(self, first: int, n: int, period: float = 0.0, each: object = None) -> None:
        """Publish frames ``first`` .. ``first + n - 1`` with their detections; ``each(i)`` after each one."""
        frames, truth = self.clip
        for i in range(first, first + n):
            stamp = STAMP0 + i * DT
            self.det_pub.publish(detections_bytes([Detection(tuple(map(float, b)), "car", 0.9) for b in truth[i]],
                                                  stamp))
            self.img_pub.publish(jpeg_bytes(frames[i], stamp) if self.jpeg else image_bytes(frames[i], stamp))
            if each is not None:
                each(i)  # type: ignore[operator]
            time.sleep(period)


def send(client: Client, clip: tuple[list, list], n: int, period: float, topic: str = "/camera/image_raw",
         jpeg: bool = False) -> None:
    Camera(client, clip, topic, jpeg).send(0, n, period)


def last_diag(diags: list) -> dict[str, str]:
    return diag_values(diags[-1]) if diags else {}


def test_blocked_inline_recognizer_drops_oldest_and_counts_every_frame(clip: tuple[list, list]) -> None:
    """Inline Recognizer stuck on keyframe 0: input is still taken (never waits for processing); the
    3-deep queue keeps the newest frames, drops the oldest and counts each drop; in = out + dropped."""
    domain, _ = domain_env()
    client = Client(domain)
    gate = GatedRecognizer()
    n, depth = 20, 3
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        # threads 1: the frame path runs serially, so the queue alone decides what is dropped
        stop = start_node(client, {**BASE, "queue_size": depth, "recognizer.threaded": "false", "threads": 1},
                          recognizer=gate)
        cam = Camera(client, clip)
        cam.send(0, 1)
        assert gate.entered.wait(20), "keyframe 0 never reached the Recognizer"
        cam.send(1, n - 1)  # processing is blocked for all of these
        wait_until(lambda: last_diag(diags).get("frames_in") == str(n), 20, "all frames received")
        blocked = last_diag(diags)
        gate.release.set()
        wait_until(lambda: last_diag(diags).get("frames_out") == str(1 + depth), 20, "the queued frames out")
        time.sleep(0.3)
        vals = last_diag(diags)
        stop.set()
        stop.join()
    finally:
        gate.release.set()
        client.close()
    assert blocked["frames_out"] == "0"  # nothing came out while the inline Recognizer held the thread
    assert int(blocked["dropped.queue_full"]) == n - 1 - depth  # exactly what a 3-deep drop-oldest queue allows
    assert int(vals["frames_out"]) == len(got) == 1 + depth
    assert int(vals["frames_out"]) + int(vals["dropped.queue_full"]) == n  # every frame out or a counted drop
    stamps = [stamp_ns(m.header) for m in got]  # the keyframe, then the newest frames (oldest were dropped)
    assert stamps == [STAMP0] + [STAMP0 + i * DT for i in range(n - depth, n)]
    assert gate.calls == 1


def test_blocked_threaded_recognizer_never_blocks_processing(clip: tuple[list, list]) -> None:
    """Threaded Recognizer stuck on keyframe 0: every frame is still processed and published (lock-step,
    so no timing is involved); once released, its result is applied late (catch-up) and instances appear."""
    domain, _ = domain_env()
    client = Client(domain)
    gate = GatedRecognizer()
    held = 12
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        stop = start_node(client, {**BASE, "queue_size": 3, "recognizer.threaded": "true"}, recognizer=gate)

        def out(i: int) -> None:
            wait_until(lambda: len(got) == i + 1, 20, f"output of frame {i}")

        cam = Camera(client, clip)
        cam.send(0, held, each=out)  # the Recognizer is blocked the whole time
        assert gate.entered.is_set() and not gate.release.is_set()
        gate.release.set()
        sent = held
        while sent < 40 and not any(m.instances for m in got):
            cam.send(sent, 1, each=out)
            sent += 1
        wait_until(lambda: last_diag(diags).get("frames_out") == str(sent), 20, "diagnostics of every frame")
        vals = last_diag(diags)
        stop.set()
        stop.join()
    finally:
        gate.release.set()
        client.close()
    assert len(got) == sent and "dropped.queue_full" not in vals
    assert not any(m.instances for m in got[:held])  # no segment yet: the stream was not held up for it
    assert int(vals["late_results"]) >= 1 and int(vals["keyframes_skipped_busy"]) >= 1
    first = next(k for k, m in enumerate(got) if m.instances)
    assert first >= held and {i.label for i in got[first].instances} == {"car"}  # keyframe 0's, applied late
    stamps = [stamp_ns(m.header) for m in got]
    assert stamps == [STAMP0 + i * DT for i in range(sent)]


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


def spin_node(node: AeroTrackNode, context) -> tuple[SingleThreadedExecutor, threading.Event, threading.Thread]:
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    spin = threading.Event()
    t = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.02) for _ in iter(spin.is_set, True)],
                         daemon=True)
    t.start()
    return ex, spin, t


def test_lifecycle_and_runtime_parameters(clip: tuple[list, list]) -> None:
    domain, _ = domain_env()
    client = Client(domain)
    node = AeroTrackNode({**BASE, "auto_start": False, "keyframe_interval": 5}, context=client.context)
    ex, spin, t = spin_node(node, client.context)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        assert node.pipeline is None and client.node.count_publishers("/aerotrack/instances") == 0
        # structural parameters are settable while unconfigured (applied at configure); bad values are refused
        assert node.set_parameters([Parameter("keyframe_interval", value=3)])[0].successful
        r = node.set_parameters([Parameter("recognizer.score_threshold", value=2.0)])[0]
        assert not r.successful and "score_threshold" in r.reason
        r = node.set_parameters([Parameter("queue_size", value=0)])[0]
        assert not r.successful
        assert node.describe_parameter("queue_size").integer_range[0].from_value == 1
        assert node.describe_parameter("recognizer.score_threshold").floating_point_range[0].to_value == 1.0
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.pipeline is not None and node.pipeline.engine.config.keyframe_interval == 3
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert node.worker is not None
        r = node.set_parameters([Parameter("keyframe_interval", value=7)])[0]  # active: refused, naming the cycle
        assert not r.successful and "Reconfigure cycle" in r.reason and "cleanup" in r.reason
        assert node.set_parameters([Parameter("lia.gamma", value=3.0),
                                    Parameter("recognizer.budget", value=2)])[0].successful
        cam = Camera(client, clip)
        cam.send(0, 4, each=lambda i: wait_until(lambda: len(got) == i + 1, 20, f"output {i}"))
        assert node.processor.engine.lia_config.gamma == 3.0 and node.processor.engine.lia.config.gamma == 3.0
        assert all(len(m.instances) <= 2 for m in got) and len(got[0].instances) == 2  # budget N = 2
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert node.worker is None and node.diagnostics_values()["state"] == "inactive"
        # runtime changes survive deactivate -> activate (the pipeline is rebuilt from the parameters)
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        eng = node.processor.engine
        assert eng.lia_config.gamma == 3.0 and eng.recognizer_config.budget == 2 and eng.stats.frames == 0
        cam.send(10, 1, each=lambda i: wait_until(lambda: len(got) == 5, 20, "output after re-activation"))
        assert len(got[4].instances) == 2 and got[4].keyframe
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert node.pipeline is None
    finally:
        spin.set()
        t.join(2)
        node.shutdown()
        ex.shutdown()
        node.destroy_node()
        client.close()


def test_invalid_transitions_unset_parameters_and_unknown_names_are_refused(clip: tuple[list, list]) -> None:
    """The change_state service answers an invalid transition with success=false (the node lives on);
    unsetting a parameter (what `ros2 param delete` sends) is refused; unknown names fail construction."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    with pytest.raises(ValueError, match="unknown parameter 'keyframe_intervall'; did you mean keyframe_interval"):
        AeroTrackNode({"keyframe_intervall": 3}, context=None)
    domain, _ = domain_env()
    client = Client(domain)
    node = AeroTrackNode({**BASE, "auto_start": False}, context=client.context)
    ex, spin, t = spin_node(node, client.context)
    try:
        change = client.node.create_client(ChangeState, "/aerotrack/change_state")
        get = client.node.create_client(GetState, "/aerotrack/get_state")
        assert change.wait_for_service(timeout_sec=20) and get.wait_for_service(timeout_sec=20)

        def call(cli, req):
            fut = cli.call_async(req)
            wait_until(fut.done, 20, "service reply")
            return fut.result()

        def transition(tid: int) -> bool:
            return call(change, ChangeState.Request(transition=Transition(id=tid))).success

        assert not transition(Transition.TRANSITION_ACTIVATE)  # activate while unconfigured
        assert call(get, GetState.Request()).current_state.label == "unconfigured"
        assert transition(Transition.TRANSITION_CONFIGURE)
        assert transition(Transition.TRANSITION_ACTIVATE)
        assert not transition(Transition.TRANSITION_CONFIGURE)  # configure while active
        assert not transition(Transition.TRANSITION_ACTIVATE)  # activate while active
        assert call(get, GetState.Request()).current_state.label == "active"
        r = node.set_parameters([Parameter("query", Parameter.Type.NOT_SET)])[0]
        assert not r.successful and "cannot be unset" in r.reason
        assert node.value("query") == "car"
        got = client.listen("/aerotrack/instances", InstanceArray)
        q_pub = client.publisher("/aerotrack/query", String)
        wait_until(lambda: q_pub.get_subscription_count() > 0, 20, "query subscription")
        q_pub.publish(String(data="car, truck"))
        wait_until(lambda: node.value("query") == "car, truck", 20, "the query message applied")
        Camera(client, clip).send(0, 1, each=lambda i: wait_until(lambda: len(got) == 1, 20, "an output"))
        assert node.processor.engine.phrases == ["car", "truck"]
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
