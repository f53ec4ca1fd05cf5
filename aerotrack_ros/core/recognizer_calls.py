"""Recognizer calls: where the engine's keyframe jobs run — inline (offline replay) or in a worker
thread (live node). ``pipeline.build_pipeline`` picks one and hands it to the engine (``calls=``).

Both take a keyframe job and hand back its result when polled; the engine decides what a late
result means (see ``engine.py``). They run at most one job at a time, so a model is never called
concurrently. With ``timeout_s`` > 0 a job that runs longer is abandoned: its result is an
error (``timed_out``), the stream goes on, and the calls stay ``busy`` (later keyframes are
skipped) until the abandoned call returns — threads cannot be killed, so a hung model is reported
(``hung``), never called a second time.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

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
    timed_out: bool = False


class RecognizerCalls(Protocol):
    """What the engine calls (:class:`InlineCalls`, :class:`ThreadedCalls`, ``DetectionsCalls``)."""

    @property
    def busy(self) -> bool: ...

    def submit(self, job: RecognizerJob) -> None: ...

    def poll(self) -> RecognizerResult | None: ...

    def close(self) -> None: ...


def run_job(recognizer: Recognizer, job: RecognizerJob) -> RecognizerResult:
    """Run one job; an exception becomes ``error`` so a failing model never kills the stream."""
    t0 = time.perf_counter()
    try:
        dets = list(recognizer.detect(job.image, list(job.phrases), job.stamp))
        return RecognizerResult(job.keyframe_index, dets, time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - any backend failure is reported, not raised
        log.warning("recognizer failed on keyframe %d: %s", job.keyframe_index, exc)
        return RecognizerResult(job.keyframe_index, [], time.perf_counter() - t0, f"{type(exc).__name__}: {exc}")


class _Call:
    """One job on its own daemon thread (a hung model must not keep the process from exiting)."""

    def __init__(self, recognizer: Recognizer, job: RecognizerJob) -> None:
        self.job = job
        self.result: RecognizerResult | None = None
        self.done = threading.Event()
        self.started = time.monotonic()
        threading.Thread(target=self._run, args=(recognizer,), name="aerotrack-recognizer", daemon=True).start()

    def _run(self, recognizer: Recognizer) -> None:
        self.result = run_job(recognizer, self.job)
        self.done.set()

    def timed_out_result(self, timeout_s: float) -> RecognizerResult:
        log.warning("recognizer on keyframe %d ran past recognizer.timeout_s = %g s; keyframe abandoned",
                    self.job.keyframe_index, timeout_s)
        return RecognizerResult(self.job.keyframe_index, [], time.monotonic() - self.started,
                                f"TimeoutError: no result within recognizer.timeout_s = {timeout_s:g} s", True)


class _Calls:

    def __init__(self, recognizer: Recognizer, timeout_s: float = 0.0) -> None:
        self.recognizer = recognizer
        self.timeout_s = float(timeout_s)
        self._abandoned: _Call | None = None  # a timed-out call that has not returned yet

    @property
    def hung(self) -> bool:
        """True while an abandoned (timed-out) call is still running."""
        if self._abandoned is not None and self._abandoned.done.is_set():
            self._abandoned = None
        return self._abandoned is not None


class InlineCalls(_Calls):
    """Runs the Recognizer at submit: the result is ready at the keyframe itself (the paper)."""

    def __init__(self, recognizer: Recognizer, timeout_s: float = 0.0) -> None:
        super().__init__(recognizer, timeout_s)
        self._result: RecognizerResult | None = None

    @property
    def busy(self) -> bool:
        return self.hung

    def submit(self, job: RecognizerJob) -> None:
        if self.timeout_s <= 0:
            self._result = run_job(self.recognizer, job)
            return
        call = _Call(self.recognizer, job)
        if call.done.wait(self.timeout_s):
            self._result = call.result
        else:
            self._abandoned = call
            self._result = call.timed_out_result(self.timeout_s)

    def poll(self) -> RecognizerResult | None:
        result, self._result = self._result, None
        return result

    def close(self) -> None:
        self._result = None


class ThreadedCalls(_Calls):
    """Runs the Recognizer in a worker thread; ``poll`` never waits for the model."""

    def __init__(self, recognizer: Recognizer, timeout_s: float = 0.0) -> None:
        super().__init__(recognizer, timeout_s)
        self._call: _Call | None = None

    @property
    def busy(self) -> bool:
        return (self._call is not None and not self._call.done.is_set()) or self.hung

    def submit(self, job: RecognizerJob) -> None:
        if self.busy:
            raise RuntimeError("recognizer worker is busy; check `busy` before submitting")
        self._call = _Call(self.recognizer, job)

    def poll(self) -> RecognizerResult | None:
        call = self._call
        if call is None:
            return None
        if call.done.is_set():
            self._call = None
            return call.result
        if self.timeout_s > 0 and time.monotonic() - call.started > self.timeout_s:
            self._call, self._abandoned = None, call
            return call.timed_out_result(self.timeout_s)
        return None

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the running job ends, leaving its result for ``poll`` (tests, shutdown)."""
        return True if self._call is None else self._call.done.wait(timeout)

    def close(self) -> None:
        self._call = None
