"""``aerotrack-record``: record topics to a rosbag2-compatible MCAP (a ``ros2 bag record`` stand-in).

    aerotrack-record -o OUT TOPIC [TOPIC ...] [--reliable] [--wait S] [--format mcap|rosbag2]

Raw (CDR) subscriptions write straight into the bag; each topic is subscribed once it appears (its
type discovered from the graph). Records until SIGINT/SIGTERM, then closes the file cleanly: every
message received is in it. OUT ending in ``.mcap`` gives a bare MCAP file, otherwise a rosbag2
directory (``metadata.yaml`` + ``.mcap``), unless ``--format`` says otherwise.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from aerotrack_ros.bag import BagError, BagWriter
from aerotrack_ros.messages import typestore
from aerotrack_ros.outputs import OutputError, check_outputs, describe
from aerotrack_ros.ros.msgtypes import rclpy_class
from aerotrack_ros.ros.qos import profile

log = logging.getLogger("aerotrack_ros.record")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="aerotrack-record", description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", required=True, help="output .mcap file or rosbag2 directory")
    ap.add_argument("topics", nargs="+", help="topics to record")
    ap.add_argument("--reliable", action="store_true",
                    help="reliable subscriptions (default: reliable when every publisher is reliable)")
    ap.add_argument("--depth", type=int, default=100, help="subscription queue depth (default 100)")
    ap.add_argument("--wait", type=float, default=0.0, metavar="S",
                    help="give up on topics not seen after S seconds (0 = wait until stopped)")
    ap.add_argument("--format", choices=("mcap", "rosbag2"), help="default: by the output name")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace an existing output file, or a folder that is a bag aerotrack_ros wrote")
    return ap


class Recorder:
    """Subscribes to each topic when its type is known and writes every received message."""

    def __init__(self, node: Node, writer: BagWriter, topics: list[str], reliable: bool, depth: int) -> None:
        self.node, self.writer = node, writer
        self.waiting = list(topics)
        self.reliable, self.depth = reliable, depth
        self.subs: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    def discover(self) -> None:
        graph = dict(self.node.get_topic_names_and_types())
        for topic in list(self.waiting):
            types = graph.get(topic)
            if not types:
                continue
            msgtype = types[0]
            cls = rclpy_class(msgtype)
            if cls is None or msgtype not in self.writer.typestore.fielddefs:
                log.warning("cannot record %s: type %s is not installed / known", topic, msgtype)
                self.waiting.remove(topic)
                continue
            pubs = self.node.get_publishers_info_by_topic(topic)
            if not pubs and not self.reliable:
                continue  # seen through a subscriber only: wait for a publisher to learn its QoS
            reliable = self.reliable or all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
            self.writer.add_topic(topic, msgtype)
            self.counts[topic] = 0
            self.subs[topic] = self.node.create_subscription(
                cls, topic, self._writer_for(topic), profile("reliable" if reliable else "best_effort", self.depth),
                raw=True)
            self.waiting.remove(topic)
            log.info("recording %s [%s] (%s)", topic, msgtype, "reliable" if reliable else "best_effort")

    def _writer_for(self, topic: str) -> Callable[[bytes], None]:
        def write(data: bytes) -> None:
            self.writer.write(topic, time.time_ns(), data)
            self.counts[topic] += 1
        return write


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    bad = [t for t in args.topics if not t.startswith("/")]
    if bad:
        print(f"aerotrack-record: error: topic names must start with '/': {', '.join(bad)}", file=sys.stderr)
        return 2
    fmt = args.format or ("mcap" if args.output.endswith(".mcap") else "rosbag2")
    try:  # written in place (a killed recorder leaves a readable partial bag), so an existing output is refused
        check_outputs([], {"--output": args.output}, dir_outputs=("--output",) if fmt == "rosbag2" else (),
                      exists_hint="" if args.overwrite else "pass --overwrite to replace it")
        writer = BagWriter(args.output, fmt=fmt, typestore=typestore(), overwrite=args.overwrite)
    except (BagError, OutputError) as exc:
        print(f"aerotrack-record: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"aerotrack-record: error: cannot write {describe(exc)}", file=sys.stderr)
        return 2
    stop = [False]
    rclpy.init(args=["aerotrack-record"], signal_handler_options=SignalHandlerOptions.NO)  # not sys.argv (rcl would parse it)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.__setitem__(0, True))
    node = rclpy.create_node("aerotrack_record")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    rec = Recorder(node, writer, list(dict.fromkeys(args.topics)), args.reliable, args.depth)
    t0 = time.monotonic()
    next_discover = 0.0
    try:
        while not stop[0]:
            if rec.waiting and time.monotonic() >= next_discover:
                rec.discover()
                next_discover = time.monotonic() + 0.2
                if rec.waiting and args.wait and time.monotonic() - t0 > args.wait:
                    log.warning("giving up on %s: not seen in %.1f s", ", ".join(rec.waiting), args.wait)
                    rec.waiting = []
            executor.spin_once(timeout_sec=0.05)
        for _ in range(20):  # hand over what the middleware already holds
            executor.spin_once(timeout_sec=0.01)
    finally:
        writer.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"recorded {sum(rec.counts.values())} messages to {args.output}: "
          + ", ".join(f"{k}={v}" for k, v in rec.counts.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
