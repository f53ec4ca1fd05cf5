"""Mask-quality harness: the replay's pipeline with the real Segmenter, the ideal one, and mixes of both.

``measure(bag, gt)`` runs, on one bag with exact GT (``aerotrack-generate-bag``, bundled or UAVDT):

- **ours**: the replay's pipeline (its default parameters, the query recorded in the bag, the inline
  Recognizer runner) with the configured Segmenter wrapped by a :class:`RecordingSegmenter`, so every
  prompt, mask and end reason is kept. The YouTube-VIS results are those ``aerotrack-replay`` writes.
- **ideal**: the same Recognizer prompts and LIA with :class:`OracleSegmenter` (exact GT masks for
  the prompts that match a GT object, nothing for false-positive prompts).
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
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pycocotools import mask as mask_utils

from ..bag import detections_from_msg, open_bag, stamp_to_ns
from ..core.protocols import Segmenter
from ..core.recognizer import parse_query
from ..core.types import CropMask, Detection
from ..eval import evaluate, parse_gt, parse_results
from ..eval.similarity import video_similarity
from ..frames import FrameProcessor, InputFrame
from ..params import Settings, resolve, resolve_topic
from ..pipeline import build_pipeline, make_backend
from ..results import YtvisResults
from .oracle import (
    GtVideo,
    OracleSegmenter,
    RecordingSegmenter,
    ScriptedSegmenter,
    SegmentRecord,
    box_centre,
    crop_iou,
    load_gt,
    match_prompts,
    shifted,
)

log = logging.getLogger(__name__)
SMALL_PX = 300
METRICS = ("HOTA", "DetA", "AssA", "LocA", "DetRe", "DetPr", "IDF1", "MaskJ")
LOOKAHEAD = 8  # as aerotrack-replay: detections are recorded just after their image
LADDER = ("ideal", "gt_masks", "rigid_gt", "keyframe", "no_loss", "ours")  # one error source added per rung


@dataclass
class BagInput:
    """What every run needs from the bag besides the images: query, stamps, detections by stamp."""

    query: str
    stamps: list[int]
    frame_ids: list[str]
    detections: dict[int, list[Detection]]
    image_topic: str
    det_topic: str
    query_topic: str
    query_given: bool = False  # the query came from params: recorded query messages are not applied


def read_bag_input(bag: str | Path, params: Mapping[str, Any] | None = None) -> BagInput:
    """Topics resolved as aerotrack-replay resolves them; the query given in ``params`` or recorded."""
    settings = resolve(dict(params or {}))
    reader = open_bag(bag)
    topics = reader.list_topics()
    image_topic = resolve_topic(settings.node["image_topic"])
    if image_topic not in topics and image_topic + "/compressed" in topics:
        image_topic += "/compressed"
    det_topic = resolve_topic(str(settings.recognizer_params.get("detections_topic", "/detections")))
    query_topic = resolve_topic(settings.node["query_topic"])
    for t in (image_topic, det_topic):
        if t not in topics:
            raise ValueError(f"{bag}: no topic {t!r} (topics: {', '.join(topics)})")
    query = settings.engine.query
    stamps, frame_ids, dets = [], [], {}
    for m in reader.messages([t for t in (image_topic, det_topic, query_topic) if t in topics]):
        if m.topic == query_topic:
            query = query or str(m.msg.data)
        elif m.topic == det_topic:
            stamp, d = detections_from_msg(m.msg)
            dets[stamp] = d
        else:
            stamps.append(stamp_to_ns(m.msg.header.stamp))
            frame_ids.append(str(m.msg.header.frame_id))
    if not query.strip(" ,"):
        raise ValueError(f"{bag}: no query recorded; pass params={{'query': ...}}")
    return BagInput(query, stamps, frame_ids, dets, image_topic, det_topic, query_topic,
                    bool(settings.engine.query.strip(" ,")))


def replay_params(inp: BagInput, params: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """aerotrack-replay's parameters for this bag: the given ones, the recorded query, no detection wait."""
    out = dict(params or {})
    out.setdefault("query", inp.query)
    if out.get("recognizer.backend", "detections") == "detections":
        out["recognizer.wait_s"] = 0.0
    return out


# ---------------------------------------------------------------------- runs
SegmenterFactory = Callable[[Settings], Segmenter]


def configured_segmenter(settings: Settings) -> Segmenter:
    return make_backend("segmenter", settings.segmenter_backend, settings.segmenter_params)


class _ResultsSink:
    """A FrameProcessor sink that keeps only the YouTube-VIS results (no bag, no label image, no overlay)."""

    def __init__(self, results: YtvisResults) -> None:
        self.results = results

    def wants(self, key: str) -> bool:
        return False

    def emit(self, key: str, data: bytes, frame: InputFrame, stamp_ns: int) -> None:
        pass

    def frame_done(self, frame: InputFrame, out: Any) -> None:
        self.results.add(frame.index, out.result if out else None, out.rles if out else None)


def run_ours(bag: str | Path, inp: BagInput, params: Mapping[str, Any],
             segmenter: SegmenterFactory = configured_segmenter) -> tuple[RecordingSegmenter, list[dict], float]:
    """aerotrack-replay's frame path (FrameProcessor, detections read LOOKAHEAD images ahead, recorded
    query messages staged) with the Segmenter (default: the configured one) recorded; returns (recorder,
    YouTube-VIS results, seconds)."""
    settings = resolve(dict(params))
    rec = RecordingSegmenter(segmenter(settings))
    pipe = build_pipeline(settings, threaded=False, segmenter=rec)
    results = YtvisResults(pipe.engine.phrases)
    proc = FrameProcessor(pipe, _ResultsSink(results))
    pending: deque[InputFrame] = deque()
    index = 0
    t0 = time.perf_counter()

    def process(frame: InputFrame) -> None:
        rec.frame = frame.index
        proc.process(frame)

    try:
        decode = {inp.det_topic, inp.query_topic}
        topics = [t for t in (inp.image_topic, inp.det_topic, inp.query_topic) if t in open_bag(bag).list_topics()]
        for m in open_bag(bag).messages(topics, decode=decode):
            if m.topic == inp.det_topic:
                stamp, d = detections_from_msg(m.msg)
                pipe.recognizer.add(stamp, d)  # type: ignore[attr-defined]
            elif m.topic == inp.query_topic:
                if inp.query_given:
                    continue
                proc.stage(query=str(m.msg.data))
                results.add_phrases(parse_query(str(m.msg.data)))
            else:
                pending.append(InputFrame(m.data, m.msgtype, log_time_ns=m.log_time_ns, index=index))
                index += 1
                while len(pending) > LOOKAHEAD:
                    process(pending.popleft())
        while pending:
            process(pending.popleft())
        proc.finish()
    finally:
        rec.close()
    return rec, results.to_json(), time.perf_counter() - t0


def run_scripted(inp: BagInput, params: Mapping[str, Any], segmenter: Any, size: tuple[int, int]) -> list[dict]:
    """Same prompts and LIA with ``segmenter`` (frame-indexed, needs no pixels: a blank image is pushed)."""
    settings = resolve(dict(params))
    if settings.lia.camera_motion:
        raise ValueError("lia.camera_motion needs the images; the scripted runs push blank frames")
    pipe = build_pipeline(settings, threaded=False, segmenter=segmenter)
    engine, recognizer = pipe.engine, pipe.recognizer
    results = YtvisResults(engine.phrases)
    blank = np.zeros((*size, 3), np.uint8)
    for k, (stamp, fid) in enumerate(zip(inp.stamps, inp.frame_ids, strict=True)):
        if stamp in inp.detections:
            recognizer.add(stamp, inp.detections[stamp])  # type: ignore[attr-defined]
        segmenter.frame = k
        results.add(k, engine.push(blank, stamp, fid))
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
                inter = crop_iou(m0, g0) * (m0.area + g0.area) / (1 + crop_iou(m0, g0))
                tr.key_precision, tr.key_recall = inter / m0.area, inter / g0.area
            for f in frames:
                g = gt.masks[f].get(tid)
                m = seg.outputs[f].get(lo)
                tr.gt_visible.append(g is not None)
                tr.alive.append(m is not None and m.area > 0)
                tr.iou.append(crop_iou(m, g) if (g is not None and m is not None) else float("nan"))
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
    inp = read_bag_input(bag, params)
    p = replay_params(inp, params)
    gt = load_gt(gt_path)
    gt_doc = json.loads(Path(gt_path).read_text(encoding="utf-8"))
    rec, ours_json, ours_s = run_ours(bag, inp, p, segmenter)
    horizon = horizon or int(resolve(p).engine.keyframe_interval)
    trs, counts = traces(rec, gt)
    ideal_json = run_scripted(inp, p, OracleSegmenter(gt), gt.size)
    scripts = ladder_scripts(rec, gt)
    rung_json = {name: run_scripted(inp, p, ScriptedSegmenter(s), gt.size) for name, s in scripts.items()}
    metrics = {"ideal": metrics_of(gt_doc, ideal_json)}
    for name in LADDER[1:-1]:
        metrics[name] = metrics_of(gt_doc, rung_json[name])
    metrics["ours"] = metrics_of(gt_doc, ours_json)
    ratios = {cls: {k: ratio(metrics["ours"].get(cls, {}).get(k), metrics["ideal"].get(cls, {}).get(k))
                    for k in ("HOTA", "DetA", "AssA", "LocA")} for cls in ("all", "small", "large")}
    return {
        "bag": str(bag), "frames": len(inp.stamps), "size": list(gt.size), "gt_tracks": len(gt.category),
        "prompts": counts,
        "segments": {"all": summarise(trs, horizon), "small": summarise([t for t in trs if t.small], horizon),
                     "large": summarise([t for t in trs if not t.small], horizon)},
        "metrics": metrics, "ratio_ours_ideal": ratios,
        "scripted_replays_ours": rung_json["ours"] == ours_json,  # the scripted harness reproduces ours exactly
        "horizon": horizon, "ours_seconds": round(ours_s, 2), "seconds": round(time.perf_counter() - t0, 2),
        "results": ours_json, "traces": trs,
    }
