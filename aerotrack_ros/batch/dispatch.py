"""Run replay jobs on Ray (embedded local instance or a cluster), or serially in this process.

Ray (PyPI ``ray``) schedules one task per job, one CPU each (plus ``gpus_per_task``), and is
imported only here, when a batch has something to run. Completed jobs (see ``jobs.completed``)
are skipped before Ray starts, so a finished batch resumes in a fraction of a second.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aerotrack_ros.batch.jobs import JobResult, ReplayJob, completed
from aerotrack_ros.batch.task import EXIT_DISK_FULL, run_job
from aerotrack_ros.outputs import remove_stale

LOG = logging.getLogger(__name__)
RAY_HINT = "install it with: pip install '.[batch]' (or pip install ray)"
NOT_RUN = -130  # JobResult.exit_code of a job the batch never ran (stopped by a signal or a full disk)
STOPS = {130: "interrupted by SIGINT", 143: "terminated by SIGTERM", EXIT_DISK_FULL: "the disk is full"}
STOP_EXIT = {STOPS[130]: 130, STOPS[143]: 143, STOPS[EXIT_DISK_FULL]: 1}


class BatchResults(list):
    """``run_jobs``' results in job order; ``stopped``: why the batch stopped early ("" when it did not)."""

    stopped: str = ""

    @property
    def stop_exit(self) -> int:
        """The command's exit code for an early stop: 130 / 143 (signal), 1 (full disk); 0 when not stopped."""
        return STOP_EXIT.get(self.stopped, 0)


class BatchError(RuntimeError):
    """A batch could not start at all (Ray missing or unreachable); one line for the user."""


@dataclass
class BatchOptions:
    """Where the tasks run. ``address`` None: RAY_ADDRESS if set, else an embedded local instance."""

    address: str | None = None
    workers: int | None = None  # embedded instance: CPUs = concurrent tasks (default os.cpu_count())
    gpus_per_task: float = 0.0
    serial: bool = False  # no Ray: one job after another in this process
    force: bool = False  # run complete jobs again
    progress: bool = True


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise BatchError(f"Ray is not installed; {RAY_HINT}") from None
    return ray


def _start_ray(ray: Any, opts: BatchOptions) -> bool:
    """Connect or start; True when this call started (and so must stop) Ray."""
    if ray.is_initialized():
        return False
    address = opts.address or os.environ.get("RAY_ADDRESS") or None
    try:
        if address:
            ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
        else:
            workers = opts.workers or os.cpu_count() or 1
            ray.init(address="local", num_cpus=workers, num_gpus=None, include_dashboard=False,
                     logging_level=logging.ERROR, log_to_driver=False)
    except Exception as exc:  # noqa: BLE001 - Ray raises many kinds (ConnectionError, RuntimeError, ...)
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BatchError(f"cannot start {where}: {first}") from None
    return True


def _task_failure(job: ReplayJob, exc: BaseException) -> JobResult:
    text = str(exc).strip().splitlines()
    cause = next((ln.strip() for ln in reversed(text) if ln.strip()), type(exc).__name__)
    return JobResult(job.name, job.bag, -1, f"Ray task failed ({type(exc).__name__}): {cause}"[:300])


def run_jobs(jobs: Sequence[ReplayJob], opts: BatchOptions,
             on_result: Callable[[JobResult], None] | None = None) -> BatchResults:
    """Run every incomplete job; results in the order of ``jobs`` (skipped ones marked)."""
    names = [j.name for j in jobs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise BatchError(f"two jobs would write the same outputs: {', '.join(dup)}")
    results: dict[str, JobResult] = {}
    todo: list[ReplayJob] = []
    for job in jobs:
        prev = None if opts.force else completed(job)
        if prev is not None:
            results[job.name] = prev
        else:
            todo.append(job)
    bar = None
    if opts.progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), unit="bag", desc="batch", file=sys.stderr,
                   dynamic_ncols=True, mininterval=0.5 if sys.stderr.isatty() else 10.0)
    failed = 0

    def finish(res: JobResult) -> None:
        nonlocal failed
        results[res.name] = res
        failed += not res.ok
        if on_result is not None:
            on_result(res)
        if bar is not None:
            bar.set_postfix(failed=failed, refresh=False)
            bar.update(1)

    stopped = ""
    try:
        if todo and opts.serial:
            for job in todo:
                res = run_job(job)  # replay turns a first SIGINT into its exit code 130
                finish(res)
                if res.exit_code in STOPS:
                    stopped = STOPS[res.exit_code]
                    break
        elif todo:
            stopped = _run_on_ray(todo, opts, finish)
    except KeyboardInterrupt:  # between two bags, or a second Ctrl-C
        stopped = STOPS[130]
    finally:
        if bar is not None:
            bar.close()
    if stopped:
        for d in {j.out_dir for j in todo}:
            remove_stale(Path(d), wait_s=0.0 if opts.serial else 10.0)  # temporaries of killed replays
    out = BatchResults(results.get(j.name) or JobResult(j.name, j.bag, NOT_RUN, f"not run: the batch {stopped}")
                       for j in jobs)
    out.stopped = stopped
    return out


@contextlib.contextmanager
def _sigint_flag() -> Iterator[threading.Event]:
    """SIGINT sets the yielded flag instead of raising KeyboardInterrupt (on the main thread; elsewhere the
    flag is never set and Ctrl-C behaves as before). Ray's wait/get may swallow a KeyboardInterrupt raised
    inside them (a batch once ran to the end after a Ctrl-C), a flag cannot be lost."""
    flag = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    prev = signal.signal(signal.SIGINT, lambda *_: flag.set())
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, prev)


def _run_on_ray(todo: list[ReplayJob], opts: BatchOptions, finish: Callable[[JobResult], None]) -> str:
    """Run on Ray; returns why the batch stopped early ("" when every job ran)."""
    ray = _import_ray()
    started = _start_ray(ray, opts)
    try:
        # max_retries=1: a worker lost to a node failure is tried once more; a bag that crashes its
        # worker twice is reported, not retried for ever.
        remote = ray.remote(num_cpus=1, num_gpus=opts.gpus_per_task or 0, max_retries=1)(run_job)
        refs: dict[Any, ReplayJob] = {}
        pending: list[Any] = []
        stopped = ""
        with _sigint_flag() as interrupted:
            for job in todo:
                if interrupted.is_set():
                    break
                ref = remote.remote(job)
                refs[ref] = job
                pending.append(ref)
            while pending and not stopped and not interrupted.is_set():
                # a timeout, so the flag is seen even where Ray consumes the interrupt inside wait/get
                ready, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                for ref in ready:
                    try:
                        res = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - RayTaskError, WorkerCrashedError, ...
                        res = _task_failure(refs[ref], exc)
                    finish(res)
                    stopped = stopped or STOPS.get(res.exit_code, "")
            if interrupted.is_set():
                stopped = STOPS[130]
        for ref in pending:  # the jobs still queued or running are abandoned (reported as not run)
            ray.cancel(ref, force=True)
        return stopped
    finally:
        if started:
            ray.shutdown()
