"""The node's processing thread: bounded frame queue → FrameProcessor (in frame order) → publishers.

The image callback only appends the raw CDR bytes (``put``); when the queue is full the OLDEST
frame is dropped and counted (``dropped.queue_full``), so memory never grows with a backlog and
the executor never waits for processing. Everything else (deserialise, checks, engine, encode,
publish) is the shared :class:`~aerotrack_ros.frames.FrameProcessor`, the same as replay's.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from aerotrack_ros.frames import FrameOutput, FrameProcessor, InputFrame

log = logging.getLogger("aerotrack_ros.node")


class RclpySink:
    """The processor's sink in the node: raw CDR bytes to rclpy publishers.

    ``wants`` is false for an output nobody subscribes to (the label image and overlay are then not
    even built); ``instances`` is always built (it is the node's one output per frame).
    """

    ALWAYS = ("instances",)

    def __init__(self, publishers: dict[str, Any]) -> None:
        self.publishers = publishers

    def wants(self, key: str) -> bool:
        pub = self.publishers.get(key)
        return pub is not None and (key in self.ALWAYS or pub.get_subscription_count() > 0)

    def emit(self, key: str, data: bytes, frame: InputFrame, stamp_ns: int) -> None:
        pub = self.publishers.get(key)
        if pub is not None:
            pub.publish(data)

    def frame_done(self, frame: InputFrame, out: FrameOutput | None) -> None:
        """Nothing to do per frame in the node."""


class FrameWorker:
    """Owns the frame queue and the processing thread of one activation of the node."""

    def __init__(self, processor: FrameProcessor, msgtype: str, queue_size: int) -> None:
        self.processor = processor
        self.counters = processor.counters
        self.msgtype = msgtype
        self.queue_size = max(1, int(queue_size))
        self.wake: Callable[[], None] | None = None  # called when input arrives or stop is asked (DetectionsCalls.nudge)
        self._queue: deque[InputFrame] = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._index = 0
        self._thread = threading.Thread(target=self._run, name="aerotrack-processing", daemon=True)

    # -- called from ROS callbacks (executor thread) ------------------------------------------------
    def put(self, raw: bytes, recv_ns: int) -> None:
        """Enqueue one raw image message; never blocks on processing."""
        with self._cond:
            if len(self._queue) >= self.queue_size:
                self._queue.popleft()
                self.counters.drop("queue_full")
            self._queue.append(InputFrame(raw, self.msgtype, recv_ns=recv_ns, index=self._index))
            self._index += 1
            self._cond.notify()
        if self.wake is not None:
            self.wake()

    @property
    def queue_depth(self) -> int:
        return len(self._queue)

    def has_input(self) -> bool:
        """A frame is waiting in the queue, or the worker is stopping: a keyframe's wait for its detections
        ends (core/detections_calls.py)."""
        return bool(self._queue) or self._stop.is_set()

    # -- thread --------------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        """Finish the frame in progress, drop (count) the queued ones, end the engine's stream."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self.wake is not None:
            self.wake()
        if self._thread.is_alive():
            self._thread.join(timeout)
        with self._cond:
            if self._queue:
                self.counters.drop("shutdown", len(self._queue))
            self._queue.clear()
        self.processor.finish()

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._cond:
                if not self._queue:
                    self._cond.wait(0.1)
                    continue
                frame = self._queue.popleft()
            self.processor.process(frame)  # never raises: bad frames are skipped and counted
            if self.wake is not None:  # the frame moved from the queue into the frame path: re-check
                self.wake()
