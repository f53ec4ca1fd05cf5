"""``aerotrack-eval --gt GT.json --results RESULTS.json [--json METRICS.json] [--plot PNG]``."""

from __future__ import annotations

import argparse
import json
import sys

from aerotrack_ros.eval import evaluate_files
from aerotrack_ros.eval.report import format_table, plot_bars


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aerotrack-eval", description="AeroVIS metrics (HOTA, mAP, Mask J, IDF1) "
                                "of YouTube-VIS results against YouTube-VIS ground truth.")
    p.add_argument("--gt", required=True, help="YouTube-VIS ground-truth JSON")
    p.add_argument("--results", required=True, help="YouTube-VIS results JSON (list)")
    p.add_argument("--json", dest="json_out", help="write metrics JSON here")
    p.add_argument("--plot", help="write a per-category bar chart PNG here")
    return p


def main(argv: list[str] | None = None) -> int:
    """Evaluate, print the table, optionally write METRICS.json / PNG. Exit 1 with one line on bad input."""
    args = _parser().parse_args(argv)
    try:
        metrics = evaluate_files(args.gt, args.results)
    except ValueError as exc:
        print(f"aerotrack-eval: error: {exc}", file=sys.stderr)
        return 1
    print(format_table(metrics))
    try:
        if args.json_out:
            with open(args.json_out, "w", encoding="utf-8") as fh:
                json.dump(metrics, fh, indent=2)
        if args.plot:
            plot_bars(metrics, args.plot)
    except OSError as exc:
        print(f"aerotrack-eval: error: cannot write {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
