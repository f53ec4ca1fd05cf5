"""The per-frame timing loop the benchmarks share (bench_lia, bench_geo): each item's steps timed in turn.

The garbage collector is off while timing (as in ``timeit``): otherwise its passes over the data held in
memory land on random frames of whichever code is being timed. The host is shared, so callers run
several passes and keep the fastest (a preempted frame is not the code's cost).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np


def time_steps(items: Iterable[Any], first: Callable[[Any], Any], *then: Callable[[Any, Any], Any]
               ) -> tuple[list[Any], np.ndarray, np.ndarray]:
    """Per item: ``first(item)``, then each of ``then(item, first's result)``. Returns first's results and
    the wall time and the thread CPU time of every step, ms (items x steps arrays)."""
    outs: list[Any] = []
    wall: list[list[float]] = []
    cpu: list[list[float]] = []
    clock, thread = time.perf_counter, time.thread_time
    gc.collect()
    gc.disable()
    try:
        for item in items:
            c0 = thread()
            t0 = clock()
            out = first(item)
            t1 = clock()
            w, c = [t1 - t0], [thread() - c0]
            for step in then:
                c0 = thread()
                t0 = clock()
                step(item, out)
                t1 = clock()
                w.append(t1 - t0)
                c.append(thread() - c0)
            outs.append(out)
            wall.append(w)
            cpu.append(c)
    finally:
        gc.enable()
    return outs, 1e3 * np.asarray(wall), 1e3 * np.asarray(cpu)
