"""One frame path for the live node and the offline replay.

    raw image message ──► FrameProcessor.process(frame)
                            decode (declared size checked before decoding)      InputError(cause)
                            stamp policy (duplicate / out of order / new stream)
                            settings staged between frames (query, thresholds, lia.*)
                            engine.push(image, stamp) ──► FrameResult
                            encode once (RLE from crops, label image, overlay)
                            sink.emit(topic, CDR bytes, frame)
                                  ├── BagSink   (cli/outputs.py: MCAP + YouTube-VIS)
                                  └── RclpySink (ros/worker.py: publishers)

Both callers therefore count the same things under the same keys, apply the same bad-input policy
and emit byte-identical messages. No rclpy here: ``ros/`` and ``cli/`` import this module.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from aerotrack_ros.bag import image_to_rgb, stamp_to_ns
from aerotrack_ros.core.errors import DeserializeError, DuplicateStamp, InputError, StampOutOfOrder, cause_of
from aerotrack_ros.core.recognizer import parse_query
from aerotrack_ros.core.types import FrameResult
from aerotrack_ros.frame_counters import FrameCounters
from aerotrack_ros.frame_health import FrameDiagnostics
from aerotrack_ros.frame_options import FrameOptions
from aerotrack_ros.geo.stage import GeoStage
from aerotrack_ros.geo_frames import emit_geo
from aerotrack_ros.messages import (
    CAMERA_INFO_TYPE,
    COMPRESSED_TYPE,
    DIAGNOSTICS_TYPE,
    IMAGE_ANNOTATIONS_TYPE,
    IMAGE_TYPE,
    INSTANCES_TYPE,
    TRACKS_TYPE,
    VISION_DETECTIONS,
    MessageFactory,
    encode_instances,
)
from aerotrack_ros.overlay import render
from aerotrack_ros.pipeline import Pipeline
from aerotrack_ros.throttle import Throttle

log = logging.getLogger("aerotrack_ros.frames")

# Output keys → message type. The node publishes ``~/KEY`` (``/diagnostics`` absolute), replay writes
# ``/<node name>/KEY``: the same topics for a node named ``aerotrack`` at the root namespace.
# Every one but instances and diagnostics is built only while consumed (a subscriber; replay: always).
OUTPUTS: dict[str, str] = {
    "instances": INSTANCES_TYPE,
    "detections": VISION_DETECTIONS,
    "tracks": TRACKS_TYPE,
    "label_image": IMAGE_TYPE,
    "overlay": IMAGE_TYPE,
    "overlay/compressed": COMPRESSED_TYPE,
    "annotations": IMAGE_ANNOTATIONS_TYPE,
    "camera_info": CAMERA_INFO_TYPE,
    "diagnostics": DIAGNOSTICS_TYPE,
}
OVERLAYS = ("overlay", "overlay/compressed")  # one rendering, one rate limit


@dataclass
class InputFrame:
    """One raw image message as it arrived: CDR bytes of ``msgtype`` plus where/when it came from."""

    data: bytes
    msgtype: str
    recv_ns: int = 0  # monotonic receive time (node: latency); 0 = unknown
    log_time_ns: int | None = None  # recorded time (replay); None = the header stamp
    index: int = 0  # 0-based position in the input (replay: the YouTube-VIS frame slot)
    settings: dict[str, Any] | None = None  # staged just before this frame (replay: a recorded query message)
    geo_pose: object | None = None  # replay: the camera pose at this frame, resolved when it was read (geo)


@dataclass
class _Decoded:
    frame: InputFrame
    t0: float
    rgb: np.ndarray | None = None
    stamp: int = 0
    frame_id: str = ""
    error: BaseException | None = None


@dataclass
class FrameOutput:
    """What one processed frame produced; the overlay is rendered at most once, on first use."""

    frame: InputFrame
    rgb: np.ndarray
    result: FrameResult
    rles: dict[int, dict]
    t0: float = 0.0  # perf_counter when its decoding ended (processing time)
    camera_info: object | None = None  # the CameraInfo received last before this frame (deserialised)
    geo: object | None = None  # its geo tracks (geo_frames), computed in the engine stage
    _overlay: np.ndarray | None = None

    def overlay(self) -> np.ndarray:
        if self._overlay is None:
            self._overlay = render(self.rgb, self.result)
        return self._overlay


class Sink(Protocol):
    """Where the processor's messages go (publishers, or a bag + results file)."""

    def wants(self, key: str) -> bool:
        """Whether output ``key`` is consumed now (e.g. has a subscriber); unwanted ones are not built."""
        ...

    def emit(self, key: str, data: bytes, frame: InputFrame, stamp_ns: int) -> None:
        """One serialised message of output ``key`` for ``frame`` (header stamp ``stamp_ns``)."""
        ...

    def frame_done(self, frame: InputFrame, out: FrameOutput | None) -> None:
        """After every input frame: its output, or ``None`` when it was skipped."""
        ...


class FrameProcessor(FrameDiagnostics):
    """decode → check → ``engine.push`` → encode → ``sink.emit``, one frame at a time, in order.

    ``process`` never raises for a bad frame: it is skipped and counted under its cause (a log line,
    throttled per cause). Settings staged with :meth:`stage` (any thread) apply before the next frame.
    Stamp policy (one for node and replay): a stamp equal to the previous one is skipped
    (``duplicate_stamp``); one older by at most ``stamp_jump_s`` is skipped (``out_of_order``); one
    older by more starts a new stream (``engine.reset_stream``: LIA bank cleared, ids keep counting
    up; counted as ``stream_restarts``).
    """

    def __init__(self, pipeline: Pipeline, sink: Sink, options: FrameOptions | None = None,
                 factory: MessageFactory | None = None, counters: FrameCounters | None = None) -> None:
        self.pipeline = pipeline
        self.engine = pipeline.engine
        self.sink = sink
        self.options = options or FrameOptions.from_settings(pipeline.settings.node)
        self.factory = factory or MessageFactory()
        self.counters = counters or FrameCounters()
        self._staged: dict[str, Any] = {}
        self._staged_lock = threading.Lock()
        self._last_stamp: int | None = None
        self._last_overlay: int | None = None
        self._camera_info: object | None = None  # the last CameraInfo staged (stage 2 hands it to its frame)
        self._warns = Throttle()
        self.last_result: FrameResult | None = None  # the last frame emitted
        self._engine_result: FrameResult | None = None  # the last frame through the engine
        self.first_skip = ""  # the first skipped frame and why (replay's error line)
        self.on_output: Callable[[FrameOutput], None] | None = None  # after each emitted frame (stage 3)
        self.geo: GeoStage | None = None  # geo-referenced tracks (geo.fix_topic set): geo_frames.py

    # -- settings ---------------------------------------------------------------------------------
    def stage(self, **changes: Any) -> None:
        """Stage ``query=str``, ``recognizer=RecognizerConfig``, ``recognizer_fields={name: value}`` (the
        Recognizer back-end's own fields, e.g. its threshold), ``lia=LIAConfig``, ``overlay_max_rate``,
        ``publish_overlay``, ``camera_info=CDR bytes`` (thread-safe); they apply before the next frame (the
        engine uses a new query and Recognizer thresholds from its next keyframe). A bad query raises
        ``ValueError`` here."""
        if "query" in changes:
            parse_query(str(changes["query"]))
        with self._staged_lock:
            self._staged.update(changes)

    def _apply_staged(self) -> None:
        with self._staged_lock:
            staged, self._staged = self._staged, {}
        if not staged:
            return
        if "query" in staged:
            self.engine.set_query(staged["query"])
        self.engine.reconfigure(recognizer_config=staged.get("recognizer"), lia_config=staged.get("lia"))
        fields = staged.get("recognizer_fields")
        rec = self.pipeline.recognizer
        if fields and dataclasses.is_dataclass(getattr(rec, "config", None)):
            # the back-end's own threshold follows a runtime score_threshold (one effective threshold)
            own = {k: v for k, v in fields.items() if hasattr(rec.config, k)}
            if own:
                rec.config = dataclasses.replace(rec.config, **own)  # type: ignore[union-attr]
        if "overlay_max_rate" in staged:
            self.options.overlay_max_rate = float(staged["overlay_max_rate"])
        if "publish_overlay" in staged:
            self.options.publish_overlay = bool(staged["publish_overlay"])
        if "camera_info" in staged:
            try:
                self._camera_info = self.factory.store.deserialize_cdr(bytes(staged["camera_info"]), CAMERA_INFO_TYPE)
            except Exception as exc:  # noqa: BLE001 - a bad message is skipped (the last good one stays)
                self.counters.skip_input("bad_camera_info")
                self.warn_throttled("camera_info", f"CameraInfo message skipped: does not deserialise: {exc}")

    # -- one frame ------------------------------------------------------------------------------------
    def decode(self, frame: InputFrame) -> tuple[np.ndarray, int, str]:
        """Raw CDR → (RGB image, stamp ns, frame_id); an ``InputError`` for a bad image."""
        try:
            msg = self.factory.store.deserialize_cdr(frame.data, frame.msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises several error classes
            raise DeserializeError(f"message does not deserialise as {frame.msgtype}: {exc}") from None
        rgb = image_to_rgb(msg, self.options.max_image_pixels)
        return rgb, stamp_to_ns(msg.header.stamp), str(msg.header.frame_id)

    def _check_stamp(self, stamp: int) -> None:
        last = self._last_stamp
        if last is None or stamp > last:
            return
        if last - stamp > self.options.stamp_jump_s * 1e9:
            log.warning("image stamp jumped back %.3f s (looped bag or clock reset): new stream; "
                        "the LIA bank is cleared, global ids keep counting up", (last - stamp) / 1e9)
            self.engine.reset_stream()
            if self.geo is not None:
                self.geo.reset_stream()
            self._last_overlay = None
            return
        if stamp == last:
            raise DuplicateStamp(f"image stamp {stamp} is a duplicate of the previous image's")
        raise StampOutOfOrder(f"image stamp {stamp} is older than the previous image's {last} (out of order)")

    # The three stages of one frame, run in a row by ``process``.
    def stage_decode(self, frame: InputFrame) -> _Decoded:
        """Stage 1: raw CDR → image, stamp, frame_id; or the error."""
        try:
            rgb, stamp, frame_id = self.decode(frame)
            return _Decoded(frame, time.perf_counter(), rgb, stamp, frame_id)
        except Exception as exc:  # noqa: BLE001 - classified in stage 2, in frame order
            return _Decoded(frame, time.perf_counter(), error=exc)

    def stage_engine(self, d: _Decoded) -> FrameOutput | None:
        """Stage 2 (the stream's state, frame order): settings, stamp policy, ``engine.push``."""
        try:
            if d.frame.settings:
                self.stage(**d.frame.settings)
            self._apply_staged()
            if d.error is not None:
                raise d.error
            self._check_stamp(d.stamp)
            result = self.engine.push(d.rgb, d.stamp, d.frame_id)  # type: ignore[arg-type]
            self._last_stamp = d.stamp
            self._engine_result = result
            geo = self.geo.compute_safe(result, self._camera_info, d.frame) if self.geo is not None else None
            return FrameOutput(d.frame, d.rgb, result, {}, t0=d.t0, camera_info=self._camera_info,  # type: ignore[arg-type]
                               geo=geo)
        except InputError as exc:
            self._skip(d.frame, cause_of(exc), str(exc))
        except Exception as exc:  # a bug on one frame must not end the stream: counted, logged
            log.exception("frame %d: processing failed", d.frame.index)
            self._skip(d.frame, "internal_error", f"{type(exc).__name__}: {exc}")
        return None

    def stage_emit(self, frame: InputFrame, out: FrameOutput | None) -> FrameResult | None:
        """Stage 3 (frame order): encode (RLE from crops, messages, overlay) and emit; for a
        skipped frame (``out`` None) only the sink's per-frame bookkeeping."""
        if out is None:
            self.sink.frame_done(frame, None)
            return None
        try:
            out.rles.update(encode_instances(out.result))
            self._emit(out)
        except Exception as exc:
            log.exception("frame %d: output failed", out.frame.index)
            self._skip(out.frame, "internal_error", f"{type(exc).__name__}: {exc}")
            self.sink.frame_done(out.frame, None)
            return None
        self.sink.frame_done(out.frame, out)
        self.last_result = out.result
        if self.on_output is not None:
            self.on_output(out)
        latency = (time.monotonic_ns() - out.frame.recv_ns) / 1e6 if out.frame.recv_ns else None
        self.counters.frame_out(latency, (time.perf_counter() - out.t0) * 1e3)
        return out.result

    def process(self, frame: InputFrame) -> FrameResult | None:
        """Process one frame: its output is emitted, or it is skipped and counted. Never raises."""
        return self.stage_emit(frame, self.stage_engine(self.stage_decode(frame)))

    def _skip(self, frame: InputFrame, cause: str, reason: str) -> None:
        self.counters.skip(cause)
        self.first_skip = self.first_skip or f"frame {frame.index}: {reason}"
        self.warn_throttled(cause, f"frame {frame.index} skipped ({cause}): {reason}")

    def _emit(self, out: FrameOutput) -> None:
        f, r, sink = self.factory, out.result, self.sink

        def emit(key: str, msg: object, msgtype: str | None = None) -> None:
            sink.emit(key, f.serialize(msg, msgtype) if msgtype else msg, out.frame, r.stamp)  # type: ignore[arg-type]
            self.counters.mark_built(key)

        # the per-object messages are written straight to CDR (msg_encode: the same bytes as serialize())
        if sink.wants("instances"):  # the node: always (its one output per frame); replay: unless --topics
            emit("instances", f.instances_cdr(r, out.rles))
        if sink.wants("detections"):
            emit("detections", f.detections_cdr(r))
        if sink.wants("tracks"):
            emit("tracks", f.tracks_cdr(r))
        if sink.wants("annotations"):
            emit("annotations", f.annotations_cdr(r, self.options.annotations_simplify_px))
        if out.camera_info is not None and sink.wants("camera_info"):
            emit("camera_info", f.camera_info(out.camera_info, r.stamp, r.frame_id), CAMERA_INFO_TYPE)
        if out.geo is not None:
            emit_geo(f, out.geo, emit, sink.wants)  # type: ignore[arg-type]
        if sink.wants("label_image"):
            emit("label_image", f.label_image(r), IMAGE_TYPE)
        period = int(1e9 / self.options.overlay_max_rate) if self.options.overlay_max_rate > 0 else 0
        wanted = [k for k in OVERLAYS if sink.wants(k)] if self.options.publish_overlay else []
        if wanted and (self._last_overlay is None or r.stamp - self._last_overlay >= period):
            self._last_overlay = r.stamp
            if "overlay" in wanted:
                emit("overlay", f.image(out.overlay(), "rgb8", r.stamp, r.frame_id), IMAGE_TYPE)
            if "overlay/compressed" in wanted:
                emit("overlay/compressed", f.compressed(out.overlay(), self.options.overlay_jpeg_quality, r.stamp,
                                                        r.frame_id), COMPRESSED_TYPE)

    def warn_throttled(self, key: str, text: str) -> None:
        if self._warns.ready(key):
            log.warning(text)

    def finish(self) -> None:
        """End the stream (the engine's live segment ends, tracks age); the Recognizer calls stop."""
        self.engine.finish()
