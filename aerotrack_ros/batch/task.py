"""The body of one batch task: ``aerotrack_ros.cli.replay.main(argv)`` with its output captured.

Runs in a Ray worker (or in-process with ``--serial``); each call builds its own engine inside
replay. Everything the replay prints goes to ``NAME.log``; its ``aerotrack-replay: error: ...``
line becomes the job's one-line reason.
"""

from __future__ import annotations

import errno
import io
import logging
import os
import time
import traceback
from contextlib import redirect_stderr, redirect_stdout
from typing import TextIO

from aerotrack_ros.batch.jobs import JobResult, ReplayJob, write_manifest
from aerotrack_ros.outputs import AtomicPath, OutputError, describe, is_disk_full

ERROR_PREFIX = "aerotrack-replay: error: "
DISK_FULL = os.strerror(errno.ENOSPC)
EXIT_DISK_FULL = -28  # JobResult.exit_code of a job that stopped on a full disk: the batch stops


class _Tee(io.TextIOBase):
    """Writes to the log file and keeps a copy of stderr for the reason line."""

    def __init__(self, *streams: TextIO) -> None:
        self._streams = streams

    def write(self, text: str) -> int:
        for s in self._streams:
            s.write(text)
        return len(text)

    def flush(self) -> None:
        for s in self._streams:
            s.flush()


def _reason(stderr: str, code: int) -> str:
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if ln.startswith(ERROR_PREFIX):
            return ln[len(ERROR_PREFIX):]
    if code == 0:
        return ""
    return lines[-1] if lines else f"exit code {code}"


def run_job(job: ReplayJob) -> JobResult:
    """Run one replay; never raises for a failing bag (its exit code and reason are returned).

    Every file operation of the job is in here, inside its error handling: a folder that cannot be
    written fails this job with the path in the reason; a full disk gives ``EXIT_DISK_FULL`` (the
    batch stops at once). The log is written under a temporary name and renamed at the end."""
    t0 = time.perf_counter()
    try:
        return _run_job(job, t0)
    except OSError as exc:
        code = EXIT_DISK_FULL if is_disk_full(exc) else -1
        return JobResult(job.name, job.bag, code, f"cannot write {describe(exc)}", time.perf_counter() - t0)
    except OutputError as exc:
        return JobResult(job.name, job.bag, -1, f"cannot write {exc}", time.perf_counter() - t0)


def _run_job(job: ReplayJob, t0: float) -> JobResult:
    from aerotrack_ros.cli import replay

    job.mcap.parent.mkdir(parents=True, exist_ok=True)
    job.done.unlink(missing_ok=True)  # the outputs are being rewritten: not complete until the new marker
    err = io.StringIO()
    internal = ""
    log_file = AtomicPath(job.log)
    try:
        with open(log_file.tmp, "w", encoding="utf-8") as log_fh:
            tee = _Tee(log_fh, err)
            # A handler of our own on the root logger, so replay's logging.basicConfig() (a no-op once the
            # root has a handler) does not bind a stream that outlives this call in a reused worker.
            handler = logging.StreamHandler(tee)
            handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
            root = logging.getLogger()
            root.addHandler(handler)
            try:
                with redirect_stdout(log_fh), redirect_stderr(tee):
                    code = replay.main(job.argv())
            except SystemExit as exc:  # argparse refusing an argument
                code = exc.code if isinstance(exc.code, int) else 2
            except Exception as exc:  # noqa: BLE001 - a bug in replay must not stop the other bags
                log_fh.write(traceback.format_exc())
                code, internal = 1, f"internal error: {type(exc).__name__}: {exc}"
            finally:
                root.removeHandler(handler)
        log_file.commit()
    except BaseException:
        log_file.discard()
        raise
    reason = internal or _reason(err.getvalue(), code)
    outputs = {p.name: p.stat().st_size for p in (job.mcap, job.json) if p.is_file()}
    if DISK_FULL in reason:
        code = EXIT_DISK_FULL
    result = JobResult(job.name, job.bag, int(code), reason.splitlines()[0] if reason else "",
                       time.perf_counter() - t0, False, outputs)
    write_manifest(job, result)
    return result
