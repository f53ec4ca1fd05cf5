"""Scratch prototypes of segmenter changes, measured with the quality harness (ours only, no ideal).

Not project code: each prototype subclasses FlowSegmenter and relies on private parts of the
current version (``_color_model``, ``_init_object``, the ``_Object`` fields), so a later rewrite of the
segmenter may break this script; the real change belongs in aerotrack_ros/backends/flow_segmenter.py. Parameter-only
variants go through ``-p`` as users set them.

    .venv/bin/python benchmarks/quality_prototypes.py [--data UAVDT_GT_DIR] [--variants a,b]

Scenes: those of bench_quality.py (the UAVDT renders it caches in --workdir, and the bundled bags).
→ prints a table, writes benchmarks/results/quality_prototypes.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from multiprocessing import Pool
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from aerotrack_ros.backends import config_from_params
from aerotrack_ros.backends.flow_segmenter import (
    FlowSegmenter,
    FlowSegmenterConfig,
    _largest_filled,
    _mask_iou,
)
from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.params import Settings
from aerotrack_ros.sim.oracle import load_gt

sys.path.insert(0, str(Path(__file__).resolve().parent))
from quality_harness import configured_segmenter, metrics_of, run_ours, summarise, traces
from scenes import BUNDLED, DEFAULT_DATA, DEFAULT_SCENES, ROOT, fail, uavdt_bag


class GrabCutRefine(FlowSegmenter):
    """Keyframe: the colour mask seeds GrabCut (eroded mask = sure object, mask = probable object, rest
    of the box = probable background, ring = background), 2 iterations on the padded ROI."""

    def _color_model(self, roi: np.ndarray, inbox: np.ndarray) -> np.ndarray:
        fg = super()._color_model(roi, inbox)
        if fg.sum() < 16:
            return fg
        gc = np.full(roi.shape[:2], cv2.GC_BGD, np.uint8)
        gc[inbox] = cv2.GC_PR_BGD
        gc[fg] = cv2.GC_PR_FGD
        gc[cv2.erode(fg.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)] = cv2.GC_FGD
        bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
        try:
            cv2.grabCut(np.ascontiguousarray(roi), gc, None, bgd, fgd, 2, cv2.GC_INIT_WITH_MASK)
        except cv2.error:
            return fg
        return _largest_filled((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)) & inbox


class Reseg(FlowSegmenter):
    """Every 5 frames: box → mask again on the propagated object's box (+10 %), kept when its IoU with
    the propagated mask is >= 0.5 (follows scale, turns and occlusion; appearance anchor renewed, motion
    state and keyframe colour kept)."""

    every, pad, min_iou = 5, 0.1, 0.5

    def start(self, image: np.ndarray, prompts: Any) -> dict:
        self._n = 0
        return super().start(image, prompts)

    def track(self, image: np.ndarray) -> dict:
        out = super().track(image)
        self._n += 1
        if self._n % self.every or not self._objects:
            return out
        h, w = self._shape
        self._padded = cv2.copyMakeBorder(self._prev, 1, 1, 1, 1, cv2.BORDER_REPLICATE)  # _anchor reads it
        objs = []
        for o in self._objects:
            mh, mw = o.mask.shape
            px, py = self.pad * mw, self.pad * mh
            box = (max(0.0, o.x0 - px), max(0.0, o.y0 - py), min(float(w), o.x0 + mw + px), min(float(h), o.y0 + mh + py))
            new = self._init_object(image, o.local_id, box)
            ok = new is not None and _mask_iou(o, new) >= self.min_iou
            objs.append(dataclasses.replace(new, vel=o.vel, rel=o.rel, color=o.color, tol=o.tol, strikes=o.strikes)
                        if ok else o)
        self._objects, self._padded = objs, None
        return self._crop_masks()


class VisibilityGate(FlowSegmenter):
    """Rigid objects: after placing the template, drop the pixels whose gray level differs from the
    object's (keyframe-anchored) appearance patch by more than ``gate`` levels (an occluder), unless that
    leaves under 30 % of the template; the template itself is kept, so the shape comes back when the
    occluder is passed."""

    gate = 40.0

    def track(self, image: np.ndarray) -> dict:
        out = super().track(image)
        gray = self._prev
        h, w = self._shape
        changed = False
        for o in self._objects:
            if not o.rigid:
                continue
            px, py = round(o.pos[0]), round(o.pos[1])
            th, tw = o.template.shape
            x0, y0, x1, y1 = max(0, px), max(0, py), min(w, px + tw), min(h, py + th)
            if x1 <= x0 or y1 <= y0:
                continue
            t = o.template[y0 - py:y1 - py, x0 - px:x1 - px]
            ref = o.patch[y0 - py + 1:y1 - py + 1, x0 - px + 1:x1 - px + 1]
            keep = t & (np.abs(gray[y0:y1, x0:x1].astype(np.float32) - ref) <= self.gate)
            if keep.sum() < 0.3 * o.template.sum() or keep.sum() == t.sum():
                continue
            rows, cols = np.flatnonzero(keep.any(1)), np.flatnonzero(keep.any(0))
            m = keep[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1].copy()
            m.flags.writeable = False
            o.mask, o.x0, o.y0, o.area = m, x0 + int(cols[0]), y0 + int(rows[0]), int(m.sum())
            o.ys, o.xs = np.nonzero(m)
            changed = True
        return self._crop_masks() if changed else out


class GateGC(VisibilityGate, GrabCutRefine):
    pass


CLASSES = {"gc_refine": GrabCutRefine, "reseg": Reseg, "gate": VisibilityGate, "gate+gc": GateGC}
# name → (replay parameters, prototype class or None)
VARIANTS: dict[str, tuple[dict, str | None]] = {
    "baseline": ({}, None),
    "gc_refine": ({}, "gc_refine"),
    "gc_refine+tiny6": ({"segmenter.tiny_px": 6}, "gc_refine"),
    "tiny6": ({"segmenter.tiny_px": 6}, None),
    "grabcut (mask_method)": ({"segmenter.mask_method": "grabcut"}, None),
    "color_ratio 5": ({"segmenter.color_ratio": 5.0}, None),
    "flow_scale 0.5": ({"segmenter.flow_scale": 0.5}, None),
    "color_strikes 3": ({"segmenter.color_strikes": 3}, None),
    "reseg every 5": ({}, "reseg"),
    "visibility gate": ({}, "gate"),
    "gate+gc_refine": ({}, "gate+gc"),
    "all warped (rigid_area_px 0)": ({"segmenter.rigid_area_px": 0}, None),
    "all rigid (rigid_area_px 1e6)": ({"segmenter.rigid_area_px": 1000000}, None),
}


def factory(cls_name: str | None) -> Any:
    if cls_name is None:
        return configured_segmenter

    def make(settings: Settings) -> FlowSegmenter:
        return CLASSES[cls_name](config_from_params(FlowSegmenterConfig, dict(settings.segmenter_params)))

    return make


def job(arg: tuple[str, str, str]) -> dict:
    variant, name, bag = arg
    params, cls_name = VARIANTS[variant]
    gt_path = gt_beside(bag)
    ours = run_ours(bag, params, factory(cls_name))
    trs, _ = traces(ours.rec, load_gt(gt_path))
    out: dict = {"variant": variant, "scene": name, "ms_per_frame": round(1e3 * ours.seconds / ours.frames_in, 2),
                 "metrics": metrics_of(json.loads(gt_path.read_text()), ours.results)}
    for cls, sel in (("all", trs), ("small", [t for t in trs if t.small]), ("large", [t for t in trs if not t.small])):
        s = summarise(sel, 25)
        out[cls] = {k: s.get(k) for k in ("keyframe_iou_mean", "late_iou_mean", "lost_share")}
    return out


def mean(rows: list[dict], get: Any) -> float | None:
    vals = [v for v in (get(r) for r in rows) if v is not None]
    return round(float(np.mean(vals)), 3) if vals else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA, help="folder with UAVDT M####_gt_whole.txt files")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()) / "aerotrack_quality")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "quality_prototypes.json")
    args = ap.parse_args(argv)
    unknown = [v for v in args.variants.split(",") if v and v not in VARIANTS]
    if unknown:
        fail(f"--variants: unknown {', '.join(unknown)} (known: {', '.join(VARIANTS)})")
    args.workdir.mkdir(parents=True, exist_ok=True)
    scenes = []
    if args.data and Path(args.data).is_dir():
        scenes += [(f"uavdt {s}", str(uavdt_bag(Path(args.data), s, args.frames, args.seed, args.workdir)[0]))
                   for s in DEFAULT_SCENES]
    scenes += [(f"bag {b.removesuffix('.mcap')}", str(ROOT / "bags" / b)) for b in BUNDLED]
    variants = [v for v in args.variants.split(",") if v]
    jobs = [(v, n, b) for v in variants for n, b in scenes]
    with Pool(args.jobs) as pool:
        rows = pool.map(job, jobs, chunksize=1)
    summary = {}
    for v in variants:
        summary[v] = {}
        for group in ("uavdt", "bag"):
            sel = [r for r in rows if r["variant"] == v and r["scene"].startswith(group)]
            if not sel:
                continue
            summary[v][group] = {
                **{f"{k}_{cls}": mean(sel, lambda r, k=k, cls=cls: r["metrics"].get(cls, {}).get(k))
                   for k in ("HOTA", "DetA", "AssA") for cls in ("all", "small", "large")},
                "keyframe_iou": mean(sel, lambda r: r["all"]["keyframe_iou_mean"]),
                "late_iou": mean(sel, lambda r: r["all"]["late_iou_mean"]),
                "lost_share": mean(sel, lambda r: r["all"]["lost_share"]),
                "ms_per_frame": mean(sel, lambda r: r["ms_per_frame"]),
            }
    args.out.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    for v, groups in summary.items():
        for g, s in groups.items():
            print(f"{v:22s} {g:6s} " + " ".join(f"{k} {s[k]}" for k in ("HOTA_all", "DetA_all", "HOTA_small",
                                                                          "HOTA_large", "keyframe_iou", "late_iou",
                                                                          "lost_share", "ms_per_frame")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
