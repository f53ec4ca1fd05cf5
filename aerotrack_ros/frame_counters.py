"""What happened to the input of the frame path (node and replay count the same things under the same keys).

The one flattening of the per-cause counters into diagnostics keys (``dropped.<cause>``, ``skipped.<cause>``,
``built.<key>``) and the one "new problems since the last report" count live here.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

KINDS = ("dropped", "skipped", "built")  # the per-cause counters, as diagnostics key prefixes


@dataclass
class FrameCounters:
    """What happened to the input: received, processed, dropped unprocessed, skipped as bad (thread-safe)."""

    frames_in: int = 0
    frames_out: int = 0
    dropped: Counter = field(default_factory=Counter)  # cause → frames dropped unprocessed (queue, shutdown)
    skipped: Counter = field(default_factory=Counter)  # cause → bad inputs skipped (frames and other messages)
    other_inputs: Counter = field(default_factory=Counter)  # cause → skipped messages that are not frames
    skipped_in_a_row: int = 0  # frames skipped since the last one processed (sustained: ERROR)
    built: Counter = field(default_factory=Counter)  # output key → messages built
    last_image_mono: float = 0.0
    latencies_ms: deque = field(default_factory=lambda: deque(maxlen=512))  # receive → emitted
    process_ms: deque = field(default_factory=lambda: deque(maxlen=512))
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _mark: tuple[float, int, int] = (0.0, 0, 0)  # time, frames_in, frames_out at the last rates()
    _problem_marks: dict[str, int] = field(default_factory=dict, repr=False)  # report → problems then

    def image_in(self) -> None:
        with self._lock:
            self.frames_in += 1
            self.last_image_mono = time.monotonic()

    def frame_out(self, latency_ms: float | None, process_ms: float) -> None:
        with self._lock:
            self.frames_out += 1
            self.skipped_in_a_row = 0
            if latency_ms is not None:
                self.latencies_ms.append(latency_ms)
            self.process_ms.append(process_ms)

    def drop(self, cause: str, n: int = 1) -> None:
        with self._lock:
            self.dropped[cause] += n

    def skip(self, cause: str) -> None:
        """A frame skipped as bad input (``frames_in = frames_out + dropped_frames + skipped_frames``)."""
        with self._lock:
            self.skipped[cause] += 1
            self.skipped_in_a_row += 1

    def skip_input(self, cause: str) -> None:
        """A message that is not a frame (query, detections, camera info) skipped as bad input."""
        with self._lock:
            self.skipped[cause] += 1
            self.other_inputs[cause] += 1

    @property
    def skipped_frames(self) -> int:
        return sum(self.skipped.values()) - sum(self.other_inputs.values())

    def mark_built(self, key: str) -> None:
        with self._lock:
            self.built[key] += 1

    @property
    def problems(self) -> int:
        return sum(self.dropped.values()) + sum(self.skipped.values())

    def new_problems(self, report: str = "diagnostics") -> int:
        """Problems (dropped + skipped) since the previous call for the same ``report``: what raises a
        diagnostics report to WARN."""
        with self._lock:
            problems = self.problems
            new = problems - self._problem_marks.get(report, 0)
            self._problem_marks[report] = problems
            return new

    def flat(self, *kinds: str) -> dict[str, int]:
        """The per-cause counters of ``kinds`` (of ``KINDS``) as ``KIND.cause`` keys, each kind sorted by cause."""
        with self._lock:
            return self._flat(kinds)

    def _flat(self, kinds: tuple[str, ...]) -> dict[str, int]:
        return {f"{kind}.{cause}": n for kind in kinds for cause, n in sorted(getattr(self, kind).items())}

    def input_values(self) -> dict[str, object]:
        """Dropped and skipped inputs: totals, then per cause."""
        with self._lock:
            return self._input_values()

    def _input_values(self) -> dict[str, object]:
        out: dict[str, object] = {
            "dropped_frames": sum(self.dropped.values()), "skipped_inputs": sum(self.skipped.values()),
            "skipped_frames": self.skipped_frames, "skipped_other_inputs": sum(self.other_inputs.values()),
        }
        out.update(self._flat(("dropped", "skipped")))
        return out

    def totals(self) -> dict[str, object]:
        """Counts only (deterministic for a given input: what replay writes)."""
        with self._lock:
            return {"frames_in": self.frames_in, "frames_out": self.frames_out, **self._input_values(),
                    **self._flat(("built",))}

    def rates(self) -> dict[str, object]:
        """Rates and latencies since the previous call (live node only: they depend on the clock), and the
        problems since the previous report (``new_problems``)."""
        new_problems = self.new_problems()
        with self._lock:
            now = time.monotonic()
            t0, fin0, fout0 = self._mark
            dt = now - t0 if t0 else 0.0
            lat = np.array(self.latencies_ms) if self.latencies_ms else np.zeros(1)
            proc = np.array(self.process_ms) if self.process_ms else np.zeros(1)
            self._mark = (now, self.frames_in, self.frames_out)
            return {
                "input_fps": round((self.frames_in - fin0) / dt, 2) if dt else 0.0,
                "output_fps": round((self.frames_out - fout0) / dt, 2) if dt else 0.0,
                "latency_p50_ms": round(float(np.percentile(lat, 50)), 2),
                "latency_p99_ms": round(float(np.percentile(lat, 99)), 2),
                "process_mean_ms": round(float(proc.mean()), 2),
                "new_problems": new_problems,
            }
