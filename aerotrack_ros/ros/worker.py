"""The node's processing thread: bounded frame queue → engine.push in frame order → publish.

The image callback only appends the raw CDR bytes (``put``); when the queue is full the OLDEST
frame is dropped and counted (``queue_full``), so memory never grows with a backlog. Everything
else (deserialise, convert, checks, engine, RLE, serialise, publish) runs here, one frame at a time.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from aerotrack_ros.bag import image_to_rgb, stamp_to_ns
from aerotrack_ros.core.types import FrameResult
from aerotrack_ros.messages import IMAGE_TYPE, INSTANCES_TYPE, MessageFactory, encode_instances
from aerotrack_ros.overlay import render
from aerotrack_ros.pipeline import Pipeline
from aerotrack_ros.ros.diagnostics import NodeCounters

log = logging.getLogger("aerotrack_ros.node")

TOPIC_KEYS = ("instances", "label_image", "overlay")


def skip_cause(reason: str) -> str:
    """A short counter key for a bad-input reason (the message of the ValueError)."""
    r = reason.lower()
    for key, words in (
        ("unsupported_encoding", ("unsupported image encoding", "unsupported compressedimage format")),
        ("corrupt_compressed", ("does not decode",)),
        ("empty_data", ("data has 0 bytes", "(0 bytes")),
        ("size_mismatch", ("step", "bytes, ")),
        ("invalid_size", ("invalid size",)),
        ("too_large", ("exceeds", "max_image_pixels")),
        ("size_changed", ("size changed",)),
        ("duplicate_stamp", ("duplicate",)),
        ("out_of_order", ("out of order", "older than")),
        ("deserialize", ("deserialis", "cdr")),
    ):
        if any(w in r for w in words):
            return key
    return "bad_frame"


@dataclass
class LastFrame:
    active_tracks: int = 0
    lost_tracks: int = 0


class FrameWorker:
    """Owns the frame queue and the processing thread of one activation of the node."""

    def __init__(self, pipeline: Pipeline, factory: MessageFactory, counters: NodeCounters,
                 publish: Callable[[str, bytes], None], image_msgtype: str, queue_size: int,
                 max_image_pixels: int, overlay_max_rate: float, want_overlay: Callable[[], bool]) -> None:
        self.pipeline = pipeline
        self.engine = pipeline.engine
        self.factory = factory
        self.counters = counters
        self.publish = publish
        self.image_msgtype = image_msgtype
        self.queue_size = max(1, int(queue_size))
        self.max_image_pixels = int(max_image_pixels)
        self.overlay_period_ns = int(1e9 / overlay_max_rate) if overlay_max_rate > 0 else 0
        self.want_overlay = want_overlay
        self.last = LastFrame()
        self._queue: deque[tuple[bytes, int]] = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._staged: dict[str, Any] = {}
        self._staged_lock = threading.Lock()
        self._last_stamp: int | None = None
        self._last_overlay: int | None = None
        self._thread = threading.Thread(target=self._run, name="aerotrack-processing", daemon=True)

    # -- called from ROS callbacks (executor thread) ------------------------------------------------
    def put(self, raw: bytes, recv_ns: int) -> None:
        """Enqueue one raw image message; never blocks on processing."""
        with self._cond:
            if len(self._queue) >= self.queue_size:
                self._queue.popleft()
                self.counters.drop("queue_full")
            self._queue.append((raw, recv_ns))
            self._cond.notify()

    def stage(self, **changes: Any) -> None:
        """Apply ``query=str``, ``recognizer=RecognizerConfig``, ``lia=LIAConfig``, ``overlay_max_rate``
        between two frames (the engine uses them from its next keyframe / segment)."""
        with self._staged_lock:
            self._staged.update(changes)

    @property
    def queue_depth(self) -> int:
        return len(self._queue)

    # -- thread --------------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        """Finish the frame in progress, drop (count) the queued ones, end the engine's stream."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)
        with self._cond:
            for _ in self._queue:
                self.counters.drop("shutdown")
            self._queue.clear()
        self.engine.finish()

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._cond:
                if not self._queue:
                    self._cond.wait(0.1)
                    continue
                raw, recv_ns = self._queue.popleft()
            try:
                self.process(raw, recv_ns)
            except Exception:  # the stream goes on; the failure is logged and counted
                log.exception("frame processing failed")
                self.counters.skip("internal_error")

    def _apply_staged(self) -> None:
        with self._staged_lock:
            staged, self._staged = self._staged, {}
        if "query" in staged:
            self.engine.set_query(staged["query"])
        self.engine.reconfigure(recognizer_config=staged.get("recognizer"), lia_config=staged.get("lia"))
        if "overlay_max_rate" in staged:
            rate = float(staged["overlay_max_rate"])
            self.overlay_period_ns = int(1e9 / rate) if rate > 0 else 0

    # -- one frame -----------------------------------------------------------------------------------
    def decode(self, raw: bytes) -> tuple[np.ndarray, int, str]:
        """Raw CDR → (RGB image, stamp ns, frame_id); ``ValueError`` for a bad image."""
        try:
            msg = self.factory.store.deserialize_cdr(raw, self.image_msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises several error classes
            raise ValueError(f"message does not deserialise as {self.image_msgtype}: {exc}") from None
        stamp, frame_id = stamp_to_ns(msg.header.stamp), str(msg.header.frame_id)
        if hasattr(msg, "width") and int(msg.width) * int(msg.height) > self.max_image_pixels:
            raise ValueError(f"image {msg.width}x{msg.height} exceeds max_image_pixels={self.max_image_pixels}")
        rgb = image_to_rgb(msg)
        if rgb.shape[0] * rgb.shape[1] > self.max_image_pixels:
            raise ValueError(f"image {rgb.shape[1]}x{rgb.shape[0]} exceeds max_image_pixels={self.max_image_pixels}")
        if self._last_stamp is not None and stamp <= self._last_stamp:
            kind = "duplicate" if stamp == self._last_stamp else "out of order (older than the previous image)"
            raise ValueError(f"image stamp {stamp} is {kind} {self._last_stamp}")
        return rgb, stamp, frame_id

    def process(self, raw: bytes, recv_ns: int) -> FrameResult | None:
        t0 = time.perf_counter()
        self._apply_staged()
        try:
            rgb, stamp, frame_id = self.decode(raw)
            result = self.engine.push(rgb, stamp, frame_id)
        except ValueError as exc:
            cause = skip_cause(str(exc))
            self.counters.skip(cause)
            log.warning("image skipped (%s): %s", cause, exc)
            return None
        self._last_stamp = stamp
        self.publish_result(rgb, result)
        self.last = LastFrame(len(self.engine.lia.active_ids) if self.engine.lia else 0, result.lost_tracks)
        self.counters.frame_out((time.monotonic_ns() - recv_ns) / 1e6, (time.perf_counter() - t0) * 1e3)
        return result

    def publish_result(self, rgb: np.ndarray, result: FrameResult) -> None:
        f = self.factory
        encoded = encode_instances(result)
        self.publish("instances", f.serialize(f.instances(result, encoded), INSTANCES_TYPE))
        self.publish("label_image", f.serialize(f.label_image(result), IMAGE_TYPE))
        if (self.overlay_period_ns and self.want_overlay()
                and (self._last_overlay is None or result.stamp - self._last_overlay >= self.overlay_period_ns)):
            self._last_overlay = result.stamp
            over = f.image(render(rgb, result), "rgb8", result.stamp, result.frame_id)
            self.publish("overlay", f.serialize(over, IMAGE_TYPE))
