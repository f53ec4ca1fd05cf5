"""The body of one batch task: ``aerotrack-replay`` (``aerotrack_ros.cli.replay.run(argv)``) with its output captured.

Runs in a Ray worker (or in-process with ``--serial``); each call builds its own engine inside
replay. Everything the replay prints goes to ``NAME.log``, ending with the ``aerotrack-replay: error: ...``
line the command prints; the reason replay returns (its summary's error) is the job's one-line reason.
"""

from __future__ import annotations

import errno
import logging
import os
import sys
import time
import traceback
from contextlib import redirect_stderr, redirect_stdout

from aerotrack_ros.batch.jobs import JobResult, ReplayJob, write_manifest
from aerotrack_ros.outputs import AtomicPath, OutputError, describe, is_disk_full

ERROR_PREFIX = "aerotrack-replay: error: "
DISK_FULL = os.strerror(errno.ENOSPC)
EXIT_DISK_FULL = -28  # JobResult.exit_code of a job that stopped on a full disk: the batch stops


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
    log_file = AtomicPath(job.log)
    try:
        with open(log_file.tmp, "w", encoding="utf-8") as log_fh:
            # A handler of our own on the root logger, bound to this job's log only for this call (a reused
            # worker runs other jobs after it).
            handler = logging.StreamHandler(log_fh)
            handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
            root = logging.getLogger()
            root.addHandler(handler)
            try:
                with redirect_stdout(log_fh), redirect_stderr(log_fh):
                    code, reason = replay.run(job.argv())
                    if code:
                        print(f"{ERROR_PREFIX}{reason}", file=sys.stderr)
            except SystemExit as exc:  # --help among the replay arguments
                code = exc.code if isinstance(exc.code, int) else 2
                reason = f"replay exited with code {code}" if code else ""
            except Exception as exc:  # noqa: BLE001 - a bug in replay must not stop the other bags
                log_fh.write(traceback.format_exc())
                code, reason = 1, f"internal error: {type(exc).__name__}: {exc}"
            finally:
                root.removeHandler(handler)
        log_file.commit()
    except BaseException:
        log_file.discard()
        raise
    outputs = {p.name: p.stat().st_size for p in (job.mcap, job.json) if p.is_file()}
    if DISK_FULL in reason:
        code = EXIT_DISK_FULL
    result = JobResult(job.name, job.bag, int(code), reason.splitlines()[0] if reason else "",
                       time.perf_counter() - t0, False, outputs)
    write_manifest(job, result)
    return result
