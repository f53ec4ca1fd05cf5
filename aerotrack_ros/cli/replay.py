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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn, Self

from aerotrack_ros.backends.detections import matched_stamps
from aerotrack_ros.bag_input import BagInput, offline_params
from aerotrack_ros.cli.outputs import BagSink, OutputError, check_outputs, check_producible, select_topics
from aerotrack_ros.frames import FrameProcessor, InputFrame
from aerotrack_ros.geo_frames import GEO_OUTPUTS, ReplayGeo
from aerotrack_ros.messages import MessageFactory
from aerotrack_ros.params import NODE_NAME, load_params_file, parse_overrides, resolve, resolve_topic
from aerotrack_ros.pipeline import build_pipeline
from aerotrack_ros.results import YtvisResults

log = logging.getLogger("aerotrack_ros.replay")

EXIT_USAGE, EXIT_DAMAGED, EXIT_SKIPPED, EXIT_UNMATCHED, EXIT_RECOGNIZER = 2, 3, 4, 5, 6
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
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


class UsageError(ValueError):
    """A command line argparse refuses (its message, without the usage line)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="aerotrack-replay", description=__doc__.split("\n\n")[0],
                 epilog="exit codes: 0 ok, 2 bad input, 3 damaged bag, 4 frames skipped, "
                        "5 detections match no image, 6 recognizer failed on every keyframe, 130/143 interrupted")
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


class _Stop:
    """SIGINT/SIGTERM: finish the frame in progress, then stop reading. Installed for the whole run (from
    before the first output is created to after the last is closed): a first signal never interrupts the
    start-up or the closing half-way (a KeyboardInterrupt there once left hidden temporaries behind)."""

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
    with _Stop() as stop:
        return _replay(args, stop)


def _replay(args: argparse.Namespace, stop: _Stop) -> tuple[int, ReplaySummary]:
    params: dict[str, Any] = {}
    for f in args.params_file:  # in order, later files win (as rcl does for the node)
        params.update(load_params_file(f))
    params.update(parse_overrides(args.params))
    resolve(offline_params(params))  # a bad parameter is refused before anything else
    if args.max_frames < 0:
        raise ValueError(f"--max-frames must be >= 0 (0 = all), got {args.max_frames}")
    summary = ReplaySummary()
    if not args.output and not args.ytvis:
        raise ValueError("nothing to write: pass --output OUT.mcap and/or --ytvis RESULTS.json")
    if args.topics and not args.output:
        raise ValueError("--topics selects what --output holds: pass --output OUT.mcap")
    keys = select_topics(args.topics, extra_outputs=GEO_OUTPUTS)
    outputs = {opt: Path(p) for opt, p in (("--output", args.output), ("--ytvis", args.ytvis),
                                           ("--overlay", args.overlay)) if p}
    check_outputs([Path(args.input)], outputs, dir_outputs=("--output",) if args.format == "rosbag2" else ())
    bag = BagInput.open(args.input, params)
    settings = bag.settings
    summary.query, summary.query_source = bag.query, bag.query_source

    pipe = build_pipeline(settings, threaded=False)
    bag.apply_first_label_info(pipe.recognizer)
    factory = MessageFactory()
    geo = ReplayGeo.create(settings.values, bag.topics, factory.store, resolve_topic)  # None unless geo.fix_topic
    results = YtvisResults(pipe.engine.phrases)
    if args.topics:
        check_producible(keys, bag.cam_topic is not None, bool(settings.node["publish_overlay"]), geo is not None)
    elif geo is None:
        keys = [k for k in keys if k not in GEO_OUTPUTS]
    if stop.signum:  # during the start-up (e.g. a model loading): nothing is written
        summary.signal, code = stop.signum, EXIT_SIGNAL[stop.signum]
        summary.error = f"interrupted by {signal.Signals(stop.signum).name} before the first frame; nothing written"
        return code, summary
    sink = BagSink(outputs.get("--output"), outputs.get("--ytvis"), results, factory, fmt=args.format,
                   overlay_video=outputs.get("--overlay"), publish_overlay=bool(settings.node["publish_overlay"]),
                   video_fps=bag.frame_rate(), camera_info=bag.cam_topic is not None,
                   extra_outputs=GEO_OUTPUTS if geo else None, keys=keys)
    try:
        code = _run(args, bag, pipe, sink, factory, summary, stop, geo)
    except BaseException:
        sink.close(commit=False)
        raise
    commit = code != EXIT_USAGE  # no image at all: earlier outputs stay as they were
    sink.close(commit=commit)
    if stop.signum and not summary.signal:  # after the last frame: the outputs are complete, the run still stops
        summary.signal = stop.signum
        summary.error = f"interrupted by {signal.Signals(stop.signum).name} after the last frame; outputs are complete"
        code = EXIT_SIGNAL[stop.signum]
    _print_summary(args, summary, results, pipe.engine, list(sink.topics.values()), commit)
    return code, summary


def _run(args: argparse.Namespace, bag: BagInput, pipe: Any, sink: BagSink, factory: MessageFactory,
         summary: ReplaySummary, stop: _Stop, geo: ReplayGeo | None = None) -> int:
    proc = FrameProcessor(pipe, sink, factory=factory)
    proc.geo = geo.stage if geo is not None else None
    counters = proc.counters
    node = pipe.settings.node
    diag_period_ns = int(1e9 * node["diagnostics_period"])
    last_diag: int | None = None
    total = bag.image_count()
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
        nonlocal last_diag
        last_diag = stamp
        if not sink.wants("diagnostics"):
            return
        vals = proc.diagnostic_values(out)
        data = proc.diagnostics_message(stamp, f"{NODE_NAME}: pipeline", NODE_NAME, vals, counters.new_problems(),
                                        out)
        sink.emit("diagnostics", data, frame, stamp)

    def on_output(out: Any) -> None:  # after each emitted frame, in frame order
        last_out[:] = [out]
        if last_diag is None or out.result.stamp - last_diag >= diag_period_ns:
            diagnostics(out, out.frame, out.result.stamp)

    proc.on_output = on_output

    last_in: list[InputFrame] = []  # the last frame read (final diagnostics when every frame was skipped)

    def process(frame: InputFrame) -> None:
        last_in[:] = [frame]
        proc.process(frame)
        if progress is not None:
            progress.update(1)

    t_start = time.perf_counter()
    read = bag.read(proc, process, results=sink.results, geo=geo, stop=lambda: bool(stop.signum),
                    max_frames=args.max_frames)
    summary.signal = stop.signum
    summary.frames_in, summary.detections_msgs, summary.error = read.frames_in, read.detections_msgs, read.error
    proc.finish()
    if last_out:  # the run's totals, at the stamp of the last processed frame
        diagnostics(None, last_out[0].frame, last_out[0].result.stamp)
    elif last_in:  # every frame skipped: the totals still go out (ERROR), at the last frame's recording time
        diagnostics(None, last_in[0], last_in[0].log_time_ns or 0)
    if progress is not None:
        progress.close()
    summary.frames_out = counters.frames_out
    summary.skipped = counters.flat("skipped", "dropped")
    summary.skipped_frames = counters.skipped_frames + sum(counters.dropped.values())
    summary.skipped_other = sum(counters.other_inputs.values())
    tol_ns = round(float(pipe.settings.recognizer_params.get("stamp_tolerance_s", 0.0)) * 1e9)
    matched = matched_stamps(read.det_stamps, sink.stamps, tol_ns)  # recognizer.stamp_tolerance_s, as detect()
    summary.detections_unmatched = len(set(read.det_stamps) - matched)
    summary.seconds = time.perf_counter() - t_start
    return _exit_code(summary, proc, bag.image_topic, bag.det_topic, bool(matched))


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


def run(argv: list[str] | None = None) -> tuple[int, str]:
    """The command without its error line: (exit code, one-line reason, "" on success). ``main`` prints
    the reason; aerotrack-batch keeps it as the job's reason. SystemExit only for ``--help``."""
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except UsageError as exc:
        ap.print_usage(sys.stderr)
        return EXIT_USAGE, str(exc)
    try:
        code, summary = replay(args)
    except (ValueError, RuntimeError, OSError, OutputError) as exc:
        return EXIT_USAGE, " ".join(str(exc).split())
    except KeyboardInterrupt:
        return EXIT_SIGNAL[signal.SIGINT], "interrupted twice; outputs discarded"
    return code, summary.error if code else ""


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    code, reason = run(argv)
    if code:
        print(f"aerotrack-replay: error: {reason}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
