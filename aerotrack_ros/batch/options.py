"""Command-line options shared by ``aerotrack-batch`` and ``aerotrack-benchmark``."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from aerotrack_ros.batch.dispatch import BatchOptions
from aerotrack_ros.batch.jobs import file_digest
from aerotrack_ros.outputs import OutputError, check_outputs, describe
from aerotrack_ros.params import Settings, load_params_file, parse_overrides, resolve


def add_run_arguments(ap: argparse.ArgumentParser) -> None:
    """Replay pass-through (params file, -p, --max-frames) and where the tasks run."""
    ap.add_argument("--params-file", help="ROS 2 params YAML passed to every replay")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                    help="parameter passed to every replay, e.g. -p lia.enabled:=false")
    ap.add_argument("--max-frames", type=int, default=0, help="replay only the first N frames of each bag (0 = all)")
    ap.add_argument("--address", help="Ray cluster address (default: $RAY_ADDRESS, else a local Ray instance)")
    ap.add_argument("--workers", type=int, help="local Ray instance: CPUs = concurrent replays (default: all)")
    ap.add_argument("--gpus-per-task", type=float, default=0.0, help="GPUs Ray reserves per replay (model back-ends)")
    ap.add_argument("--serial", action="store_true", help="no Ray: replay one bag after another in this process")
    ap.add_argument("--force", action="store_true", help="replay again even bags whose outputs are complete")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_run_arguments(args: argparse.Namespace) -> Settings:
    """Validate the parameters once, up front (a typo fails here, not in every task); ValueError."""
    if args.max_frames < 0:
        raise ValueError(f"--max-frames must be >= 0, got {args.max_frames}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.gpus_per_task < 0:
        raise ValueError(f"--gpus-per-task must be >= 0, got {args.gpus_per_task}")
    params = load_params_file(args.params_file) if args.params_file else {}
    params.update(parse_overrides(args.params))
    return resolve(params)


def prepare_out_folder(inputs: list, out: Path) -> None:
    """``--out`` up front: not an input nor holding or inside one, creatable and writable; OutputError/OSError.

    Every file of the batch is written in it (replays, logs, manifests, evaluation) through
    ``aerotrack_ros.outputs``: a file is replaced whole or not at all."""
    check_outputs(inputs, {"--out": out}, folders=("--out",))
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):  # the real test of "writable" (root, read-only mounts, quotas)
            pass
    except OSError as exc:
        raise OutputError(f"--out {str(out)!r} is not writable: {describe(exc)}") from None


def replay_args(args: argparse.Namespace, extra_params: list[str] = ()) -> tuple[str, ...]:
    """The arguments every replay gets after IN --output --ytvis (paths made absolute for the workers)."""
    out: list[str] = []
    if args.params_file:
        out += ["--params-file", str(Path(args.params_file).resolve())]
    for item in [*args.params, *extra_params]:
        out += ["-p", item]
    if args.max_frames:
        out += ["--max-frames", str(args.max_frames)]
    return tuple(out)


def params_key(args: argparse.Namespace) -> str:
    """Contents of the params file, for the resume signature (the path alone would miss an edit)."""
    return file_digest(args.params_file) if args.params_file else ""


def batch_options(args: argparse.Namespace) -> BatchOptions:
    return BatchOptions(address=args.address, workers=args.workers, gpus_per_task=args.gpus_per_task,
                        serial=args.serial, force=args.force, progress=not args.no_progress)
