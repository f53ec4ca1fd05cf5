"""``aerotrack-replay``: run the node's frame path over a recorded bag, frame by frame.

    aerotrack-replay IN.mcap [--output OUT.mcap] [--topics TOPIC ...] [--ytvis RESULTS.json]
                     [--params-file F.yaml] [-p name:=value ...] [--overlay FILE.mp4]

Writes the node's topics (/aerotrack/instances, /aerotrack/detections, /aerotrack/tracks,
/aerotrack/label_image, /aerotrack/overlay[/compressed], /aerotrack/annotations, /aerotrack/camera_info
when the bag has camera_info_topic, /diagnostics; ``--topics`` narrows them, as ``ros2 bag record``) to
OUT.mcap and/or the tracks as YouTube-VIS results (at least one of the two),
through the same FrameProcessor as the live node (same messages, counters and bad-input policy). Every input frame yields an output or
a counted skip. Outputs are written under temporary names and renamed when complete; an output that
is, contains or lies inside the input is refused before anything is written.

Exit codes: 0 success; 2 bad usage or input (one-line reason, nothing written); 3 the bag is damaged
(everything before the damage is processed and written); 4 some frames were skipped (counted per
cause in the summary and in /diagnostics); 5 no detection message matches an image stamp; 6 the
Recognizer failed on every keyframe (the results would look like an empty scene); 130 / 143
interrupted by SIGINT / SIGTERM (the frame in progress is finished and the outputs are closed as a
valid partial result).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from array import array
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

from aerotrack_ros.backends.detections import matched_stamps
from aerotrack_ros.bag import BagError, detections_from_msg, open_bag
from aerotrack_ros.bag.convert import detections_from_cdr
from aerotrack_ros.bag.names import CAMERA_INFO_TYPE, IMAGE_TYPES
from aerotrack_ros.cli.outputs import BagSink, OutputError, check_outputs, check_producible, select_topics
from aerotrack_ros.core.recognizer import parse_query
from aerotrack_ros.frames import FrameProcessor, InputFrame
from aerotrack_ros.geo_frames import GEO_OUTPUTS, ReplayGeo
from aerotrack_ros.messages import MessageFactory
from aerotrack_ros.params import NODE_NAME, load_params_file, parse_overrides, resolve, resolve_topic
from aerotrack_ros.pipeline import build_pipeline
from aerotrack_ros.results import YtvisResults
from aerotrack_ros.transport import recorded_image_topic

log = logging.getLogger("aerotrack_ros.replay")

LOOKAHEAD = 8  # images held back so that their detections, recorded just after them, are in
EXIT_USAGE, EXIT_DAMAGED, EXIT_SKIPPED, EXIT_UNMATCHED, EXIT_RECOGNIZER = 2, 3, 4, 5, 6
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
STRING_TYPE = "std_msgs/msg/String"
TOPIC_OVERLAY = f"/{NODE_NAME}/overlay"  # the rgb8 overlay in the output bag (aerotrack-demo's strip)


@dataclass
class ReplaySummary:
    frames_in: int = 0
    frames_out: int = 0
    skipped: dict[str, int] = field(default_factory=dict)
    skipped_frames: int = 0  # frames skipped or dropped: frames_in = frames_out + skipped_frames
    skipped_other: int = 0  # other messages skipped (queries, detections, camera info)
    first_skip: str = ""
    detections_msgs: int = 0
    detections_unmatched: int = 0
    query: str = ""
    query_source: str = ""
    seconds: float = 0.0
    error: str = ""
    signal: int = 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="aerotrack-replay", description=__doc__.split("\n\n")[0],
                                 epilog="exit codes: 0 ok, 2 bad input, 3 damaged bag, 4 frames skipped, "
                                        "5 detections match no image, 6 recognizer failed on every keyframe, "
                                        "130/143 interrupted")
    ap.add_argument("input", help="bare .mcap file or rosbag2 directory")
    ap.add_argument("--output", "-o", help="output MCAP with the node's topics")
    ap.add_argument("--topics", nargs="+", metavar="TOPIC",
                    help="write only these output topics to --output (e.g. /aerotrack/instances /aerotrack/tracks; "
                         "the key alone works too: instances tracks); default every output topic")
    ap.add_argument("--ytvis", help="YouTube-VIS results JSON to write")
    ap.add_argument("--params-file", action="append", default=[],
                    help="ROS 2 params YAML (e.g. config/aerotrack.yaml); repeat: later files win, as the node")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                    help="set a parameter, e.g. -p query:='car, person' -p lia.enabled:=false")
    ap.add_argument("--overlay", metavar="FILE.mp4", help="render masks, ids and labels to a video")
    ap.add_argument("--format", choices=("mcap", "rosbag2"), default="mcap", help="output bag layout")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--max-frames", type=int, default=0, help="stop after this many image frames (0 = all)")
    return ap


def _pick_image_topic(topics: dict[str, str], wanted: str, transport: str = "auto") -> str:
    name = resolve_topic(wanted)  # offline, relative names resolve at the root namespace
    try:
        found = recorded_image_topic(topics, name, transport)  # image_transport's rule, as the node
    except ValueError as exc:
        raise BagError(str(exc)) from None
    if found is not None:
        return found
    images = [t for t, ty in topics.items() if ty in IMAGE_TYPES]
    have = ", ".join(f"{t} [{ty}]" for t, ty in topics.items()) or "none"
    hint = f"; set -p image_topic:={images[0]}" if images else ""
    raise BagError(f"image topic {wanted!r} is not in the bag{hint} (topics: {have})")


class _Stop:
    """SIGINT/SIGTERM: finish the frame in progress, then stop reading."""

    def __init__(self) -> None:
        self.signum = 0
        self._old: dict[int, Any] = {}

    def __enter__(self) -> Self:
        for sig in EXIT_SIGNAL:
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread (e.g. a batch worker): no handlers
                pass
        return self

    def _handle(self, signum: int, _frame: object) -> None:
        if self.signum:  # a second signal: stop now
            raise KeyboardInterrupt
        self.signum = signum

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def replay(args: argparse.Namespace) -> tuple[int, ReplaySummary]:
    params: dict[str, Any] = {}
    for f in args.params_file:  # in order, later files win (as rcl does for the node)
        params.update(load_params_file(f))
    params.update(parse_overrides(args.params))
    if params.get("recognizer.backend", "detections") == "detections":
        params["recognizer.wait_s"] = 0.0  # offline, the lookahead has read the detections near each frame
    settings = resolve(params)
    if args.max_frames < 0:
        raise ValueError(f"--max-frames must be >= 0 (0 = all), got {args.max_frames}")
    summary = ReplaySummary()
    explicit_query = bool(settings.engine.query.strip(" ,"))
    if not args.output and not args.ytvis:
        raise ValueError("nothing to write: pass --output OUT.mcap and/or --ytvis RESULTS.json")
    if args.topics and not args.output:
        raise ValueError("--topics selects what --output holds: pass --output OUT.mcap")
    keys = select_topics(args.topics, extra_outputs=GEO_OUTPUTS)
    outputs = {opt: Path(p) for opt, p in (("--output", args.output), ("--ytvis", args.ytvis),
                                           ("--overlay", args.overlay)) if p}
    check_outputs([Path(args.input)], outputs, dir_outputs=("--output",) if args.format == "rosbag2" else ())
    reader = open_bag(args.input)
    topics = reader.list_topics()
    image_topic = _pick_image_topic(topics, settings.node["image_topic"], settings.node["image_transport"])
    query_topic = resolve_topic(settings.node["query_topic"])
    det_topic = (resolve_topic(settings.recognizer_params["detections_topic"])
                 if settings.recognizer_backend == "detections" else None)
    cam_topic = resolve_topic(settings.node["camera_info_topic"]) if settings.node["camera_info_topic"] else None
    cam_topic = cam_topic if cam_topic and topics.get(cam_topic) == CAMERA_INFO_TYPE else None
    if det_topic is not None and det_topic not in topics:
        raise BagError(f"detections topic {det_topic!r} is not in the bag (topics: {', '.join(topics)}); "
                       "set -p recognizer.detections_topic:=... or another recognizer.backend")
    if explicit_query:
        summary.query, summary.query_source = settings.engine.query, "given"
    elif query_topic in topics and topics[query_topic] != STRING_TYPE:
        raise ValueError(f"the query topic {query_topic} in the bag is {topics[query_topic]}, not {STRING_TYPE}; "
                         "pass -p query:='car, person'")
    elif query_topic in topics:
        first = next(iter(reader.messages([query_topic])), None)
        if first is not None:
            params["query"] = str(first.msg.data)
            settings = resolve(params)
            summary.query, summary.query_source = params["query"], f"recorded on {query_topic}"
    if not settings.engine.query.strip(" ,"):
        raise ValueError(f"no query: pass -p query:='car, person' (the bag has no {query_topic} message)")

    pipe = build_pipeline(settings, threaded=False)
    _first_label_info(reader, topics, pipe, det_topic)
    factory = MessageFactory()
    geo = ReplayGeo.create(settings.values, topics, factory.store, resolve_topic)  # None unless geo.fix_topic
    results = YtvisResults(pipe.engine.phrases)
    first_logs = [m.log_time_ns for _, m in zip(range(2), reader.messages([image_topic], decode=False))]
    fps = 1e9 / (first_logs[1] - first_logs[0]) if len(first_logs) == 2 and first_logs[1] > first_logs[0] else 30.0
    if args.topics:
        check_producible(keys, cam_topic is not None, bool(settings.node["publish_overlay"]), geo is not None)
    elif geo is None:
        keys = [k for k in keys if k not in GEO_OUTPUTS]
    sink = BagSink(outputs.get("--output"), outputs.get("--ytvis"), results, factory, fmt=args.format,
                   overlay_video=outputs.get("--overlay"), publish_overlay=bool(settings.node["publish_overlay"]),
                   video_fps=fps, camera_info=cam_topic is not None, extra_outputs=GEO_OUTPUTS if geo else None,
                   keys=keys)
    try:
        code = _run(args, reader, pipe, sink, factory, summary, image_topic, det_topic,
                    query_topic if not explicit_query else None, cam_topic, geo)
    except BaseException:
        sink.close(commit=False)
        raise
    commit = code != EXIT_USAGE  # no image at all: earlier outputs stay as they were
    sink.close(commit=commit)
    _print_summary(args, summary, results, pipe.engine, list(sink.topics.values()), commit)
    return code, summary


def _run(args: argparse.Namespace, reader: Any, pipe: Any, sink: BagSink, factory: MessageFactory,
         summary: ReplaySummary, image_topic: str, det_topic: str | None, query_topic: str | None,
         cam_topic: str | None = None, geo: ReplayGeo | None = None) -> int:
    proc = FrameProcessor(pipe, sink, factory=factory)
    proc.geo = geo.stage if geo is not None else None
    recognizer, counters = pipe.recognizer, proc.counters
    node = pipe.settings.node
    diag_period_ns = int(1e9 * node["diagnostics_period"])
    last_diag: int | None = None
    diag_problems = 0
    det_stamps = array("q")  # compact: a long bag's stamps cost 8 bytes each
    total = reader.message_count(image_topic)
    if args.max_frames:
        total = min(total or args.max_frames, args.max_frames)
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        progress = tqdm(total=total, unit="frame", desc="replay", file=sys.stderr, dynamic_ncols=True,
                        mininterval=0.5 if sys.stderr.isatty() else 10.0)

    last_out: list[Any] = []  # the last emitted frame (final diagnostics)

    def diagnostics(out: Any | None, frame: InputFrame, stamp: int) -> None:
        """As of ``out`` (frames_in: the frames up to it, not those read ahead), or live (the end)."""
        nonlocal last_diag, diag_problems
        last_diag = stamp
        if not sink.wants("diagnostics"):
            return
        vals = proc.diagnostic_values(out)
        problems = int(vals["dropped_frames"]) + int(vals["skipped_inputs"])
        data = proc.diagnostics_message(stamp, f"{NODE_NAME}: pipeline", NODE_NAME, vals, problems - diag_problems,
                                        out)
        diag_problems = problems
        sink.emit("diagnostics", data, frame, stamp)

    def on_output(out: Any) -> None:  # after each emitted frame, in frame order
        last_out[:] = [out]
        if last_diag is None or out.result.stamp - last_diag >= diag_period_ns:
            diagnostics(out, out.frame, out.result.stamp)

    proc.on_output = on_output

    last_in: list[InputFrame] = []  # the last frame read (final diagnostics when every frame was skipped)

    def process(frame: InputFrame) -> None:
        last_in[:] = [frame]
        if geo is not None:
            geo.resolve(frame)
        proc.process(frame)
        if progress is not None:
            progress.update(1)

    t_start = time.perf_counter()
    pending: deque[InputFrame] = deque()
    next_settings: dict[str, Any] = {}
    label_topic = _label_info_topic(pipe, reader.list_topics(), det_topic)
    wanted = [t for t in (image_topic, det_topic, query_topic, cam_topic, label_topic,
                          *(geo.by_topic if geo else ())) if t]
    # detections decoded here (a malformed one is skipped and counted, as the node does), unless the bag's own
    # definition is needed
    decode = {t for t in (query_topic, label_topic) if t} | ({det_topic} if det_topic and reader.list_topics().get(
        det_topic) not in factory.store.fielddefs else set())
    with _Stop() as stop:
        try:
            for m in reader.messages([t for t in wanted if t in reader.list_topics()], decode=decode):
                if stop.signum:
                    break
                if geo is not None and geo.feed(m.topic, m.data):  # frames held for their poses may go
                    while len(pending) > LOOKAHEAD and geo.ready(pending[0], m.log_time_ns, len(pending) - LOOKAHEAD):
                        process(pending.popleft())
                    continue
                if m.topic == label_topic:  # a later class map (the first was read up front)
                    recognizer.set_label_info(m.msg)  # type: ignore[attr-defined]
                elif m.topic == det_topic:
                    try:
                        stamp, dets = (detections_from_msg(m.msg) if m.msg is not None  # the bag's own type
                                       else detections_from_cdr(m.data, m.msgtype, factory.store))
                    except Exception as exc:  # noqa: BLE001 - one bad message is skipped, not fatal
                        counters.skip_input("bad_detections")
                        proc.first_skip = proc.first_skip or f"detections message skipped: {exc}"
                        log.warning("detections message skipped: %s", exc)
                        continue
                    recognizer.add(stamp, dets)  # type: ignore[attr-defined]
                    det_stamps.append(stamp)
                    summary.detections_msgs += 1
                elif m.topic == cam_topic:  # re-published with the next image's header, as the node does
                    next_settings["camera_info"] = m.data
                elif m.topic == query_topic and m.msgtype != STRING_TYPE:
                    counters.skip_input("bad_query")
                    log.warning("ignoring a %s message on the query topic %s (not std_msgs/msg/String)",
                                m.msgtype, query_topic)
                elif m.topic == query_topic:
                    try:  # from the next recorded image on, whatever runs ahead in the pipeline
                        sink.results.add_phrases(parse_query(str(m.msg.data)))
                        next_settings["query"] = str(m.msg.data)
                    except ValueError as exc:
                        counters.skip_input("bad_query")
                        log.warning("ignoring query message: %s", exc)
                else:
                    if args.max_frames and summary.frames_in >= args.max_frames:
                        break
                    counters.image_in()
                    pending.append(InputFrame(m.data, m.msgtype, log_time_ns=m.log_time_ns, index=summary.frames_in,
                                              settings=dict(next_settings) or None))
                    next_settings.clear()
                    summary.frames_in += 1
                    while len(pending) > LOOKAHEAD and (geo is None or geo.ready(
                            pending[0], m.log_time_ns, len(pending) - LOOKAHEAD)):
                        process(pending.popleft())
        except BagError as exc:
            summary.error = str(exc)
        while pending:  # also after a signal: the (at most LOOKAHEAD) frames already read are finished
            process(pending.popleft())
        summary.signal = stop.signum
    proc.finish()
    if last_out:  # the run's totals, at the stamp of the last processed frame
        diagnostics(None, last_out[0].frame, last_out[0].result.stamp)
    elif last_in:  # every frame skipped: the totals still go out (ERROR), at the last frame's recording time
        diagnostics(None, last_in[0], last_in[0].log_time_ns or 0)
    if progress is not None:
        progress.close()
    summary.frames_out = counters.frames_out
    summary.skipped = {**{f"skipped.{k}": v for k, v in counters.skipped.items()},
                       **{f"dropped.{k}": v for k, v in counters.dropped.items()}}
    summary.skipped_frames = counters.skipped_frames + sum(counters.dropped.values())
    summary.skipped_other = sum(counters.other_inputs.values())
    tol_ns = round(float(pipe.settings.recognizer_params.get("stamp_tolerance_s", 0.0)) * 1e9)
    matched = matched_stamps(det_stamps, sink.stamps, tol_ns)  # recognizer.stamp_tolerance_s, as detect() matches
    summary.detections_unmatched = len(set(det_stamps) - matched)
    summary.seconds = time.perf_counter() - t_start
    return _exit_code(summary, proc, image_topic, det_topic, bool(matched))


def _label_info_topic(pipe: Any, topics: dict[str, str], det_topic: str | None) -> str | None:
    """``recognizer.label_info_topic`` (resolved) when the detections back-end reads it and the bag has it."""
    name = str(pipe.settings.recognizer_params.get("label_info_topic", "")) if det_topic else ""
    topic = resolve_topic(name) if name else None
    return topic if topic in topics else None


def _first_label_info(reader: Any, topics: dict[str, str], pipe: Any, det_topic: str | None) -> None:
    """The bag's first LabelInfo applies from the start, as the live node receives a transient-local map
    when it subscribes (before the detections); later ones apply in recorded order."""
    topic = _label_info_topic(pipe, topics, det_topic)
    if topic is None:
        if det_topic and pipe.settings.recognizer_params.get("label_info_topic"):
            log.warning("recognizer.label_info_topic %r is not in the bag: no class map from it",
                        pipe.settings.recognizer_params["label_info_topic"])
        return
    first = next(iter(reader.messages([topic])), None)
    if first is not None:
        pipe.recognizer.set_label_info(first.msg)


def _exit_code(s: ReplaySummary, proc: FrameProcessor, image_topic: str, det_topic: str | None,
               det_matched: bool) -> int:
    st = proc.engine.stats
    if s.signal:
        s.error = f"interrupted by {signal.Signals(s.signal).name} after {s.frames_in} frames; outputs are partial"
        return EXIT_SIGNAL[s.signal]
    if s.error:
        return EXIT_DAMAGED
    if st.recognizer_errors and st.recognizer_ok == 0:
        s.error = f"the recognizer failed on every keyframe ({st.recognizer_errors}): {st.last_error}"
        return EXIT_RECOGNIZER
    if s.frames_in == 0:
        s.error = f"no image on {image_topic!r}"
        return EXIT_USAGE
    if s.skipped:
        first = ", ".join(f"{k}={v}" for k, v in sorted(s.skipped.items()))
        other = f" and {s.skipped_other} other inputs" if s.skipped_other else ""
        s.error = f"{s.skipped_frames} of {s.frames_in} frames{other} skipped ({first}); first: {proc.first_skip}"
        return EXIT_SKIPPED
    if det_topic and s.detections_msgs and not det_matched:
        s.error = f"none of the {s.detections_msgs} detection messages matches an image stamp"
        return EXIT_UNMATCHED
    return 0


def _print_summary(args: argparse.Namespace, s: ReplaySummary, results: YtvisResults, engine: Any,
                   topics: list[str], wrote: bool = True) -> None:
    lengths = results.track_lengths()
    fps = s.frames_out / s.seconds if s.seconds else 0.0
    st = engine.stats
    print(f"replayed {s.frames_in} frames ({s.frames_out} processed, {s.skipped_frames} skipped) "
          f"in {s.seconds:.1f} s = {fps:.1f} fps; {st.segments} segments; query {s.query!r} ({s.query_source})")
    if st.recognizer_errors:
        print(f"recognizer failed on {st.recognizer_errors} of {st.recognizer_errors + st.recognizer_ok} keyframes "
              f"({st.recognizer_timeouts} timed out); last: {st.last_error}")
    if lengths:
        print(f"global tracks: {len(lengths)}; frames per track: median {lengths[len(lengths) // 2]}, "
              f"max {lengths[-1]}; tracks spanning >= 10 segments: "
              f"{sum(n >= 10 * engine.config.keyframe_interval for n in lengths)}")
    if s.detections_unmatched:
        print(f"note: {s.detections_unmatched} detection stamps match no image")
    if not wrote:
        print("nothing written: earlier outputs, if any, are as they were")
        return
    if args.output:
        print(f"wrote {args.output} (topics {', '.join(topics) or 'none'})")
    if args.ytvis:
        print(f"wrote {args.ytvis} (YouTube-VIS results, {len(lengths)} tracks)")
    if args.overlay:
        print(f"wrote {args.overlay} (overlay video)")


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        code, summary = replay(args)
    except (ValueError, RuntimeError, OSError, OutputError) as exc:
        print(f"aerotrack-replay: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("aerotrack-replay: error: interrupted twice; outputs discarded", file=sys.stderr)
        return EXIT_SIGNAL[signal.SIGINT]
    if code:
        print(f"aerotrack-replay: error: {summary.error}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
