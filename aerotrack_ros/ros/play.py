"""``aerotrack-play``: publish a bag's messages with their recorded timing (a ``ros2 bag play`` stand-in).

    aerotrack-play BAG [--topics T ...] [--rate R] [--wait-subscribers S] [--settle S] [--reliable]
                       [--convert-detections | --no-convert-detections]
                       [--namespace NS] [--remap FROM:=TO ...] [--clock [HZ]]

Messages go out as the recorded raw CDR bytes with the recorded types. rclpy can only publish a
type whose interface package is installed, so topics of other types are skipped with a warning,
except vision_msgs/msg/Detection2DArray, which (when vision_msgs is not importable) is converted on
the fly to aerotrack_msgs/msg/DetectionArray on the same topic (``--convert-detections``, the default
then). Before publishing, waits (at most S seconds) until every topic has a subscriber.

Fleets: ``--namespace /uav1`` publishes every recorded topic under ``/uav1`` (``/camera/image_raw`` →
``/uav1/camera/image_raw``), where a node started with ``-r __ns:=/uav1`` listens; ``--remap FROM:=TO``
renames one recorded topic (a relative TO goes under the namespace). Time: ``--clock`` publishes
``/clock`` (rosgraph_msgs/Clock, never namespaced) from the bag's log times at the playback rate,
HZ times a second (default 40) and just before every message, for nodes run with
``use_sim_time:=true``.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.validate_full_topic_name import InvalidTopicNameException, validate_full_topic_name
from rclpy.validate_namespace import InvalidNamespaceException, validate_namespace

from aerotrack_ros.bag import BagError, detections_from_msg, open_bag
from aerotrack_ros.bag.names import IMAGE_TYPES
from aerotrack_ros.messages import DETECTION_ARRAY_TYPE, DETECTION_TYPE, MessageFactory
from aerotrack_ros.ros.msgtypes import (
    AEROTRACK_DETECTIONS,
    LABEL_INFO_TYPE,
    VISION_DETECTIONS,
    rclpy_class,
    vision_msgs_installed,
)
from aerotrack_ros.ros.qos import profile

log = logging.getLogger("aerotrack_ros.play")


CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


@dataclass
class PlayTopic:
    name: str  # as recorded
    recorded_type: str
    published_type: str
    publisher: Any = None
    convert: bool = False
    sent: int = 0
    out_name: str = ""  # as published (namespace, remaps)


@dataclass
class PlaySummary:
    sent: dict[str, int] = field(default_factory=dict)
    skipped_topics: dict[str, str] = field(default_factory=dict)
    seconds: float = 0.0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="aerotrack-play", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="bare .mcap file or rosbag2 directory")
    ap.add_argument("--topics", nargs="+", metavar="T", help="only these topics (default: all)")
    ap.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    ap.add_argument("--wait-subscribers", type=float, default=10.0, metavar="S",
                    help="wait at most S seconds for a subscriber on every topic (default 10)")
    ap.add_argument("--settle", type=float, default=1.0, metavar="S",
                    help="after the subscribers are matched, wait S seconds more so that they match the "
                         "publishers too (default 1)")
    ap.add_argument("--reliable", action="store_true",
                    help="reliable QoS for images too (default: images best_effort like a camera, others reliable)")
    ap.add_argument("--depth", type=int, default=100, help="publisher queue depth (default 100)")
    conv = ap.add_mutually_exclusive_group()
    conv.add_argument("--convert-detections", dest="convert", action="store_true", default=None,
                      help=f"publish {VISION_DETECTIONS} as {AEROTRACK_DETECTIONS}")
    conv.add_argument("--no-convert-detections", dest="convert", action="store_false")
    ap.add_argument("--namespace", default="/", metavar="NS",
                    help="publish every recorded topic under this namespace (e.g. /uav1; default /)")
    ap.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                    help="publish recorded topic FROM as TO (relative TO: under --namespace); repeatable")
    ap.add_argument("--clock", nargs="?", type=float, const=40.0, default=None, metavar="HZ",
                    help="publish /clock from the bag's log times at the playback rate, HZ per second "
                         "(default 40) and before every message, for use_sim_time nodes")
    return ap


def normalize_namespace(namespace: str) -> str:
    """``uav1`` / ``/uav1/`` → ``/uav1`` (``ValueError``, one line, for a name ROS refuses)."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else "/"
    try:
        validate_namespace(ns)
    except InvalidNamespaceException as exc:
        raise ValueError(f"--namespace {namespace!r}: {str(exc).splitlines()[0]}") from None
    return ns


def topic_names(recorded: list[str], namespace: str = "/", remaps: list[str] | None = None) -> dict[str, str]:
    """Recorded topic → published name (``ValueError``, one line, for a bad namespace, remap or name)."""
    ns = normalize_namespace(namespace)
    rules: dict[str, str] = {}
    for r in remaps or []:
        src, sep, dst = r.partition(":=")
        if not sep or not src or not dst:
            raise ValueError(f"--remap {r!r} must look like FROM:=TO")
        src = src if src.startswith("/") else "/" + src
        if src not in recorded:
            raise ValueError(f"--remap {r!r}: no topic {src} in the bag (topics: {', '.join(recorded) or 'none'})")
        rules[src] = dst
    base = "" if ns == "/" else ns
    out = {}
    for name in recorded:
        dst = rules.get(name, name.lstrip("/"))
        full = dst if dst.startswith("/") else f"{base}/{dst}"
        try:
            validate_full_topic_name(full)
        except InvalidTopicNameException as exc:
            raise ValueError(f"topic {full!r}: {str(exc).splitlines()[0]}") from None
        out[name] = full
    return out


class ClockPublisher:
    """``/clock`` from bag log times: ``bag_time = first log time + rate * (wall time since start)``,
    never past the next message still to go out (sim time never runs ahead of the data)."""

    def __init__(self, node: Node, hz: float, rate: float) -> None:
        if not hz > 0:
            raise ValueError(f"--clock must be > 0 Hz, got {hz}")
        cls = rclpy_class(CLOCK_TYPE)
        self._msg_cls = cls
        self._time = rclpy_class("builtin_interfaces/msg/Time")
        self.publisher = node.create_publisher(cls, CLOCK_TOPIC, 10)
        self.period = 1.0 / hz
        self.rate = rate
        self.last_ns: int | None = None
        self.sent = 0

    def publish(self, t_ns: int) -> None:
        if self.last_ns is not None and t_ns < self.last_ns:
            t_ns = self.last_ns  # a bag out of log-time order never makes the clock go back
        self.last_ns = t_ns
        self.publisher.publish(self._msg_cls(clock=self._time(sec=t_ns // 1_000_000_000,
                                                              nanosec=t_ns % 1_000_000_000)))
        self.sent += 1

    def sleep_until(self, due_mono: float, wall0: float, bag0: int, cap_ns: int, stop: list[bool]) -> None:
        """Sleep until ``due_mono``, publishing the running bag time every period."""
        while not stop[0]:
            now = time.monotonic()
            if now >= due_mono:
                return
            self.publish(min(cap_ns, bag0 + int((now - wall0) * self.rate * 1e9)))
            time.sleep(min(self.period, due_mono - now))


def plan_topics(recorded: dict[str, str], wanted: list[str] | None, convert: bool) -> tuple[list[PlayTopic], dict]:
    """Which topics are published as what; ``ValueError`` for a requested topic not in the bag."""
    skipped: dict[str, str] = {}
    names = wanted or list(recorded)
    missing = [t for t in names if t not in recorded]
    if missing:
        raise ValueError(f"topic(s) {', '.join(missing)} not in the bag (topics: {', '.join(recorded) or 'none'})")
    plan = []
    for name in names:
        ty = recorded[name]
        if ty == VISION_DETECTIONS and convert:
            plan.append(PlayTopic(name, ty, AEROTRACK_DETECTIONS, convert=True))
        elif rclpy_class(ty) is not None:
            plan.append(PlayTopic(name, ty, ty))
        else:
            skipped[name] = f"{ty} is not installed for rclpy"
    return plan, skipped


class Converter:
    """vision_msgs Detection2DArray CDR → aerotrack_msgs DetectionArray CDR (same header, boxes, labels)."""

    def __init__(self) -> None:
        self.factory = MessageFactory()
        t = self.factory.store.types
        self._Det, self._Arr = t[DETECTION_TYPE], t[DETECTION_ARRAY_TYPE]

    def __call__(self, data: bytes) -> bytes:
        msg = self.factory.store.deserialize_cdr(data, VISION_DETECTIONS)
        stamp, dets = detections_from_msg(msg)
        out = self._Arr(header=self.factory.header(stamp, str(msg.header.frame_id)), detections=[
            self._Det(x1=d.box[0], y1=d.box[1], x2=d.box[2], y2=d.box[3], label=d.label, score=d.score)
            for d in dets])
        return self.factory.serialize(out, DETECTION_ARRAY_TYPE)


def play(args: argparse.Namespace, node: Node, stop: list[bool]) -> PlaySummary:
    if not args.rate > 0:
        raise ValueError(f"--rate must be > 0, got {args.rate}")
    reader = open_bag(args.bag)
    convert = (not vision_msgs_installed()) if args.convert is None else args.convert
    recorded = reader.list_topics()
    names = topic_names(list(recorded), args.namespace, args.remap)
    plan, skipped = plan_topics(recorded, args.topics, convert)
    for name, why in skipped.items():
        log.warning("skipping %s: %s", name, why)
    if not plan:
        raise ValueError("nothing to publish: no topic of an installed type")
    clock = ClockPublisher(node, args.clock, args.rate) if args.clock is not None else None
    for t in plan:
        reliable = args.reliable or t.recorded_type not in IMAGE_TYPES
        qos: QoSProfile = profile("reliable" if reliable else "best_effort", args.depth)
        if t.recorded_type == LABEL_INFO_TYPE:  # latched as vision_msgs asks (the node subscribes transient-local)
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
        t.out_name = names[t.name]
        t.publisher = node.create_publisher(rclpy_class(t.published_type), t.out_name, qos)
    by_name = {t.name: t for t in plan}
    deadline = time.monotonic() + args.wait_subscribers
    while time.monotonic() < deadline and not stop[0]:
        if all(t.publisher.get_subscription_count() > 0 for t in plan):
            break
        time.sleep(0.05)
    lonely = [t.out_name for t in plan if t.publisher.get_subscription_count() == 0]
    if lonely:
        log.warning("no subscriber on %s after %.1f s; publishing anyway", ", ".join(lonely), args.wait_subscribers)
    # Matching is not symmetric in time: a subscriber may learn of these publishers seconds after
    # they learnt of it (a lost discovery announcement is resent ~3 s later), and drops what comes first.
    settle_end = time.monotonic() + args.settle
    while time.monotonic() < settle_end and not stop[0]:
        time.sleep(0.05)
    convert_fn = Converter() if any(t.convert for t in plan) else None
    summary = PlaySummary(skipped_topics=skipped)
    t_wall0 = time.monotonic()
    t_bag0: int | None = None
    try:
        for m in reader.messages(list(by_name), decode=False):
            if stop[0]:
                break
            t = by_name[m.topic]
            t_bag0 = m.log_time_ns if t_bag0 is None else t_bag0
            due = t_wall0 + (m.log_time_ns - t_bag0) / 1e9 / args.rate
            if clock is not None:
                clock.sleep_until(due, t_wall0, t_bag0, m.log_time_ns, stop)
                if stop[0]:
                    break
                clock.publish(m.log_time_ns)  # sim time = this message's log time when it goes out
            else:
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            try:
                data = convert_fn(m.data) if t.convert and convert_fn else m.data
            except Exception as exc:  # noqa: BLE001 - a message that does not convert is skipped
                log.warning("message on %s not converted: %s", m.topic, exc)
                continue
            t.publisher.publish(data)
            t.sent += 1
    finally:
        for pub in [t.publisher for t in plan] + ([clock.publisher] if clock else []):
            pub.wait_for_all_acked(Duration(seconds=5))  # reliable subscribers get everything before we go
        summary.sent = {t.out_name: t.sent for t in plan}
        if clock is not None:
            summary.sent[CLOCK_TOPIC] = clock.sent
        summary.seconds = time.monotonic() - t_wall0
    return summary


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        namespace = normalize_namespace(args.namespace)
    except ValueError as exc:
        print(f"aerotrack-play: error: {exc}", file=sys.stderr)
        return 2
    stop = [False]
    # not sys.argv: rcl would read this tool's own FROM:=TO arguments as (deprecated) remap rules
    rclpy.init(args=["aerotrack-play"], signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.__setitem__(0, True))
    node = rclpy.create_node("aerotrack_play", namespace=namespace)  # one player per drone: distinct names
    try:
        summary = play(args, node, stop)
    except (ValueError, BagError, OSError) as exc:
        print(f"aerotrack-play: error: {exc}", file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"played {sum(summary.sent.values())} messages in {summary.seconds:.1f} s: "
          + ", ".join(f"{k}={v}" for k, v in summary.sent.items()))
    return 130 if stop[0] else 0


if __name__ == "__main__":
    sys.exit(main())
