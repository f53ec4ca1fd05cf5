"""Counters and rates of the live node, reported on /diagnostics (thread-safe, bounded memory)."""

from __future__ import annotations

import os
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def rss_bytes() -> int:
    """Current resident set size of this process (Linux /proc; 0 where unavailable)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * _PAGE
    except (OSError, IndexError, ValueError):
        return 0


@dataclass
class NodeCounters:
    """What happened to the input: received, processed, dropped (queue) and skipped (bad input)."""

    frames_in: int = 0
    frames_out: int = 0
    dropped: Counter = field(default_factory=Counter)  # cause → frames dropped unprocessed
    skipped: Counter = field(default_factory=Counter)  # cause → bad inputs skipped
    last_image_mono: float = 0.0
    latencies_ms: deque = field(default_factory=lambda: deque(maxlen=512))  # receive → publish
    process_ms: deque = field(default_factory=lambda: deque(maxlen=512))
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _mark: tuple[float, int, int, int] = (0.0, 0, 0, 0)  # time, frames_in, frames_out, problems

    def image_in(self) -> None:
        with self._lock:
            self.frames_in += 1
            self.last_image_mono = time.monotonic()

    def frame_out(self, latency_ms: float, process_ms: float) -> None:
        with self._lock:
            self.frames_out += 1
            self.latencies_ms.append(latency_ms)
            self.process_ms.append(process_ms)

    def drop(self, cause: str) -> None:
        with self._lock:
            self.dropped[cause] += 1

    def skip(self, cause: str) -> None:
        with self._lock:
            self.skipped[cause] += 1

    def snapshot(self) -> dict[str, object]:
        """Totals, per-cause counts and the rates since the previous snapshot."""
        with self._lock:
            now = time.monotonic()
            t0, fin0, fout0, prob0 = self._mark
            problems = sum(self.dropped.values()) + sum(self.skipped.values())
            dt = now - t0 if t0 else 0.0
            lat = np.array(self.latencies_ms) if self.latencies_ms else np.zeros(1)
            proc = np.array(self.process_ms) if self.process_ms else np.zeros(1)
            out: dict[str, object] = {
                "frames_in": self.frames_in,
                "frames_out": self.frames_out,
                "input_fps": round((self.frames_in - fin0) / dt, 2) if dt else 0.0,
                "output_fps": round((self.frames_out - fout0) / dt, 2) if dt else 0.0,
                "dropped_frames": sum(self.dropped.values()),
                "skipped_inputs": sum(self.skipped.values()),
                "latency_p50_ms": round(float(np.percentile(lat, 50)), 2),
                "latency_p99_ms": round(float(np.percentile(lat, 99)), 2),
                "process_mean_ms": round(float(proc.mean()), 2),
                "new_problems": problems - prob0,
            }
            out.update({f"dropped.{k}": v for k, v in sorted(self.dropped.items())})
            out.update({f"skipped.{k}": v for k, v in sorted(self.skipped.items())})
            self._mark = (now, self.frames_in, self.frames_out, problems)
            return out
