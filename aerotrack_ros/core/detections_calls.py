"""How the live node calls the ``detections`` Recognizer: waiting for detections never holds up a frame.

A live detector publishes each image's detections some time after the image (its own latency).
Looking them up inline (``recognizer.threaded:=false``) makes the processing thread wait for them,
up to ``recognizer.wait_s`` per keyframe, while the camera keeps sending: a detector slower than
the camera fills the frame queue and frames are dropped. With :class:`DetectionsCalls` (the node's
default, ``recognizer.threaded: auto``; ``pipeline.build_pipeline(live=True)`` picks it) a keyframe is handled like this:

* its detections are already in (or a later stamp's are, so they will not come): answered at once,
  the keyframe starts the segment (the paper's schedule, the offline replay's);
* otherwise the look-up runs in a worker thread and the keyframe's frame waits for it **only while
  no other frame is queued**: the detections arriving first give the paper's schedule again (a
  detector faster than the camera), the next image arriving first ends the wait — the frame goes out
  with the previous segment and the detections, when they land, are applied through the engine's
  late-result path (new segment on the keyframe image, Segmenter catch-up over the buffered frames,
  ``late_results`` in diagnostics; later than ``recognizer.max_latency_frames`` they are discarded).

So the queue never grows because of the detector, whatever its latency, and no wall-clock grace
period is involved (``recognizer.wait_s`` only bounds how long the worker thread waits at all).
"Arrived first" is decided in the executor thread: the node creates its detections subscription
before the image subscription, and rclpy serves ready subscriptions in creation order, so a
keyframe's detections and the next image that are both waiting are taken detections first; once
they are stored the keyframe's frame takes its result even if the next image is queued meanwhile.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

from aerotrack_ros.core.recognizer_calls import RecognizerJob, RecognizerResult, ThreadedCalls, run_job
from aerotrack_ros.core.types import Detection


class _Notifying:
    """The Recognizer as the worker thread calls it: wakes the waiting frame when ``detect`` returns."""

    def __init__(self, inner: Any, wake: threading.Condition) -> None:
        self.inner, self.wake = inner, wake
        self.returned = 0  # detect calls that have returned (or raised)

    def detect(self, image: Any, phrases: Sequence[str], stamp: int) -> list[Detection]:
        try:
            return self.inner.detect(image, phrases, stamp)
        finally:
            with self.wake:
                self.returned += 1
                self.wake.notify_all()


class DetectionsCalls(ThreadedCalls):
    """Recognizer calls in a worker thread that answer at submit when it can, and otherwise lets the keyframe's
    frame wait for the answer while, and only while, no other input is waiting.

    The Recognizer must have ``decided(stamp) -> bool`` (``DetectionsRecognizer``): true when
    ``detect`` would return without waiting. ``more_input()``: true when another frame is queued (or
    the node is stopping); ``nudge()`` must be called when that changes.
    """

    def __init__(self, recognizer: Any, timeout_s: float = 0.0,
                 more_input: Callable[[], bool] | None = None) -> None:
        self._wake = threading.Condition()
        self._notifying = _Notifying(recognizer, self._wake)
        super().__init__(self._notifying, timeout_s)
        self._expect = 0  # ``returned`` once the submitted job's detect has returned
        self._stamp = 0  # the submitted job's image stamp
        self.inner = recognizer
        self.more_input: Callable[[], bool] = more_input or (lambda: False)
        self._ready: RecognizerResult | None = None
        self._fresh = False  # a job submitted by the current frame, not polled yet

    def nudge(self) -> None:
        with self._wake:
            self._wake.notify_all()

    def submit(self, job: RecognizerJob) -> None:
        if self.busy:
            raise RuntimeError("recognizer worker is busy; check `busy` before submitting")
        if self.inner.decided(job.stamp):
            self._ready = run_job(self.inner, job)
        else:
            self._expect = self._notifying.returned + 1
            self._stamp = job.stamp
            super().submit(job)
            self._fresh = True

    def poll(self) -> RecognizerResult | None:
        if self._ready is not None:
            result, self._ready = self._ready, None
            return result
        call, fresh, self._fresh = self._call, self._fresh, False
        if fresh and call is not None:  # the keyframe's own frame: wait while nothing else is queued
            with self._wake:
                self._wake.wait_for(lambda: self._notifying.returned >= self._expect or self.more_input(),
                                    timeout=self.timeout_s if self.timeout_s > 0 else None)
                returned = self._notifying.returned >= self._expect
            # detect has returned, or its answer is in (the detections were stored before the next
            # image was queued, and the worker thread has not run yet): take the result now
            if returned or self.inner.decided(self._stamp):
                call.done.wait(5.0)
        return super().poll()

    def close(self) -> None:
        self._ready = None
        super().close()
        self.nudge()

