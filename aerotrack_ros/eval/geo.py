"""Geo error of geo-referenced tracks against a generated bag's ground truth (``aerotrack-eval --geo-bag``).

Per GT frame, the output bag's instances (``/aerotrack/instances``) are matched to the GT masks one to one,
greedily by mask IoU >= ``IOU_MATCH`` (a correctly tracked object in that frame); each matched instance's
geo track (``/aerotrack/tracks/geo``, same global id, same image stamp) is compared with the object's
exact ground position (GT ``annotations[].ground_positions``). Reported per GT track and overall: median
and 95th percentile of the horizontal error in metres, and how often the reported covariance contains
the true error (its 95 % ellipse: Mahalanobis d² <= 5.991; and the 1-σ-per-axis rate for reference).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
from pycocotools import mask as mask_utils

from aerotrack_ros.eval.io import load_json

IOU_MATCH = 0.5
CHI2_95_2D = 5.991


def _gt_tracks(gt: dict, source: str) -> tuple[dict[int, int], list[dict]]:
    stamps = gt.get("info", {}).get("stamps_ns")
    if not isinstance(stamps, list):
        raise ValueError(f"{source}: info.stamps_ns missing (not a generated bag's GT)")
    anns = [a for a in gt.get("annotations", []) if isinstance(a, dict) and "ground_positions" in a]
    if not anns:
        raise ValueError(f"{source}: no annotation has ground_positions (generate the bag with a camera geometry)")
    return {int(s): i for i, s in enumerate(stamps)}, anns


def _read_bag(path: str | Path, node: str) -> tuple[dict[int, list], dict[int, dict[int, Any]]]:
    from aerotrack_ros.bag import open_bag, stamp_to_ns

    inst_topic, geo_topic = f"{node}/instances", f"{node}/tracks/geo"
    insts: dict[int, list] = {}
    geos: dict[int, dict[int, Any]] = {}
    with open_bag(path) as r:
        have = r.list_topics()
        for t in (inst_topic, geo_topic):
            if t not in have:
                raise ValueError(f"{str(path)!r} has no {t} (replay with geo.fix_topic set)")
        for m in r.messages([inst_topic, geo_topic]):
            stamp = stamp_to_ns(m.msg.header.stamp)
            if m.topic == inst_topic:
                insts[stamp] = [(i.global_id, {"size": [i.mask_height, i.mask_width], "counts": i.mask_counts.encode()})
                                for i in m.msg.instances]
            else:
                geos[stamp] = {t.global_id: t for t in m.msg.tracks}
    return insts, geos


def _gt_rle(seg: dict) -> dict:
    counts = seg["counts"]
    return {"size": seg["size"], "counts": counts.encode() if isinstance(counts, str) else counts}


def geo_errors(gt_path: str | Path, bag_path: str | Path, node: str = "/aerotrack") -> dict[str, Any]:
    """``{"per_track": {gt_id: {...}}, "overall": {...}}``: errors in metres (see the module doc)."""
    gt = load_json(gt_path, "GT")
    if not isinstance(gt, dict):
        raise ValueError(f"GT {gt_path}: expected a JSON object")
    frame_of, anns = _gt_tracks(gt, f"GT {gt_path}")
    insts, geos = _read_bag(bag_path, node)
    cats = {c["id"]: c["name"] for c in gt.get("categories", [])}
    per: dict[int, list[tuple[float, float, bool, bool]]] = {}
    for stamp, frame in frame_of.items():
        preds = insts.get(stamp, [])
        truth = [(a, a["segmentations"][frame], a["ground_positions"][frame]) for a in anns
                 if a["segmentations"][frame] is not None and a["ground_positions"][frame] is not None]
        if not preds or not truth:
            continue
        iou = np.asarray(mask_utils.iou([p[1] for p in preds], [_gt_rle(s) for _, s, _ in truth],
                                        [0] * len(truth)), dtype=np.float64).reshape(len(preds), len(truth))
        used_p, used_g = set(), set()
        for flat in np.argsort(-iou, axis=None, kind="stable"):
            i, j = divmod(int(flat), len(truth))
            if iou[i, j] < IOU_MATCH:
                break
            if i in used_p or j in used_g:
                continue
            used_p.add(i)
            used_g.add(j)
            g = geos.get(stamp, {}).get(preds[i][0])
            if g is None:
                continue
            lat, lon = truth[j][2]
            e, n, _ = pymap3d.geodetic2enu(g.latitude, g.longitude, 0.0, lat, lon, 0.0)
            d = np.array([e, n])
            cov = np.asarray(g.position_covariance, dtype=np.float64).reshape(3, 3)[:2, :2]
            try:
                m2 = float(d @ np.linalg.solve(cov, d))
            except np.linalg.LinAlgError:
                m2 = float("inf")
            sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
            per.setdefault(int(truth[j][0]["id"]), []).append(
                (float(np.hypot(e, n)), m2, m2 <= CHI2_95_2D, bool((np.abs(d) <= sd).all())))
    def stats(rows: list[tuple[float, float, bool, bool]]) -> dict[str, Any]:
        err = np.array([r[0] for r in rows])
        return {"frames": len(rows), "median_m": round(float(np.median(err)), 3),
                "p95_m": round(float(np.percentile(err, 95)), 3), "max_m": round(float(err.max()), 3),
                "covariance95_contains": round(float(np.mean([r[2] for r in rows])), 4)}
    by_id = {a["id"]: a for a in anns}
    out = {str(k): {"label": cats.get(by_id[k]["category_id"], "?"), **stats(v)} for k, v in sorted(per.items())}
    allrows = [r for v in per.values() for r in v]
    overall = {"tracks": len(per), **(stats(allrows) if allrows else {"frames": 0})}
    if allrows:
        overall["sigma1_both_axes"] = round(float(np.mean([r[3] for r in allrows])), 4)
    return {"per_track": out, "overall": overall}


def format_geo_table(geo: dict[str, Any]) -> str:
    lines = [f"{'GT track':<10}{'label':<12}{'frames':>7}{'median m':>10}{'p95 m':>9}{'max m':>9}{'cov95':>8}"]
    lines.append("-" * len(lines[0]))
    for k, r in geo["per_track"].items():
        lines.append(f"{k:<10}{r['label']:<12}{r['frames']:>7}{r['median_m']:>10.2f}{r['p95_m']:>9.2f}{r['max_m']:>9.2f}"
                     f"{100 * r['covariance95_contains']:>7.1f}%")
    o = geo["overall"]
    lines.append("-" * len(lines[0]))
    if o.get("frames"):
        lines.append(f"{'overall':<10}{str(o['tracks']) + ' tracks':<12}{o['frames']:>7}{o['median_m']:>10.2f}"
                     f"{o['p95_m']:>9.2f}{o['max_m']:>9.2f}{100 * o['covariance95_contains']:>7.1f}%")
    else:
        lines.append("overall: no matched geo track")
    return "\n".join(lines)
