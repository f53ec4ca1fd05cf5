"""``aerotrack-eval --gt GT.json --results RESULTS.json [--json METRICS.json] [--plot PNG]``."""

from __future__ import annotations

import argparse
import json
import sys

from aerotrack_ros.eval import evaluate_files
from aerotrack_ros.eval.report import format_table, plot_bars
from aerotrack_ros.outputs import atomic, check_outputs, describe, write_text


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aerotrack-eval", description="AeroVIS metrics (HOTA, mAP, Mask J, IDF1) "
                                "of YouTube-VIS results against YouTube-VIS ground truth.")
    p.add_argument("--gt", required=True, help="YouTube-VIS ground-truth JSON")
    p.add_argument("--results", required=True, help="YouTube-VIS results JSON (list)")
    p.add_argument("--json", dest="json_out", help="write metrics JSON here")
    p.add_argument("--plot", help="write a per-category bar chart PNG here")
    p.add_argument("--geo-bag", metavar="OUT.mcap", help="also the geo error (m) of the replay output's "
                   "/aerotrack/tracks/geo against the GT's ground positions (a generated geo bag's GT)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Evaluate, print the table, optionally write METRICS.json / PNG. Exit 1 with one line on bad input.

    The outputs go through ``aerotrack_ros.outputs``: never an input, written whole or not at all."""
    args = _parser().parse_args(argv)
    try:
        check_outputs([args.gt, args.results, *([args.geo_bag] if args.geo_bag else [])],
                      {k: v for k, v in (("--json", args.json_out), ("--plot", args.plot)) if v})
        metrics = evaluate_files(args.gt, args.results)
        if args.geo_bag:
            from aerotrack_ros.eval.geo import geo_errors

            metrics["geo"] = geo_errors(args.gt, args.geo_bag)
    except OSError as exc:
        print(f"aerotrack-eval: error: {describe(exc)}", file=sys.stderr)
        return 1
    except ValueError as exc:
        print(f"aerotrack-eval: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    print(format_table(metrics))
    if "geo" in metrics:
        from aerotrack_ros.eval.geo import format_geo_table

        print("\ngeo error (matched instances, IoU >= 0.5):")
        print(format_geo_table(metrics["geo"]))
    try:
        if args.json_out:
            write_text(args.json_out, json.dumps(metrics, indent=2))
        if args.plot:
            with atomic(args.plot) as tmp:
                plot_bars(metrics, tmp)  # PNG whatever the name ends with
    except OSError as exc:
        print(f"aerotrack-eval: error: cannot write {describe(exc)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
