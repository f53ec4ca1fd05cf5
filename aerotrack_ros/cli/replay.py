"""``aerotrack-replay``: run the node's engine over a recorded bag, frame by frame (CONTRACTS.md §3).

    aerotrack-replay IN.mcap --output OUT.mcap --ytvis RESULTS.json [--params-file F.yaml] [-p name:=value ...]
                     [--overlay FILE.mp4]

Writes the node's topics (/aerotrack/instances, /aerotrack/label_image, /aerotrack/overlay,
/diagnostics) to OUT.mcap and the tracks as YouTube-VIS results. Every input frame yields an
output or a counted drop; on damaged input, everything read before the damage is processed and
written, then the command exits non-zero with a one-line reason.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aerotrack_ros.bag import BagError, BagWriter, detections_from_msg, image_to_rgb, open_bag, stamp_to_ns
from aerotrack_ros.core.types import FrameResult
from aerotrack_ros.messages import (
    DIAGNOSTICS_TYPE,
    IMAGE_TYPE,
    INSTANCES_TYPE,
    MessageFactory,
    encode_instances,
)
from aerotrack_ros.overlay import VideoSink, render
from aerotrack_ros.params import load_params_file, parse_overrides, resolve
from aerotrack_ros.pipeline import build_pipeline
from aerotrack_ros.results import YtvisResults

log = logging.getLogger("aerotrack_ros.replay")

LOOKAHEAD = 8  # images held back so that their detections, recorded just after them, are in
TOPIC_INSTANCES = "/aerotrack/instances"
TOPIC_LABELS = "/aerotrack/label_image"
TOPIC_OVERLAY = "/aerotrack/overlay"
TOPIC_DIAG = "/diagnostics"
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")


@dataclass
class ReplaySummary:
    frames_in: int = 0
    frames_out: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    first_drop: str = ""
    detections_msgs: int = 0
    detections_unmatched: int = 0
    seconds: float = 0.0
    error: str = ""

    def drop(self, reason: str) -> None:
        key = reason.split(":")[0][:60]
        self.dropped[key] = self.dropped.get(key, 0) + 1
        self.first_drop = self.first_drop or reason


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="aerotrack-replay", description=__doc__.split("\n\n")[0])
    ap.add_argument("input", help="bare .mcap file or rosbag2 directory")
    ap.add_argument("--output", "-o", required=True, help="output MCAP with the node's topics")
    ap.add_argument("--ytvis", required=True, help="YouTube-VIS results JSON to write")
    ap.add_argument("--params-file", help="ROS 2 params YAML (e.g. config/aerotrack.yaml)")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                    help="set a parameter, e.g. -p query:='car, person' -p lia.enabled:=false")
    ap.add_argument("--overlay", metavar="FILE.mp4", help="render masks, ids and labels to a video")
    ap.add_argument("--format", choices=("mcap", "rosbag2"), default="mcap", help="output bag layout")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--max-frames", type=int, default=0, help="stop after this many image frames (0 = all)")
    return ap


def _pick_image_topic(topics: dict[str, str], wanted: str) -> str:
    if wanted in topics:
        return wanted
    if wanted + "/compressed" in topics:
        return wanted + "/compressed"
    images = [t for t, ty in topics.items() if ty in IMAGE_TYPES]
    have = ", ".join(f"{t} [{ty}]" for t, ty in topics.items()) or "none"
    hint = f"; set -p image_topic:={images[0]}" if images else ""
    raise BagError(f"image topic {wanted!r} is not in the bag{hint} (topics: {have})")


def replay(args: argparse.Namespace) -> tuple[int, ReplaySummary]:
    params: dict[str, Any] = load_params_file(args.params_file) if args.params_file else {}
    params.update(parse_overrides(args.params))
    if params.get("recognizer.backend", "detections") == "detections":
        params["recognizer.wait_s"] = 0.0  # offline, the lookahead has read the detections near each frame
    settings = resolve(params)
    reader = open_bag(args.input)
    topics = reader.list_topics()
    image_topic = _pick_image_topic(topics, settings.node["image_topic"])
    query_topic = settings.node["query_topic"]
    det_topic = settings.recognizer_params.get("detections_topic") if settings.recognizer_backend == "detections" else None
    if det_topic is not None and det_topic not in topics:
        have = ", ".join(topics)
        raise BagError(f"detections topic {det_topic!r} is not in the bag (topics: {have}); "
                       "set -p recognizer.detections_topic:=... or another recognizer.backend")
    if not settings.engine.query.strip(" ,") and query_topic in topics:
        first = next(iter(reader.messages([query_topic])), None)
        if first is not None:
            params["query"] = str(first.msg.data)
            settings = resolve(params)
    if not settings.engine.query.strip(" ,"):
        raise ValueError("no query: pass -p query:='car, person' (the bag has no "
                         f"{query_topic} message)")
    pipe = build_pipeline(settings, threaded=False)
    engine, recognizer = pipe.engine, pipe.recognizer
    factory = MessageFactory()
    results = YtvisResults(engine.phrases)
    summary = ReplaySummary()
    det_stamps: set[int] = set()
    image_stamps: set[int] = set()
    total = reader.message_count(image_topic)
    if args.max_frames:
        total = min(total or args.max_frames, args.max_frames)

    node = settings.node
    overlay_period_ns = int(1e9 / node["overlay_max_rate"]) if node["overlay_max_rate"] > 0 else 0
    diag_period_ns = int(1e9 * node["diagnostics_period"])
    last_overlay = last_diag = None
    sink: VideoSink | None = None
    t_start = time.perf_counter()

    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        progress = tqdm(total=total, unit="frame", desc="replay", file=sys.stderr, dynamic_ncols=True,
                        mininterval=0.5 if sys.stderr.isatty() else 10.0)

    writer = BagWriter(args.output, fmt=args.format, typestore=factory.store, overwrite=True)
    writer.add_topic(TOPIC_INSTANCES, INSTANCES_TYPE)
    writer.add_topic(TOPIC_LABELS, IMAGE_TYPE)
    if node["publish_overlay"]:
        writer.add_topic(TOPIC_OVERLAY, IMAGE_TYPE)
    writer.add_topic(TOPIC_DIAG, DIAGNOSTICS_TYPE)

    first_logs: list[int] = []

    def process(slot: int, m: Any) -> None:
        nonlocal last_overlay, last_diag, sink
        result: FrameResult | None = None
        try:
            rgb = image_to_rgb(m.msg)
            stamp = stamp_to_ns(m.msg.header.stamp)
            if stamp in image_stamps:
                raise ValueError(f"duplicate image stamp {stamp}")
            image_stamps.add(stamp)
            result = engine.push(rgb, stamp, str(m.msg.header.frame_id))
        except ValueError as exc:  # BagError is a ValueError
            summary.drop(f"frame {slot}: {exc}")
            log.warning("frame %d dropped: %s", slot, exc)
        if result is not None:
            encoded = encode_instances(result)
            writer.write(TOPIC_INSTANCES, m.log_time_ns, factory.instances(result, encoded))
            writer.write(TOPIC_LABELS, m.log_time_ns, factory.label_image(result))
            if node["publish_overlay"] and (last_overlay is None or result.stamp - last_overlay >= overlay_period_ns):
                last_overlay = result.stamp
                writer.write(TOPIC_OVERLAY, m.log_time_ns,
                             factory.image(render(rgb, result), "rgb8", result.stamp, result.frame_id))
            if args.overlay:
                if sink is None:
                    period = first_logs[1] - first_logs[0] if len(first_logs) > 1 else 0
                    sink = VideoSink(args.overlay, 1e9 / period if period > 0 else 30.0, result.image_size)
                sink.write(render(rgb, result))
            if last_diag is None or result.stamp - last_diag >= diag_period_ns:
                last_diag = result.stamp
                writer.write(TOPIC_DIAG, m.log_time_ns, _diagnostics(factory, engine, summary, result))
            summary.frames_out += 1
            results.add(slot, result, encoded)
        else:
            results.add(slot, None)
        if progress is not None:
            progress.update(1)

    pending: deque = deque()
    slot = 0
    wanted = [t for t in (image_topic, det_topic, query_topic) if t and t in topics]
    try:
        for m in reader.messages(wanted):
            if m.topic == det_topic:
                stamp, dets = detections_from_msg(m.msg)
                recognizer.add(stamp, dets)  # type: ignore[attr-defined]
                det_stamps.add(stamp)
                summary.detections_msgs += 1
            elif m.topic == query_topic:
                try:
                    results.add_phrases(engine.set_query(str(m.msg.data)))
                except ValueError as exc:
                    log.warning("ignoring query message: %s", exc)
            else:
                if args.max_frames and slot >= args.max_frames:
                    break
                if len(first_logs) < 2:
                    first_logs.append(m.log_time_ns)  # the video's frame rate
                pending.append((slot, m))
                slot += 1
                summary.frames_in += 1
                while len(pending) > LOOKAHEAD:
                    process(*pending.popleft())
    except BagError as exc:
        summary.error = str(exc)
    while pending:
        process(*pending.popleft())
    engine.finish()
    writer.close()
    if sink is not None:
        sink.close()
    if progress is not None:
        progress.close()
    summary.detections_unmatched = len(det_stamps - image_stamps)
    out = results.to_json()
    Path(args.ytvis).parent.mkdir(parents=True, exist_ok=True)
    Path(args.ytvis).write_text(json.dumps(out))
    summary.seconds = time.perf_counter() - t_start
    _print_summary(args, summary, out, engine)
    code = 0
    if summary.error:
        code = 3
    elif summary.frames_in == 0:
        summary.error = f"no image on {image_topic!r}"
        code = 2
    elif summary.dropped:
        summary.error = f"{sum(summary.dropped.values())} of {summary.frames_in} frames dropped; first: {summary.first_drop}"
        code = 4
    elif det_topic and summary.detections_msgs and not (det_stamps & image_stamps):
        summary.error = f"none of the {summary.detections_msgs} detection messages matches an image stamp"
        code = 5
    return code, summary


def _diagnostics(factory: MessageFactory, engine: Any, summary: ReplaySummary, r: FrameResult) -> object:
    st = engine.stats
    values = {
        "frames": st.frames, "segments": st.segments, "dropped_frames": sum(summary.dropped.values()),
        "recognizer_latency_ms": round(1e3 * st.last_recognizer_latency_s, 2),
        "active_tracks": len(engine.lia.active_ids), "lost_tracks": r.lost_tracks,
        "late_results": st.late_results, "recognizer_errors": st.recognizer_errors,
    }
    level = 1 if summary.dropped or st.recognizer_errors else 0
    return factory.diagnostics(r.stamp, "aerotrack: pipeline", level, "replay", values)


def _print_summary(args: argparse.Namespace, s: ReplaySummary, tracks: list[dict], engine: Any) -> None:
    lengths = sorted(sum(x is not None for x in t["segmentations"]) for t in tracks)
    fps = s.frames_out / s.seconds if s.seconds else 0.0
    print(f"replayed {s.frames_in} frames ({s.frames_out} processed, {sum(s.dropped.values())} dropped) "
          f"in {s.seconds:.1f} s = {fps:.1f} fps; {engine.stats.segments} segments")
    if lengths:
        print(f"global tracks: {len(tracks)}; frames per track: median {lengths[len(lengths) // 2]}, "
              f"max {lengths[-1]}; tracks spanning >= 10 segments: "
              f"{sum(n >= 10 * engine.config.keyframe_interval for n in lengths)}")
    if s.detections_unmatched:
        print(f"note: {s.detections_unmatched} detection stamps match no image")
    print(f"wrote {args.output} (topics {TOPIC_INSTANCES}, {TOPIC_LABELS}, {TOPIC_OVERLAY}, {TOPIC_DIAG})")
    print(f"wrote {args.ytvis} (YouTube-VIS results, {len(tracks)} tracks)")
    if args.overlay:
        print(f"wrote {args.overlay} (overlay video)")


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        code, summary = replay(args)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"aerotrack-replay: error: {exc}", file=sys.stderr)
        return 2
    if code:
        print(f"aerotrack-replay: error: {summary.error}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
