"""``aerotrack-demo``: the main job on the embedded default — a bundled bag through the replay engine.

Writes to ``out/demo/`` (or ``--out``): the node's topics as MCAP, YouTube-VIS results, an overlay
video, a PNG strip of overlay frames, and the metrics against the bag's ground truth.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from aerotrack_ros.bag import image_to_rgb, open_bag
from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.cli import replay
from aerotrack_ros.outputs import OutputError, atomic, check_outputs

REPO = Path(__file__).resolve().parents[2]
DEFAULT_BAG = REPO / "bags" / "light_pan.mcap"


def strip_png(out_mcap: Path, png: Path, n: int = 4) -> int:
    """Tile ``n`` evenly spaced /aerotrack/overlay frames of the output bag into one PNG."""
    with open_bag(out_mcap) as r:
        frames = [image_to_rgb(m.msg) for m in r.messages([replay.TOPIC_OVERLAY])]
    if not frames:
        return 0
    pick = [frames[int(i)] for i in np.linspace(0, len(frames) - 1, min(n, len(frames)))]
    with atomic(png) as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(np.concatenate(pick, axis=1), cv2.COLOR_RGB2BGR)):
            raise OSError(f"cannot write {png}")
    return len(pick)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="aerotrack-demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--bag", default=str(DEFAULT_BAG), help="input bag (default: bags/light_pan.mcap)")
    ap.add_argument("--out", default="out/demo", help="output folder")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE")
    args = ap.parse_args(argv)
    bag = Path(args.bag)
    if not bag.exists():
        print(f"aerotrack-demo: error: bag {bag} not found (bundled bags live in bags/)", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:  # the outputs go through aerotrack_ros.outputs (replay and eval check their own files too)
        check_outputs([bag], {"--out": out}, folders=("--out",))
        out.mkdir(parents=True, exist_ok=True)
    except (OutputError, OSError) as exc:
        print(f"aerotrack-demo: error: {exc}", file=sys.stderr)
        return 2
    mcap, ytvis, video = out / "aerotrack_out.mcap", out / "results.json", out / "overlay.mp4"
    overrides = [arg for p in args.params for arg in ("-p", p)]
    code = replay.main([str(bag), "--output", str(mcap), "--ytvis", str(ytvis), "--overlay", str(video), *overrides])
    if code not in (0, 4):  # 4 = some frames dropped (reported above); results are still written
        return code
    try:
        n = strip_png(mcap, out / "overlay_strip.png")
    except OSError as exc:
        print(f"aerotrack-demo: error: {exc}", file=sys.stderr)
        return 2
    gt = gt_beside(bag)
    if gt.exists():
        from aerotrack_ros.eval import cli as eval_cli

        print(f"\nevaluation against {gt}:")
        eval_cli.main(["--gt", str(gt), "--results", str(ytvis), "--json", str(out / "METRICS.json")])
        metrics = json.loads((out / "METRICS.json").read_text())["overall"]
        print("overall: " + ", ".join(f"{k} {v:.1f}" for k, v in metrics.items()
                                      if isinstance(v, float) and k != "tracks_per_gt"))
        if metrics.get("tracks_per_gt") is not None:
            print(f"identity persistence: {metrics['pred_tracks']} predicted tracks for {metrics['gt_tracks']} "
                  f"GT objects ({metrics['tracks_per_gt']:.2f} per object), {metrics['IDSW']} ID switches, "
                  f"IDF1 {metrics['IDF1']:.1f} (per category: pred/GT and IDSW columns above)")
    print(f"\nlook at: {video} (overlay video), {out / 'overlay_strip.png'} ({n} overlay frames), "
          f"{ytvis}, {mcap}")
    return code


if __name__ == "__main__":
    sys.exit(main())
