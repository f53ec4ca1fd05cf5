"""Where the Recognizer runs: inline (offline replay) or in one worker thread (live node).

Both runners take a keyframe job and hand back its result when polled; the engine decides what a
late result means (see ``engine.py``). A runner runs at most one job at a time.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from aerotrack_ros.core.protocols import Recognizer
from aerotrack_ros.core.types import Detection

log = logging.getLogger(__name__)


@dataclass
class RecognizerJob:
    keyframe_index: int
    image: np.ndarray
    phrases: Sequence[str]
    stamp: int


@dataclass
class RecognizerResult:
    keyframe_index: int
    detections: list[Detection] = field(default_factory=list)
    latency_s: float = 0.0
    error: str | None = None


def run_job(recognizer: Recognizer, job: RecognizerJob) -> RecognizerResult:
    """Run one job; an exception becomes ``error`` so a failing model never kills the stream."""
    t0 = time.perf_counter()
    try:
        dets = list(recognizer.detect(job.image, list(job.phrases), job.stamp))
        return RecognizerResult(job.keyframe_index, dets, time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - any backend failure is reported, not raised
        log.warning("recognizer failed on keyframe %d: %s", job.keyframe_index, exc)
        return RecognizerResult(job.keyframe_index, [], time.perf_counter() - t0, f"{type(exc).__name__}: {exc}")


class SyncRunner:
    """Runs the Recognizer inline at submit: the result is ready at the keyframe itself (the paper)."""

    def __init__(self, recognizer: Recognizer) -> None:
        self.recognizer = recognizer
        self._result: RecognizerResult | None = None

    @property
    def busy(self) -> bool:
        return False

    def submit(self, job: RecognizerJob) -> None:
        self._result = run_job(self.recognizer, job)

    def poll(self) -> RecognizerResult | None:
        result, self._result = self._result, None
        return result

    def close(self) -> None:
        self._result = None


class ThreadedRunner:
    """Runs the Recognizer in one worker thread; ``poll`` never waits for the model."""

    def __init__(self, recognizer: Recognizer) -> None:
        self.recognizer = recognizer
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="aerotrack-recognizer")
        self._future: Future[RecognizerResult] | None = None

    @property
    def busy(self) -> bool:
        return self._future is not None and not self._future.done()

    def submit(self, job: RecognizerJob) -> None:
        if self.busy:
            raise RuntimeError("recognizer worker is busy; check `busy` before submitting")
        self._future = self._pool.submit(run_job, self.recognizer, job)

    def poll(self) -> RecognizerResult | None:
        if self._future is None or not self._future.done():
            return None
        result, self._future = self._future.result(), None
        return result

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the running job ends, leaving its result for ``poll`` (tests, shutdown)."""
        if self._future is None:
            return True
        try:
            self._future.exception(timeout=timeout)
        except TimeoutError:
            return False
        return True

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._future = None
