"""``aerotrack-generate-bag``: a synthetic UAV clip as a rosbag2-compatible MCAP bag + YouTube-VIS GT."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from ..bag import BagError
from .config import scenario_presets
from .detections import DetectorConfig
from .export import BagOptions, write_scenario_bag


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aerotrack-generate-bag", description=__doc__)
    p.add_argument("--preset", default="light_pan", choices=sorted(scenario_presets))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="bag path: FILE.mcap (mcap) or a directory (rosbag2)")
    p.add_argument("--format", dest="fmt", choices=("mcap", "rosbag2"), default="mcap")
    p.add_argument("--compressed", choices=("jpeg", "png"), default=None, help="CompressedImage instead of raw rgb8")
    p.add_argument("--jpeg-quality", type=int, default=85)
    p.add_argument("--frames", type=int, default=None, help="override the preset's frame count")
    p.add_argument("--size", default=None, help="override the image size, WxH (e.g. 320x256)")
    p.add_argument("--miss-rate", type=float, default=0.1)
    p.add_argument("--jitter", type=float, default=1.0)
    p.add_argument("--fp-rate", type=float, default=0.05)
    p.add_argument("--vehicle-label-rate", type=float, default=0.2)
    p.add_argument("--score-noise", type=float, default=0.08)
    p.add_argument("--no-query", action="store_true", help="do not write the /aerotrack/query message")
    p.add_argument("--no-detections", action="store_true")
    p.add_argument("--force", action="store_true", help="replace an existing bag at --out")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if Path(args.out).exists() and not args.force:
        print(f"aerotrack-generate-bag: error: {args.out} exists; pass --force to replace it", file=sys.stderr)
        return 2
    try:
        changes: dict = {"seed": args.seed}
        if args.frames is not None:
            changes["frames"] = args.frames
        if args.size:
            try:
                w, h = (int(v) for v in args.size.lower().split("x"))
            except ValueError:
                raise ValueError(f"--size must be WxH, got {args.size!r}") from None
            changes.update(width=w, height=h)
        cfg = scenario_presets[args.preset].with_(**changes)
        det = DetectorConfig(args.miss_rate, args.jitter, args.fp_rate, args.vehicle_label_rate, args.score_noise,
                             seed=args.seed)
        opts = BagOptions(fmt=args.fmt, compressed=args.compressed, jpeg_quality=args.jpeg_quality,
                          query=None if args.no_query else BagOptions().query, detections=not args.no_detections,
                          overwrite=args.force)
        t0 = time.time()
        bag, gt = write_scenario_bag(cfg, args.out, opts, det)
    except (ValueError, BagError, OSError) as err:
        print(f"aerotrack-generate-bag: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {bag} and {gt}: {cfg.frames} frames {cfg.width}x{cfg.height} in {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
