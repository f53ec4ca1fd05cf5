"""Drift study of the embedded ``flow`` segmenter: how masks age between keyframes, mechanism by mechanism.

Scenes: one generated scene per failure mechanism (``aerotrack-generate-bag --preset mech_*``: objects
under trees and an overpass, stop-and-go, image rotation on curved roads, zoom, fast pan, dense touching
traffic; cached in --workdir), the bundled bags and, with --data, UAVDT renders (scenes.py, as bench_quality).
Per scene and variant (a set of ``-p`` overrides) the replay's frame path runs with the segmenter
recorded (quality_harness.run_ours); per segment age (frames since the keyframe):

- ``iou``: mean mask IoU of the prompts matched to a GT object (GT visible; a lost mask counts 0),
  ``iou_alive`` the same over the masks still published;
- ``ghost``: published masks of matched prompts with < 10 % of their pixels on any visible GT object
  (left behind on the road, stuck on an occluder, kept for a hidden object), over all published masks;
  masks of false-positive prompts (no GT object at the keyframe) are counted apart (``fp_masks``);
- ``unmasked``: matched objects still visible that have no mask;
- ``detach``: the first age at which a matched prompt's mask stops following its object (published
  while its object is hidden, or IoU < 0.1 with it while it is visible), as a histogram;
- ``rigid_gt``: the bound of any rigid propagation: mean IoU of the object's exact GT keyframe mask moved by
  its true motion (the shift of its GT visible box's centre, whole pixels) — what is lost here is shape
  change (turning, scaling, occlusion, leaving the image, sub-pixel motion), which no moved template follows;
  ``rigid_ours`` the same for ours' keyframe mask (keyframe quality times rigidity);
- HOTA of ours and of the ideal segmenter (GT masks, same prompts, same LIA) on the whole clip.

A variant's ``kf.<fix>:=true|false`` switches a keyframe candidate of ``flow_keyframe.FIXES`` (bench_keyframe.py).

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_drift.py [--data UAVDT_GT_DIR] [--frames 125]
     [--variant NAME=P:=V,P:=V ...] [--sets mech,bags,uavdt] [--cost] [--out benchmarks/results/drift]
→ prints a summary, writes OUT.json and OUT.png (IoU vs segment age per mechanism, first and last variant).
``--cost`` times the segmenter per frame for the first and the last variant side by side, frame by
frame in one run, on the bundled light_pan and dense bags.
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
from bench_keyframe import parse_variants, split_variant
from quality_harness import metrics_of, run_ours, run_scripted
from scenes import BUNDLED, DEFAULT_DATA, ROOT, scene_bag

from aerotrack_ros.params import parse_overrides
from aerotrack_ros.sim.config import mechanism_presets
from aerotrack_ros.sim.oracle import GtVideo, OracleSegmenter, RecordingSegmenter, load_gt, match_prompts

UAVDT_SCENES = ("M0101:0", "M0206:300", "M0401:0", "M0202:0", "M0210:0", "M0501:0")  # last three: held out
GHOST_COVER = 0.1  # a mask with less than this share of its pixels on visible GT objects is a ghost
DETACH_IOU = 0.1
AGES = 27  # ages 0..26 are kept (a segment is 25 frames, +1 where the old segment propagates onto the keyframe)
COUNTS = ("n_vis", "n_alive", "iou_alive_sum", "iou_sum", "unmasked", "published", "ghost", "fp_masks",
          "hidden_alive", "detached", "rigid_gt_sum", "rigid_ours_sum")


def _moved(m, dx: int, dy: int, size: tuple[int, int]):
    """``m`` shifted by whole pixels (cut at the image's edge)."""
    from aerotrack_ros.core.types import CropMask

    return CropMask.from_crop(m.crop, m.x0 + dx, m.y0 + dy, size)


def _centre(m) -> tuple[float, float]:
    x0, y0, x1, y1 = m.box
    return (x0 + x1) / 2, (y0 + y1) / 2


def _union(gt: GtVideo, f: int, cache: dict[int, np.ndarray]) -> np.ndarray:
    if f not in cache:
        u = np.zeros(gt.size, bool)
        for m in gt.masks[f].values():
            u[m.y0:m.y0 + m.crop.shape[0], m.x0:m.x0 + m.crop.shape[1]] |= m.crop
        cache.clear()
        cache[f] = u
    return cache[f]


def _cover(m, union: np.ndarray) -> float:
    sub = union[m.y0:m.y0 + m.crop.shape[0], m.x0:m.x0 + m.crop.shape[1]]
    return float(np.count_nonzero(sub & m.crop)) / max(1, m.area)


def drift_stats(rec: RecordingSegmenter, gt: GtVideo) -> dict:
    """Per-age sums (pooled by adding), keyframe IoUs and detach ages of one recorded run."""
    from aerotrack_ros.sim.oracle import crop_mask_iou

    c = {k: np.zeros(AGES) for k in COUNTS}
    key_iou: list[float] = []
    detach: list[int] = []
    segments_last: list[tuple[float, float]] = []  # per segment: (keyframe mean IoU, last-age mean IoU), lost = 0
    cache: dict[int, np.ndarray] = {}
    for seg in rec.segments:
        match = match_prompts(seg.prompts, gt.masks[seg.start], gt.category)
        frames = sorted(seg.outputs)
        followed = dict.fromkeys(match, True)
        key_gt = {lo: gt.masks[seg.start].get(tid) for lo, tid in match.items()}
        key_ours = seg.outputs.get(seg.start, {})
        per_age: dict[int, list[float]] = {}
        for f in frames:
            a = f - seg.start
            if a >= AGES:
                continue
            out = seg.outputs[f]
            union = _union(gt, f, cache)
            for lo, m in out.items():
                if not m.area:
                    continue
                c["published"][a] += 1
                if lo not in match:
                    c["fp_masks"][a] += 1
                elif _cover(m, union) < GHOST_COVER:
                    c["ghost"][a] += 1
            for lo, tid in match.items():
                g = gt.masks[f].get(tid)
                m = out.get(lo)
                alive = m is not None and m.area > 0
                if g is None:
                    if alive:
                        c["hidden_alive"][a] += 1
                        if followed[lo]:
                            followed[lo] = False
                            detach.append(a)
                    continue
                iou = crop_mask_iou(m, g) if alive else 0.0
                k0 = key_gt[lo]
                if k0 is not None and k0.area:  # the keyframe's GT / ours moved by the true motion
                    (cx0, cy0), (cx, cy) = _centre(k0), _centre(g)
                    dx, dy = round(cx - cx0), round(cy - cy0)
                    c["rigid_gt_sum"][a] += crop_mask_iou(_moved(k0, dx, dy, gt.size), g)
                    k1 = key_ours.get(lo)
                    if k1 is not None and k1.area:
                        c["rigid_ours_sum"][a] += crop_mask_iou(_moved(k1, dx, dy, gt.size), g)
                c["n_vis"][a] += 1
                c["iou_sum"][a] += iou
                per_age.setdefault(a, []).append(iou)
                if alive:
                    c["n_alive"][a] += 1
                    c["iou_alive_sum"][a] += iou
                    if a == 0:
                        key_iou.append(iou)
                    if iou < DETACH_IOU:
                        c["detached"][a] += 1
                        if followed[lo]:
                            followed[lo] = False
                            detach.append(a)
                else:
                    c["unmasked"][a] += 1
        if 0 in per_age and len(per_age) > 1:
            last = max(per_age)
            segments_last.append((float(np.mean(per_age[0])), float(np.mean(per_age[last]))))
    return {"counts": {k: v.tolist() for k, v in c.items()}, "key_iou": key_iou, "detach": detach,
            "segments_last": segments_last}


def summary(parts: list[dict], horizon: int = 25) -> dict:
    """Pooled curves and the headline numbers of some scenes' drift stats."""
    c = {k: np.sum([np.array(p["counts"][k]) for p in parts], axis=0) for k in COUNTS}
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = c["iou_sum"] / c["n_vis"]
        iou_alive = c["iou_alive_sum"] / c["n_alive"]
        rigid_gt = c["rigid_gt_sum"] / c["n_vis"]
        rigid_ours = c["rigid_ours_sum"] / c["n_vis"]
        ghost = c["ghost"] / c["published"]
    ages = [a for a in range(AGES) if c["n_vis"][a] > 0]
    last = max(a for a in ages if a < horizon) if ages else 0
    det = np.array([a for p in parts for a in p["detach"]], int)
    n_pairs = int(c["n_vis"][0])

    def r(x: float) -> float | None:
        return None if not np.isfinite(x) else round(float(x), 4)

    return {
        "pairs_at_keyframe": n_pairs,
        "keyframe_iou": r(iou[0]), "last_age": last, "last_iou": r(iou[last]),
        "last_over_keyframe": r(iou[last] / iou[0]) if ages else None,
        "last_iou_alive": r(iou_alive[last]),
        # the bound of a rigidly moved mask: the exact GT keyframe mask moved by the true motion (its
        # keyframe IoU is 1, so its last-age IoU is its last / keyframe ratio), and ours' keyframe mask moved so
        "rigid_gt_last_iou": r(rigid_gt[last]),
        "rigid_ours_last_over_keyframe": r(rigid_ours[last] / rigid_ours[0]) if ages else None,
        "ghost_share": r(c["ghost"].sum() / c["published"].sum()),
        "fp_mask_share": r(c["fp_masks"].sum() / c["published"].sum()),
        "hidden_alive_share": r(c["hidden_alive"].sum() / c["published"].sum()),
        "unmasked_share": r(c["unmasked"][1:].sum() / max(1, c["n_vis"][1:].sum())),  # after the keyframe
        "detached_share": r(len(det) / max(1, n_pairs)),
        "detach_age_median": float(np.median(det)) if det.size else None,
        "by_age": {"iou": [r(v) for v in iou], "iou_alive": [r(v) for v in iou_alive], "ghost": [r(v) for v in ghost],
                   "rigid_gt": [r(v) for v in rigid_gt], "rigid_ours": [r(v) for v in rigid_ours],
                   "unmasked": [r(v) for v in c["unmasked"] / np.maximum(1, c["n_vis"])],
                   "detach_hist": np.bincount(det, minlength=AGES).tolist() if det.size else [0] * AGES,
                   "n": c["n_vis"].astype(int).tolist(), "published": c["published"].astype(int).tolist()},
    }


def one_scene(job: tuple) -> dict:
    variant, params, group, name, source, workdir = job
    t0 = time.perf_counter()
    bag, gt_path = scene_bag(group, source, Path(workdir))
    gt = load_gt(gt_path)
    from aerotrack_ros.backends import flow_keyframe

    params, fixes = split_variant(params)  # kf.<fix>:=true|false: a keyframe candidate (flow_keyframe.FIXES)
    flow_keyframe.FIXES.update(flow_keyframe.FIX_DEFAULTS | fixes)
    ours_run = run_ours(bag, parse_overrides(params))
    rec, ours_json = ours_run.rec, ours_run.results
    stats = drift_stats(rec, gt)
    stats["segmenter_counts"] = dict(getattr(rec.inner, "counts", {}))  # withheld / shown again / ended hidden
    gt_doc = json.loads(Path(gt_path).read_text(encoding="utf-8"))
    ours = metrics_of(gt_doc, ours_json)["all"]
    ideal = metrics_of(gt_doc, run_scripted(ours_run, OracleSegmenter(gt), gt.size))["all"]
    stats["metrics"] = {"ours": {k: ours[k] for k in ("HOTA", "DetA", "AssA")},
                        "ideal": {k: ideal[k] for k in ("HOTA", "DetA", "AssA")},
                        "hota_ratio": round(ours["HOTA"] / ideal["HOTA"], 4) if ideal["HOTA"] else None}
    return {"variant": variant, "group": group, "name": name, "seconds": round(time.perf_counter() - t0, 1), **stats}


def cost(variants: list[tuple[str, list[str]]], frames: int) -> dict:
    """Segmenter ms per frame of the first and last variant, timed side by side on every frame in one run."""
    from aerotrack_ros.bag import detections_from_msg, image_to_rgb, open_bag
    from aerotrack_ros.core.recognizer import RecognizerConfig, postprocess
    from aerotrack_ros.params import resolve
    from aerotrack_ros.pipeline import make_backend

    out: dict = {}
    pair = [variants[0], variants[-1]]
    for name in ("light_pan.mcap", "dense.mcap"):
        reader = open_bag(ROOT / "bags" / name)
        images, dets = [], {}
        for m in reader.messages():
            if m.topic == "/detections":
                stamp, d = detections_from_msg(m.msg)
                dets[stamp] = d
            elif "image" in m.topic and len(images) < frames:
                images.append((m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec, image_to_rgb(m.msg)))
        from aerotrack_ros.backends import flow_keyframe

        segs, fixes = [], []
        for _, params in pair:
            rest, fx = split_variant(params)
            s = resolve(parse_overrides(rest))
            segs.append(make_backend("segmenter", s.segmenter_backend, s.segmenter_params))
            fixes.append(flow_keyframe.FIX_DEFAULTS | fx)
        ms = np.zeros((len(images), 2))
        for k, (stamp, img) in enumerate(images):
            prompts = None
            if k % 25 == 0:
                prompts, _ = postprocess(dets.get(stamp, []), RecognizerConfig(), img.shape[:2])
            order = (0, 1) if k % 2 == 0 else (1, 0)  # alternate who goes first (caches)
            for j in order:
                flow_keyframe.FIXES.update(fixes[j])
                t0 = time.perf_counter()
                segs[j].start(img, prompts) if prompts is not None else segs[j].track(img)
                ms[k, j] = 1e3 * (time.perf_counter() - t0)
        mean = ms.mean(axis=0)
        out[name.removesuffix(".mcap")] = {
            "frames": len(images), pair[0][0] + "_ms": round(float(mean[0]), 2), pair[1][0] + "_ms": round(float(mean[1]), 2),
            "ratio": round(float(mean[1] / mean[0]), 3),
            "median_ratio": round(float(np.median(ms[:, 1]) / np.median(ms[:, 0])), 3)}
    return out


def plot(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(report["variants"])
    first, last = names[0], names[-1]
    groups = list(report["summary"][last])
    cols = 4
    rows = (len(groups) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), squeeze=False)
    for ax, g in zip(axes.ravel(), groups, strict=False):
        for v, style in ((first, "--"), (last, "-")) if first != last else ((last, "-"),):
            s = report["summary"][v][g]
            by = s["by_age"]
            x = range(len(by["iou"]))
            ax.plot(x, [np.nan if y is None else y for y in by["iou"]], style, color="tab:blue",
                    label=f"{v} IoU (lost = 0)")
            ax.plot(x, [np.nan if y is None else y for y in by["ghost"]], style, color="tab:red",
                    label=f"{v} ghost share")
            if v == last and "rigid_gt" in by:  # the bounds of a rigidly moved mask (the same for every variant)
                ax.plot(x, [np.nan if y is None else y for y in by["rigid_gt"]], ":", color="tab:green",
                        label="GT keyframe mask moved by the true motion")
                ax.plot(x, [np.nan if y is None else y for y in by["rigid_ours"]], ":", color="tab:olive",
                        label="ours' keyframe mask moved by the true motion")
        ax.set_title(f"{g}", fontsize=9)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.set_xlabel("segment age (frames since keyframe)", fontsize=8)
    for ax in axes.ravel()[len(groups):]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    which = f"{first} dashed, {last} solid" if first != last else last
    fig.suptitle(f"bench_drift: mask IoU and ghosts vs segment age ({which}; dotted: rigid bounds)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA, help="folder with UAVDT M####_gt_whole.txt (default $UAVDT_GT_DIR)")
    ap.add_argument("--uavdt-scenes", default=",".join(UAVDT_SCENES))
    ap.add_argument("--uavdt-frames", type=int, default=300)
    ap.add_argument("--mechanisms", default=",".join(mechanism_presets))
    ap.add_argument("--frames", type=int, default=125, help="frames per mechanism scene")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--bags", default=",".join(BUNDLED))
    ap.add_argument("--sets", default="mech,bags,uavdt", help="which scene sets run")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=P:=V,P:=V",
                    help="a named set of -p overrides (repeatable; default: one variant 'defaults')")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cost", action="store_true", help="also time the first vs last variant per frame")
    ap.add_argument("--cost-frames", type=int, default=150)
    ap.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()) / "aerotrack_quality")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "drift")
    args = ap.parse_args(argv)
    variants = parse_variants(args.variant)
    sets = {x for x in args.sets.split(",") if x}  # '' with --cost: the timing only
    args.workdir.mkdir(parents=True, exist_ok=True)
    scenes: list[tuple[str, str, object]] = []
    skipped = []
    if "mech" in sets:
        scenes += [("mech", m, (m, args.frames, args.seed)) for m in args.mechanisms.split(",") if m]
    if "bags" in sets:
        scenes += [("bags", b.removesuffix(".mcap"), str(ROOT / "bags" / b)) for b in args.bags.split(",") if b]
    if "uavdt" in sets:
        if Path(args.data).is_dir():
            scenes += [("uavdt", s, (Path(args.data), s, args.uavdt_frames, 1))
                       for s in args.uavdt_scenes.split(",") if s]
        else:
            skipped.append(f"UAVDT: no folder {args.data!r} (pass --data or set UAVDT_GT_DIR)")
    jobs = [(v, ps, g, n, src, str(args.workdir)) for v, ps in variants for g, n, src in scenes]
    t0 = time.perf_counter()
    if args.jobs > 1 and len(jobs) > 1:
        with Pool(min(args.jobs, len(jobs))) as pool:
            results = pool.map(one_scene, jobs, chunksize=1)
    else:
        results = [one_scene(j) for j in jobs]
    report: dict = {"variants": dict(variants), "skipped": skipped, "summary": {}, "scenes": {}}
    for v, _ in variants:
        mine = [r for r in results if r["variant"] == v]
        groups: dict[str, list[dict]] = {}
        for r in mine:
            groups.setdefault(r["name"] if r["group"] == "mech" else r["group"], []).append(r)
            report["scenes"].setdefault(v, {})[r["name"]] = {"metrics": r["metrics"],
                                                             "segmenter_counts": r["segmenter_counts"], **summary([r])}
        if len(groups) > 1:
            groups["all generated + bundled"] = [r for r in mine if r["group"] != "uavdt"]
        report["summary"][v] = {g: summary(rs) | {
            "hota_ratio_mean": round(float(np.mean([r["metrics"]["hota_ratio"] for r in rs])), 4)}
            for g, rs in groups.items()}
    if args.cost:
        report["cost"] = cost(variants, args.cost_frames)
    report["seconds"] = round(time.perf_counter() - t0, 1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(report, indent=1))
    if any(report["summary"].values()):
        plot(report, args.out.with_suffix(".png"))
    keys = ("keyframe_iou", "last_iou", "last_over_keyframe", "rigid_gt_last_iou", "rigid_ours_last_over_keyframe",
            "ghost_share", "fp_mask_share", "unmasked_share", "detached_share", "hota_ratio_mean")
    for v, _ in variants:
        print(f"== {v}")
        for g, s in report["summary"][v].items():
            print(f"  {g:26s} " + " ".join(f"{k}={s[k]}" for k in keys))
    if "cost" in report:
        print("cost:", json.dumps(report["cost"]))
    print(f"{report['seconds']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
