"""Keyframe masks of the embedded ``flow`` segmenter against exact GT, split by cause.

Every 25th frame of each scene (the keyframes of the default Δ) the bag's detections go through the
Recognizer post-processing and each variant's segmenter ``start`` turns the prompts into masks; each
prompt matched to a GT object (oracle.match_prompts) is scored by mask IoU with the object's visible GT
mask, precision (share of the mask on the object) and recall, and filed under one cause (first that holds):

- ``occluded``: the object's visible area is < 80 % of its largest visible area within ±25 frames
  (a canopy / overpass hides part of it: the box holds occluder pixels);
- ``touching``: other objects' visible pixels cover >= 3 % of the prompt box grown by 2 px;
- ``thin``: the box's short side < 8 px or its aspect ratio >= 3;
- ``low_contrast``: the RGB distance between the object's mean colour and the ring's (box padded by
  50 %, objects left out) < 40;
- ``clean``: none of these.

Scenes: the mechanism presets, the bundled bags and UAVDT renders (scenes.py, cached as bench_drift).
Variants are ``NAME=P:=V,...`` as in bench_drift; a parameter ``kf.<fix>:=true|false`` switches one of
the keyframe candidates of ``flow_keyframe.FIXES`` on or off (benchmark-only switch, no node parameter).
Each keyframe's ``start`` is timed for every variant on the same frame, alternating who goes first.

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_keyframe.py [--variant NAME=...] [--sets mech,bags,uavdt]
     [--out benchmarks/results/keyframe]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scenes import BUNDLED, DEFAULT_DATA, ROOT, check_params, fail, scene_bag

from aerotrack_ros.params import parse_overrides
from aerotrack_ros.sim.config import mechanism_presets

UAVDT_SCENES = ("M0101:0", "M0206:300", "M0401:0", "M0202:0", "M0210:0", "M0501:0")
CAUSES = ("occluded", "touching", "thin", "low_contrast", "clean")
EVERY = 25


def parse_variants(specs: list[str]) -> list[tuple[str, list[str]]]:
    """``--variant NAME=P:=V,P:=V`` options -> (name, params); a bad -p fails here (default: 'defaults')."""
    variants = []
    for v in specs or ["defaults="]:
        name, _, ps = v.partition("=")
        params = [p for p in ps.split(",") if p.strip()]
        try:
            rest, _ = split_variant(params)
        except ValueError as exc:
            fail(f"--variant {v!r}: {exc}")
        check_params(rest, f"--variant {v!r}")  # names, values and ranges: one line, before any scene runs
        variants.append((name, params))
    return variants


def split_variant(params: list[str]) -> tuple[list[str], dict[str, bool]]:
    """-p overrides and the ``kf.<fix>:=bool`` switches of flow_keyframe.FIXES."""
    from aerotrack_ros.backends.flow_keyframe import FIX_DEFAULTS

    fixes = {}
    rest = []
    for p in params:
        if p.startswith("kf."):
            k, _, v = p[3:].partition(":=")
            word = v.strip().lower()
            if k not in FIX_DEFAULTS or word not in ("1", "true", "yes", "on", "0", "false", "no", "off"):
                raise ValueError(f"kf switch {p!r}: expected kf.<{'|'.join(FIX_DEFAULTS)}>:=true|false")
            fixes[k] = word in ("1", "true", "yes", "on")
        else:
            rest.append(p)
    return rest, fixes


def make_segmenter(params: list[str]):
    from aerotrack_ros.backends import flow_keyframe
    from aerotrack_ros.params import resolve
    from aerotrack_ros.pipeline import make_backend

    rest, fixes = split_variant(params)
    s = resolve(parse_overrides(rest))
    seg = make_backend("segmenter", s.segmenter_backend, s.segmenter_params)
    return seg, fixes, flow_keyframe


def cause_of(gt, f: int, tid: int, box: tuple, img: np.ndarray, areas: dict) -> str:
    g = gt.masks[f][tid]
    h, w = gt.size
    hist = [areas[k][tid] for k in range(max(0, f - 25), min(gt.length, f + 26)) if tid in areas[k]]
    if g.area < 0.8 * max(hist):
        return "occluded"
    x0, y0 = max(0, int(box[0]) - 2), max(0, int(box[1]) - 2)
    x1, y1 = min(w, int(np.ceil(box[2])) + 2), min(h, int(np.ceil(box[3])) + 2)
    others = np.zeros((y1 - y0, x1 - x0), bool)
    objs = np.zeros((h, w), bool)
    for t, m in gt.masks[f].items():
        sub = np.zeros((h, w), bool)
        sub[m.y0:m.y0 + m.crop.shape[0], m.x0:m.x0 + m.crop.shape[1]] = m.crop
        objs |= sub
        if t != tid:
            others |= sub[y0:y1, x0:x1]
    if others.mean() >= 0.03:
        return "touching"
    bw, bh = box[2] - box[0], box[3] - box[1]
    if min(bw, bh) < 8 or max(bw, bh) / max(1e-6, min(bw, bh)) >= 3:
        return "thin"
    px, py = int(0.5 * bw) + 1, int(0.5 * bh) + 1
    rx0, ry0, rx1, ry1 = max(0, x0 - px), max(0, y0 - py), min(w, x1 + px), min(h, y1 + py)
    ring = np.zeros((h, w), bool)
    ring[ry0:ry1, rx0:rx1] = True
    ring[y0:y1, x0:x1] = False
    ring &= ~objs
    full = g.full()
    if ring.any() and np.linalg.norm(img[full].mean(0) - img[ring].mean(0)) < 40:
        return "low_contrast"
    return "clean"


def one_scene(job: tuple) -> dict:
    variants, group, name, source, workdir = job
    from aerotrack_ros.bag import detections_from_msg, image_to_rgb, open_bag
    from aerotrack_ros.core.recognizer import RecognizerConfig, postprocess
    from aerotrack_ros.sim.oracle import crop_mask_iou, load_gt, match_prompts

    bag, gt_path = scene_bag(group, source, Path(workdir))
    gt = load_gt(gt_path)
    areas = [{t: m.area for t, m in fr.items()} for fr in gt.masks]
    segs = [make_segmenter(ps) for _, ps in variants]
    defaults = dict(segs[0][2].FIX_DEFAULTS)
    rows: dict[str, list] = {v: [] for v, _ in variants}
    ms = np.zeros(len(variants))
    dets: dict[int, list] = {}
    keyframes = []  # (frame, stamp, image): a frame's detections may come after its image
    k = 0
    for m in open_bag(bag).messages():
        if m.topic == "/detections":
            stamp, d = detections_from_msg(m.msg)
            dets[stamp] = d
        elif "image" in m.topic:
            if k % EVERY == 0 and k < gt.length:
                keyframes.append((k, m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec, image_to_rgb(m.msg)))
            k += 1
    for f, stamp, img in keyframes:
        prompts, _ = postprocess(dets.get(stamp, []), RecognizerConfig(), img.shape[:2])
        match = match_prompts(prompts, gt.masks[f], gt.category)
        causes = {lo: cause_of(gt, f, tid, prompts[lo - 1].box, img, areas) for lo, tid in match.items()}
        order = range(len(variants)) if (f // EVERY) % 2 == 0 else reversed(range(len(variants)))
        for j in order:
            seg, fixes, mod = segs[j]
            mod.FIXES.update(defaults | fixes)
            t0 = time.perf_counter()
            out = seg.start(img, prompts)
            ms[j] += time.perf_counter() - t0
            for lo, tid in match.items():
                pm, g = out.get(lo), gt.masks[f][tid]
                iou = crop_mask_iou(pm, g) if pm is not None and pm.area else 0.0
                inter = iou * (pm.area + g.area) / (1 + iou) if pm is not None and pm.area else 0.0
                prec = inter / pm.area if pm is not None and pm.area else 0.0
                rows[variants[j][0]].append((causes[lo], iou, prec, inter / g.area))
    segs[0][2].FIXES.update(defaults)
    return {"group": group, "name": name, "rows": rows, "start_s": dict(zip([v for v, _ in variants], ms.tolist()))}


def table(rows: list) -> dict:
    out = {}
    for c in (*CAUSES, "all"):
        sel = [r for r in rows if c in ("all", r[0])]
        if sel:
            a = np.array([r[1:] for r in sel])
            out[c] = {"n": len(sel), "iou": round(float(a[:, 0].mean()), 4), "precision": round(float(a[:, 1].mean()), 4),
                      "recall": round(float(a[:, 2].mean()), 4)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--uavdt-scenes", default=",".join(UAVDT_SCENES))
    ap.add_argument("--uavdt-frames", type=int, default=300)
    ap.add_argument("--frames", type=int, default=125)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sets", default="mech,bags,uavdt")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=P:=V,P:=V")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()) / "aerotrack_quality")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "keyframe")
    args = ap.parse_args(argv)
    variants = parse_variants(args.variant)
    sets = set(args.sets.split(","))
    args.workdir.mkdir(parents=True, exist_ok=True)
    scenes: list = []
    if "mech" in sets:
        scenes += [("mech", m, (m, args.frames, args.seed)) for m in mechanism_presets]
    if "bags" in sets:
        scenes += [("bags", b.removesuffix(".mcap"), str(ROOT / "bags" / b)) for b in BUNDLED]
    if "uavdt" in sets and Path(args.data).is_dir():
        scenes += [("uavdt", s, (Path(args.data), s, args.uavdt_frames, 1)) for s in args.uavdt_scenes.split(",")]
    jobs = [(variants, g, n, src, str(args.workdir)) for g, n, src in scenes]
    t0 = time.perf_counter()
    with Pool(min(args.jobs, len(jobs))) as pool:
        results = pool.map(one_scene, jobs, chunksize=1)
    report: dict = {"variants": dict(variants), "sets": {}, "start_ms_ratio": {}}
    for grp in ("mech", "bags", "uavdt"):
        mine = [r for r in results if r["group"] == grp]
        if not mine:
            continue
        report["sets"][grp] = {v: table([x for r in mine for x in r["rows"][v]]) for v, _ in variants}
        tot = {v: sum(r["start_s"][v] for r in mine) for v, _ in variants}
        base = tot[variants[0][0]]
        report["start_ms_ratio"][grp] = {v: round(t / base, 3) for v, t in tot.items()}
    report["scenes"] = {r["name"]: {v: table(r["rows"][v]) for v, _ in variants} for r in results}
    report["seconds"] = round(time.perf_counter() - t0, 1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(report, indent=1))
    for grp, tv in report["sets"].items():
        print(f"== {grp}  start() time vs {variants[0][0]}: {report['start_ms_ratio'][grp]}")
        for v, t in tv.items():
            print(f"  {v:14s} " + " ".join(f"{c}:{x['n']}/{x['iou']:.3f}(p{x['precision']:.2f},r{x['recall']:.2f})"
                                           for c, x in t.items()))
    print(f"{report['seconds']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
