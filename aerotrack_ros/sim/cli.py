"""``aerotrack-generate-bag``: a synthetic UAV clip as a rosbag2-compatible MCAP bag + YouTube-VIS GT.

``--preset NAME`` renders a seeded synthetic scene; ``--uavdt M####_gt_whole.txt`` renders the real
box trajectories of a UAVDT sequence as a textured scene instead (see aerotrack_ros.sim.uavdt).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

from ..bag import BagError
from ..bag.names import gt_beside
from ..outputs import atomic, check_outputs, describe
from .config import scenario_presets
from .detections import DetectorConfig
from .export import BagOptions, write_scenario_bag
from .geo_cli import add_geo_args, geo_changes
from .uavdt import CAMERAS, UavdtConfig, write_uavdt_bag


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aerotrack-generate-bag", description=__doc__)
    p.add_argument("--preset", default=None, choices=sorted(scenario_presets), help="synthetic scene (default light_pan)")
    p.add_argument("--uavdt", metavar="GT_TXT", help="render this UAVDT MOT file (M####_gt_whole.txt) instead")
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
    p.add_argument("--force", action="store_true",
                   help="replace an existing bag at --out (a folder only when it is a bag aerotrack_ros wrote)")
    add_geo_args(p)
    u = p.add_argument_group("UAVDT (with --uavdt; --pan/--yaw/--zoom also with --preset)")
    u.add_argument("--start-frame", type=int, default=0, help="first sequence frame of the clip (0-based)")
    u.add_argument("--camera", choices=CAMERAS, default="boxes",
                   help="background motion: fitted to the box centres (boxes) or none (static)")
    u.add_argument("--pan", default=None, metavar="DX,DY",
                   help="extra synthetic camera pan, px per frame (with --preset: replaces the scene's pan)")
    u.add_argument("--yaw", type=float, default=None,
                   help="extra synthetic camera yaw over the clip, degrees (with --preset: replaces the scene's)")
    u.add_argument("--zoom", default=None, metavar="Z0,Z1",
                   help="extra synthetic zoom at start, end (with --preset: replaces the scene's)")
    u.add_argument("--smooth", type=int, default=5, help="box smoothing window, frames (1 = raw integer boxes)")
    return p


def _pair(text: str, name: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"{name} must be two numbers A,B, got {text!r}") from None
    return a, b


def _uavdt_config(args: argparse.Namespace, size: tuple[int, int] | None) -> UavdtConfig:
    return UavdtConfig(args.uavdt, frames=args.frames or 0, start_frame=args.start_frame, seed=args.seed, size=size,
                       camera=args.camera, pan_px=_pair(args.pan or "0,0", "--pan"), rotation_deg=args.yaw or 0.0,
                       zoom=_pair(args.zoom or "1,1", "--zoom"), smooth=args.smooth).validate()


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        out, gt_out = Path(args.out), gt_beside(args.out)
        check_outputs([args.uavdt] if args.uavdt else [], {"--out": out, "GT": gt_out},
                      dir_outputs=("--out",) if args.fmt == "rosbag2" else (),
                      exists_hint="" if args.force else "pass --force to replace it")
        if not 1 <= args.jpeg_quality <= 100:
            raise ValueError(f"--jpeg-quality must be in 1..100, got {args.jpeg_quality}")
        if args.uavdt and args.preset:
            raise ValueError("--preset and --uavdt exclude each other")
        if args.frames is not None and args.frames < 1:
            raise ValueError(f"--frames must be >= 1, got {args.frames}")
        size = None
        if args.size:
            try:
                size = tuple(int(v) for v in args.size.lower().split("x"))
                if len(size) != 2:
                    raise ValueError
            except ValueError:
                raise ValueError(f"--size must be WxH, got {args.size!r}") from None
        det = DetectorConfig(args.miss_rate, args.jitter, args.fp_rate, args.vehicle_label_rate, args.score_noise,
                             seed=args.seed)
        opts = BagOptions(fmt=args.fmt, compressed=args.compressed, jpeg_quality=args.jpeg_quality,
                          query=None if args.no_query else BagOptions().query, detections=not args.no_detections,
                          overwrite=args.force)
        t0 = time.time()
        # both files under temporary names, renamed when complete (aerotrack_ros.outputs)
        with atomic(out) as tmp_bag, atomic(gt_out) as tmp_gt:
            if args.uavdt:
                _, gt = write_uavdt_bag(_uavdt_config(args, size), tmp_bag, opts, det)  # type: ignore[arg-type]
            else:
                changes: dict = {"seed": args.seed}
                if args.frames is not None:
                    changes["frames"] = args.frames
                if size:
                    changes.update(width=size[0], height=size[1])
                if args.pan is not None:  # the scene's camera motion replaced (e.g. --pan 0,0: a static camera)
                    changes["pan_px"] = _pair(args.pan, "--pan")
                if args.yaw is not None:
                    changes["rotation_deg"] = args.yaw
                if args.zoom is not None:
                    changes["zoom"] = _pair(args.zoom, "--zoom")
                base = scenario_presets[args.preset or "light_pan"]
                changes.update(geo_changes(args, base))
                cfg = base.with_(**changes)
                _, gt = write_scenario_bag(cfg, tmp_bag, opts, det)
            os.replace(gt, tmp_gt)
        bag, gt = out, gt_out
    except OSError as err:
        print(f"aerotrack-generate-bag: error: {describe(err)}", file=sys.stderr)
        return 2
    except (ValueError, BagError) as err:
        print(f"aerotrack-generate-bag: error: {err}", file=sys.stderr)
        return 2
    doc = json.loads(gt.read_text())
    v = doc["videos"][0]
    print(f"wrote {bag} and {gt}: {v['length']} frames {v['width']}x{v['height']}, {len(doc['annotations'])} tracks "
          f"in {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
