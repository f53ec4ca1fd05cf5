"""Mask-quality harness (bench_quality.py, bench_drift.py, quality_prototypes.py): the replay's pipeline with
the real Segmenter, the ideal one, and mixes of both.

``measure(bag, gt)`` runs, on one bag with exact GT (``aerotrack-generate-bag``, bundled or UAVDT):

- **ours**: the replay's pipeline (its default parameters, the query recorded in the bag, the inline
  Recognizer calls) fed by the replay's bag loop (``aerotrack_ros.bag_input``: same topics, lookahead and
  query staging) with the configured Segmenter wrapped by a :class:`RecordingSegmenter`, so every
  prompt, mask and end reason is kept. The YouTube-VIS results are those ``aerotrack-replay`` writes.
- **ideal**: the same Recognizer prompts and LIA with :class:`OracleSegmenter` (exact GT masks for
  the prompts that match a GT object, nothing for false-positive prompts), replayed from what ours read
  (stamps, detections, recorded queries at the same frames): the bag is read once.
- **ladder**: four mixes replayed through the same LIA with :class:`ScriptedSegmenter`, each adding
  one error source of ours to the ideal: ``gt_masks`` (GT masks for matched prompts, ours' masks for
  false-positive prompts), ``rigid_gt`` (the GT keyframe mask moved along the GT motion: a perfect
  keyframe mask that keeps its shape), ``keyframe`` (ours' keyframe mask moved the same way: no
  drift, no loss), ``no_loss`` (ours' masks while alive; after ours drops an object, the
  ``keyframe`` rung's mask: the loss undone at keyframe quality). ``ours`` is the last rung, so
  ideal → gt_masks → rigid_gt → keyframe → no_loss → ours splits the gap into false-positive
  handling, shape change a rigid mask cannot follow, keyframe mask quality, drift while alive and
  early loss. The motion used is the shift of the GT visible box's centre, in whole pixels.

Per matched prompt (prompt box IoU >= 0.5 with a GT object's visible box at the keyframe, >= 0.2 if
the label is right; see :func:`oracle.match_prompts`) it measures
the mask IoU against the exact GT over the segment age (frames since the keyframe), whether ours
still has the object, and why it ended; everything split by object size (GT visible area at the
keyframe < ``small_px`` or not). HOTA / DetA / AssA / LocA come from ``aerotrack_ros.eval`` on the
whole clip, and per size class (GT tracks by their median visible area; each predicted track goes to
the class of the GT track it overlaps most).
"""

from __future__ import annotations

import copy
import json
import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pycocotools import mask as mask_utils

from aerotrack_ros.bag_input import BagInput
from aerotrack_ros.core.protocols import Segmenter
from aerotrack_ros.core.recognizer import parse_query
from aerotrack_ros.core.types import CropMask, Detection
from aerotrack_ros.eval import evaluate, parse_gt, parse_results
from aerotrack_ros.eval.similarity import video_similarity
from aerotrack_ros.frames import FrameProcessor, InputFrame
from aerotrack_ros.params import Settings, resolve
from aerotrack_ros.pipeline import build_pipeline, make_backend
from aerotrack_ros.results import YtvisResults
from aerotrack_ros.sim.oracle import (
    GtVideo,
    OracleSegmenter,
    RecordingSegmenter,
    ScriptedSegmenter,
    SegmentRecord,
    box_centre,
    crop_mask_iou,
    load_gt,
    match_prompts,
    shifted,
)

log = logging.getLogger(__name__)
SMALL_PX = 300
METRICS = ("HOTA", "DetA", "AssA", "LocA", "DetRe", "DetPr", "IDF1", "MaskJ")
LADDER = ("ideal", "gt_masks", "rigid_gt", "keyframe", "no_loss", "ours")  # one error source added per rung


# ---------------------------------------------------------------------- runs
SegmenterFactory = Callable[[Settings], Segmenter]


def configured_segmenter(settings: Settings) -> Segmenter:
    return make_backend("segmenter", settings.segmenter_backend, settings.segmenter_params)


@dataclass
class Frame:
    """One frame ours processed: what the scripted runs replay at the same index."""

    index: int
    stamp: int
    frame_id: str
    query: str | None = None  # a recorded query staged on this frame (as aerotrack-replay stages it)


@dataclass
class OursRun:
    """The recorded run of ours and what the scripted runs need from the bag (read once, by it)."""

    rec: RecordingSegmenter
    results: list[dict]
    seconds: float
    params: dict[str, Any]  # the replay's parameters (offline, with the query given or recorded)
    frames_in: int
    frames: list[Frame] = field(default_factory=list)
    detections: dict[int, list[Detection]] = field(default_factory=dict)  # by stamp


class _ResultsSink:
    """A FrameProcessor sink that keeps only the YouTube-VIS results (no bag, no label image, no overlay)
    and the stamp and frame id of every processed frame."""

    def __init__(self, results: YtvisResults) -> None:
        self.results = results
        self.frames: list[Frame] = []

    def wants(self, key: str) -> bool:
        return False

    def emit(self, key: str, data: bytes, frame: InputFrame, stamp_ns: int) -> None:
        pass

    def frame_done(self, frame: InputFrame, out: Any) -> None:
        self.results.add(frame.index, out.result if out else None, out.rles if out else None)
        if out is not None:
            query = (frame.settings or {}).get("query")
            self.frames.append(Frame(frame.index, out.result.stamp, out.result.frame_id, query))


def run_ours(bag: str | Path, params: Mapping[str, Any] | None = None,
             segmenter: SegmenterFactory = configured_segmenter) -> OursRun:
    """aerotrack-replay's frame path (its BagInput and bag loop, a FrameProcessor) with the Segmenter
    (default: the configured one) recorded."""
    inp = BagInput.open(bag, params)
    rec = RecordingSegmenter(segmenter(inp.settings))
    pipe = build_pipeline(inp.settings, threaded=False, segmenter=rec)
    inp.apply_first_label_info(pipe.recognizer)
    results = YtvisResults(pipe.engine.phrases)
    sink = _ResultsSink(results)
    proc = FrameProcessor(pipe, sink)
    detections: dict[int, list[Detection]] = {}
    t0 = time.perf_counter()

    def process(frame: InputFrame) -> None:
        rec.frame = frame.index
        proc.process(frame)

    try:
        read = inp.read(proc, process, results=results, on_detections=detections.__setitem__)
        if read.error:
            raise ValueError(f"{bag}: {read.error}")
        proc.finish()
    finally:
        rec.close()
    return OursRun(rec, results.to_json(), time.perf_counter() - t0, inp.params, read.frames_in, sink.frames,
                   detections)


def run_scripted(ours: OursRun, segmenter: Any, size: tuple[int, int]) -> list[dict]:
    """Same prompts, queries and LIA as ``ours`` with ``segmenter`` (frame-indexed, needs no pixels: a blank
    image is pushed)."""
    settings = resolve(ours.params)
    if settings.lia.camera_motion:
        raise ValueError("lia.camera_motion needs the images; the scripted runs push blank frames")
    pipe = build_pipeline(settings, threaded=False, segmenter=segmenter)
    engine, recognizer = pipe.engine, pipe.recognizer
    results = YtvisResults(engine.phrases)
    blank = np.zeros((*size, 3), np.uint8)
    for f in ours.frames:
        if f.query is not None:
            results.add_phrases(parse_query(f.query))
            engine.set_query(f.query)
        if f.stamp in ours.detections:
            recognizer.add(f.stamp, ours.detections[f.stamp])  # type: ignore[attr-defined]
        segmenter.frame = f.index
        results.add(f.index, engine.push(blank, f.stamp, f.frame_id))
    results.frames = max(results.frames, ours.frames_in)  # skipped frames keep their (empty) slots
    engine.finish()
    return results.to_json()


# ---------------------------------------------------------------------- per-prompt traces
@dataclass
class PairTrace:
    """One prompt matched to a GT object, over its segment (index = segment age)."""

    start: int
    local: int
    tid: int
    key_area: int  # GT visible pixels at the keyframe
    iou: list[float] = field(default_factory=list)  # ours vs GT where both exist, else nan
    gt_visible: list[bool] = field(default_factory=list)
    alive: list[bool] = field(default_factory=list)
    end: tuple[int, str] | None = None  # (age, reason) where ours dropped it while GT still had it
    key_precision: float | None = None  # keyframe mask: |ours ∩ GT| / |ours|
    key_recall: float | None = None  # |ours ∩ GT| / |GT|

    @property
    def small(self) -> bool:
        return self.key_area < SMALL_PX


def traces(rec: RecordingSegmenter, gt: GtVideo) -> tuple[list[PairTrace], dict[str, int]]:
    """Per matched prompt its IoU/visibility/alive series; plus counts of prompts (matched or not)."""
    out: list[PairTrace] = []
    counts = {"prompts": 0, "matched": 0, "unmatched": 0}
    for seg in rec.segments:
        frames = sorted(seg.outputs)
        match = match_prompts(seg.prompts, gt.masks[seg.start], gt.category)
        counts["prompts"] += len(seg.prompts)
        counts["matched"] += len(match)
        counts["unmatched"] += len(seg.prompts) - len(match)
        for lo, tid in sorted(match.items()):
            g0 = gt.masks[seg.start][tid]
            tr = PairTrace(seg.start, lo, tid, g0.area)
            m0 = seg.outputs.get(seg.start, {}).get(lo)
            if m0 is not None and m0.area:
                inter = crop_mask_iou(m0, g0) * (m0.area + g0.area) / (1 + crop_mask_iou(m0, g0))
                tr.key_precision, tr.key_recall = inter / m0.area, inter / g0.area
            for f in frames:
                g = gt.masks[f].get(tid)
                m = seg.outputs[f].get(lo)
                tr.gt_visible.append(g is not None)
                tr.alive.append(m is not None and m.area > 0)
                tr.iou.append(crop_mask_iou(m, g) if (g is not None and m is not None) else float("nan"))
            for a in range(1, len(tr.alive)):
                if tr.alive[a - 1] and not tr.alive[a] and tr.gt_visible[a]:
                    ended = seg.ended.get(lo)
                    tr.end = (a, ended[1] if ended else "other")
                    break
            out.append(tr)
    return out, counts


def summarise(trs: list[PairTrace], horizon: int) -> dict:
    """Keyframe IoU, IoU by age (alive only, and with lost = 0), survival, early loss and its reasons."""
    if not trs:
        return {"pairs": 0}
    ages = range(horizon)
    by_age: dict[str, list] = {"iou_alive": [], "iou_with_loss": [], "survival": [], "n": []}
    for a in ages:
        vis = [t for t in trs if a < len(t.alive) and t.gt_visible[a]]
        alive = [t.iou[a] for t in vis if t.alive[a]]
        by_age["n"].append(len(vis))
        by_age["iou_alive"].append(float(np.mean(alive)) if alive else None)
        by_age["iou_with_loss"].append(float(np.mean([t.iou[a] if t.alive[a] else 0.0 for t in vis])) if vis else None)
        by_age["survival"].append(len(alive) / len(vis) if vis else None)
    key = np.array([t.iou[0] for t in trs if t.alive and t.alive[0]])
    prec = np.array([t.key_precision for t in trs if t.key_precision is not None])
    recall = np.array([t.key_recall for t in trs if t.key_recall is not None])
    rejected = sum(1 for t in trs if not t.alive or not t.alive[0])
    lost = [t for t in trs if t.end is not None]
    reasons: dict[str, int] = {}
    for t in lost:
        reasons[t.end[1]] = reasons.get(t.end[1], 0) + 1  # type: ignore[index]
    vis_frames = sum(sum(v for v in t.gt_visible[1:]) for t in trs)
    lost_frames = sum(sum(v and not al for v, al in zip(t.gt_visible[1:], t.alive[1:], strict=True)) for t in trs)
    ghost = sum(sum(al and not v for v, al in zip(t.gt_visible, t.alive, strict=True)) for t in trs)
    late = [t.iou[a] for t in trs for a in range(max(1, len(t.alive) - 5), len(t.alive))
            if t.gt_visible[a] and t.alive[a]]
    return {
        "pairs": len(trs),
        "keyframe_iou_mean": float(key.mean()) if key.size else None,
        "keyframe_iou_quantiles": [float(q) for q in np.quantile(key, [0.1, 0.25, 0.5, 0.75, 0.9])] if key.size else None,
        "keyframe_iou_below_0.5": float((key < 0.5).mean()) if key.size else None,
        "keyframe_rejected": rejected,
        "keyframe_precision_mean": float(prec.mean()) if prec.size else None,  # share of the mask on the object
        "keyframe_recall_mean": float(recall.mean()) if recall.size else None,  # share of the object covered
        "late_iou_mean": float(np.mean(late)) if late else None,  # last 5 ages of each segment
        "lost_in_segment": len(lost),
        "lost_share": len(lost) / len(trs),
        "lost_age_median": float(np.median([t.end[0] for t in lost])) if lost else None,  # type: ignore[index]
        "lost_reasons": reasons,
        "lost_frame_share": lost_frames / vis_frames if vis_frames else None,  # of GT-visible frames after the keyframe
        "ghost_frames": ghost,
        "by_age": by_age,
    }


# ---------------------------------------------------------------------- counterfactual scripts
def _gt_motion(gt: GtVideo, tid: int, f_from: int, f_to: int) -> np.ndarray | None:
    a, b = gt.box(f_from, tid), gt.box(f_to, tid)
    return None if a is None or b is None else box_centre(b) - box_centre(a)


def ladder_scripts(rec: RecordingSegmenter, gt: GtVideo) -> dict[str, dict[tuple[int, int], dict[int, CropMask]]]:
    """Per-frame masks of the mixed rungs (see the module doc); ``ours`` replays the recording itself."""
    rungs: dict[str, dict[tuple[int, int], dict[int, CropMask]]] = {k: {} for k in LADDER[1:]}
    for seg in rec.segments:
        _ladder_segment(seg, gt, rungs)
    return rungs


def _ladder_segment(seg: SegmentRecord, gt: GtVideo,
                    rungs: dict[str, dict[tuple[int, int], dict[int, CropMask]]]) -> None:
    match = match_prompts(seg.prompts, gt.masks[seg.start], gt.category)
    key = seg.outputs.get(seg.start, {})
    alive_once: set[int] = set()  # locals ours has had a mask for in this segment
    for f in sorted(seg.outputs):
        ours = seg.outputs[f]
        out = {name: {} for name in rungs}
        for lo, m in ours.items():
            out["ours"][lo] = m
            if lo not in match:  # prompts that match no GT object: ours' masks in every rung
                for name in LADDER[1:-1]:
                    out[name][lo] = m
        for lo, tid in match.items():
            g = gt.masks[f].get(tid)
            if g is not None:
                out["gt_masks"][lo] = g
            d = _gt_motion(gt, tid, seg.start, f) if g is not None else None
            if d is not None:
                out["rigid_gt"][lo] = shifted(gt.masks[seg.start][tid], *d)
                if lo in key and key[lo].area:
                    out["keyframe"][lo] = shifted(key[lo], *d)
            m = ours.get(lo)
            if m is not None and m.area:
                out["no_loss"][lo] = m
                alive_once.add(lo)
            elif lo in alive_once and lo in out["keyframe"]:  # dropped: continue at keyframe quality
                out["no_loss"][lo] = out["keyframe"][lo]
        for name, script in rungs.items():
            # by (segment start, frame): a segment also runs on the next keyframe (the released hand-over)
            script[(seg.start, f)] = {lo: m for lo, m in out[name].items() if m.area}


# ---------------------------------------------------------------------- metrics
def metrics_of(gt_doc: dict, results: list[dict], small_px: int = SMALL_PX) -> dict:
    """Overall HOTA family (+ IDF1, Mask J) and the same per size class (small / large)."""
    full = evaluate(gt_doc, results)["overall"]
    split = evaluate(*_size_relabel(gt_doc, results, small_px))["per_category"]

    def pick(d: dict) -> dict:
        return {k: (None if d.get(k) is None else round(float(d[k]), 3)) for k in METRICS}

    return {"all": pick(full), **{c: pick(split[c]) | {"gt_tracks": split[c]["gt_tracks"]}
                                  for c in ("small", "large") if c in split and split[c]["gt_tracks"] > 0}}


def _size_relabel(gt_doc: dict, results: list[dict], small_px: int) -> tuple[dict, list[dict]]:
    data = parse_results(results, parse_gt(gt_doc))
    vid = next(iter(data.videos))
    gts, preds = data.gt[vid], data.preds[vid]
    vs = video_similarity(gts, preds, data.videos[vid].length)

    def median_area(segs: list) -> float:
        areas = [int(mask_utils.area(s)) for s in segs if s is not None]
        return float(np.median(areas)) if areas else 0.0

    gt_cls = [1 if median_area(t.segs) < small_px else 2 for t in gts]
    pr_cls = {}
    for j, p in enumerate(preds):
        col = vs.iou_sum[:, j] if len(gts) else np.zeros(0)
        best = int(np.argmax(col)) if col.size and col.max() > 0 else -1
        pr_cls[p.key] = gt_cls[best] if best >= 0 else (1 if median_area(p.segs) < small_px else 2)
    doc = copy.copy(gt_doc)
    doc["categories"] = [{"id": 1, "name": "small"}, {"id": 2, "name": "large"}]
    anns = sorted(gt_doc["annotations"], key=lambda a: a["id"])
    by_id = {t.key: c for t, c in zip(gts, gt_cls, strict=True)}
    doc["annotations"] = [dict(a, category_id=by_id.get(a["id"], 2)) for a in anns]
    res = [dict(r, category_id=pr_cls[i]) for i, r in enumerate(results)]
    return doc, res


def ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else round(a / b, 4)


def measure(bag: str | Path, gt_path: str | Path, params: Mapping[str, Any] | None = None,
            horizon: int | None = None, segmenter: SegmenterFactory = configured_segmenter) -> dict:
    """Everything for one bag (see the module doc); ``results`` holds ours' YouTube-VIS results and
    ``traces`` the per-prompt traces (for pooling over bags with :func:`summarise`)."""
    t0 = time.perf_counter()
    gt = load_gt(gt_path)
    gt_doc = json.loads(Path(gt_path).read_text(encoding="utf-8"))
    ours = run_ours(bag, params, segmenter)
    rec, ours_json = ours.rec, ours.results
    horizon = horizon or int(resolve(ours.params).engine.keyframe_interval)
    trs, counts = traces(rec, gt)
    ideal_json = run_scripted(ours, OracleSegmenter(gt), gt.size)
    scripts = ladder_scripts(rec, gt)
    rung_json = {name: run_scripted(ours, ScriptedSegmenter(s), gt.size) for name, s in scripts.items()}
    metrics = {"ideal": metrics_of(gt_doc, ideal_json)}
    for name in LADDER[1:-1]:
        metrics[name] = metrics_of(gt_doc, rung_json[name])
    metrics["ours"] = metrics_of(gt_doc, ours_json)
    ratios = {cls: {k: ratio(metrics["ours"].get(cls, {}).get(k), metrics["ideal"].get(cls, {}).get(k))
                    for k in ("HOTA", "DetA", "AssA", "LocA")} for cls in ("all", "small", "large")}
    return {
        "bag": str(bag), "frames": ours.frames_in, "size": list(gt.size), "gt_tracks": len(gt.category),
        "prompts": counts,
        "segments": {"all": summarise(trs, horizon), "small": summarise([t for t in trs if t.small], horizon),
                     "large": summarise([t for t in trs if not t.small], horizon)},
        "metrics": metrics, "ratio_ours_ideal": ratios,
        "scripted_replays_ours": rung_json["ours"] == ours_json,  # the scripted harness reproduces ours exactly
        "horizon": horizon, "ours_seconds": round(ours.seconds, 2), "seconds": round(time.perf_counter() - t0, 2),
        "results": ours_json, "traces": trs,
    }
