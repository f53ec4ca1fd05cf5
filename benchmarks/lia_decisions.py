"""Which re-identifications two LIA profiles decide differently on a bag, and which of them the GT supports.

Each profile runs in its own process (the flow Segmenter's GrabCut draws from OpenCV's per-process RNG, so
both see the masks ``aerotrack-replay`` makes) through ``bench_lia_headroom.run`` (the replay's pipeline).
Every new local id of a segment is logged with the GT object its first box overlaps (box IoU >= 0.5) and the
outcome: a new global id, or the GT object that the matched global id was issued for. Lines where the two
profiles differ: ``ok`` (the id of the same GT object), ``WRONG`` (another object's id) or ``new``.

Run: .venv/bin/python benchmarks/lia_decisions.py BAG [--a paper] [--b uav] [--segmenter ours|oracle]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import ClassVar

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_lia_headroom as bh

from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.core.boxes import box_iou_matrix
from aerotrack_ros.core.lia import LIA


class Decisions(LIA):
    """The profile's LIA, logging (frame, GT object of the box, outcome, global id, segment) per new local id."""

    log: ClassVar[list] = []

    def __init__(self, config, image_size=(0, 0)) -> None:
        super().__init__(config, image_size)
        self.birth: dict[int, int | None] = {}  # global id -> GT object of the box it was issued for

    def _gt_of(self, box) -> int | None:
        gt, frame = bh.IdOracle.gt, bh.IdOracle.frame
        now = gt.masks[frame] if frame < gt.length else {}
        if not now:
            return None
        tids = list(now)
        iou = box_iou_matrix(np.asarray([box], float), np.array([now[t].box for t in tids], float))[0]
        j = int(iou.argmax())
        return tids[j] if iou[j] >= 0.5 else None

    def assign(self, segment, boxes, same_frame=False):
        before = dict(self._phi) if segment == self._segment and not self._ended else {}
        out = super().assign(segment, boxes, same_frame)
        for lo, g in out.items():
            if g < 0 or lo in before:
                continue
            tid = self._gt_of(boxes[lo])
            if g in self.new_ids:
                self.birth[g] = tid
            Decisions.log.append((bh.IdOracle.frame, tid, "new" if g in self.new_ids else self.birth.get(g), g, segment))
        return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path)
    ap.add_argument("--a", default="paper")
    ap.add_argument("--b", default="uav")
    ap.add_argument("--segmenter", default="ours", choices=("ours", "oracle"))
    ap.add_argument("--dump", type=Path, help=argparse.SUPPRESS)  # one profile, in a child process
    args = ap.parse_args(argv)
    if args.dump:
        row, _ = bh.run(args.bag, args.a, args.segmenter, gt_beside(args.bag), associator=Decisions)
        args.dump.write_text(json.dumps({"row": row, "log": Decisions.log}))
        return 0
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for prof in (args.a, args.b):
            out = Path(tmp) / f"{prof}.json"
            subprocess.run([sys.executable, __file__, str(args.bag), "--a", prof, "--segmenter", args.segmenter,
                            "--dump", str(out)], check=True, capture_output=True)
            runs[prof] = json.loads(out.read_text())
    for prof, r in runs.items():
        print(prof, {k: r["row"][k] for k in ("HOTA", "AssA", "IDF1", "tracks_per_gt")})
    da, db = ({(f, t): (res, g) for f, t, res, g, _ in runs[p]["log"] if t is not None} for p in (args.a, args.b))

    def verdict(x, tid) -> str:
        return "-" if not x else "ok" if x[0] == tid else "new" if x[0] == "new" else "WRONG"
    for k in sorted(set(da) | set(db)):
        x, y = da.get(k), db.get(k)
        if (x and x[0]) != (y and y[0]):
            print(f"frame {k[0]:4d} GT {k[1]:4d}  {args.a}: {x} {verdict(x, k[1])}   {args.b}: {y} {verdict(y, k[1])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
