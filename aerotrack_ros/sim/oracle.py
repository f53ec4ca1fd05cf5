"""Segmenters for measuring mask quality against exact ground truth (benchmarks/bench_quality.py).

- :class:`OracleSegmenter`: the ideal Segmenter. Each box prompt is matched to the GT object it was
  made from, and the segmenter returns that object's exact GT mask in every frame of the segment where
  it is visible (it re-finds it after an occlusion, as an ideal video segmenter would). A prompt that
  matches no GT object (a false positive) gets no mask (``fp="none"``: the GT has nothing there), or
  keeps its prompt box as a static mask for the segment (``fp="box"``).
- :class:`ScriptedSegmenter`: replays precomputed masks per frame (the counterfactual mixes).
- :class:`RecordingSegmenter`: wraps a real Segmenter unchanged and records its prompts and outputs.

The engine's Segmenter protocol does not pass frame indices, so the harness sets ``frame`` (the index
of the frame it is about to push) before every ``engine.push``; with inline Recognizer calls each
``start``/``track`` call then belongs to that frame.
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import rle
from ..bag.names import stem_of_gt
from ..core.boxes import box_iou_matrix
from ..core.protocols import Segmenter
from ..core.types import CropMask, Detection, as_crop_mask, crop_iou

log = logging.getLogger(__name__)
MATCH_IOU = 0.5  # a prompt belongs to the GT object whose visible box it overlaps by at least this ...
MATCH_IOU_SAME_LABEL = 0.2  # ... or by this much when its label is the object's category


@dataclass
class GtVideo:
    """Exact GT of one clip: per frame {track id: visible mask}, each track's category name."""

    size: tuple[int, int]  # H, W
    masks: list[dict[int, CropMask]]
    category: dict[int, str]
    name: str = ""

    @property
    def length(self) -> int:
        return len(self.masks)

    def box(self, frame: int, tid: int) -> tuple[float, float, float, float] | None:
        m = self.masks[frame].get(tid)
        return None if m is None else m.box


def load_gt(path: str | Path) -> GtVideo:
    """Read a YouTube-VIS GT JSON of one video (as ``aerotrack-generate-bag`` writes beside a bag)."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        video = doc["videos"][0]
        cats = {int(c["id"]): str(c["name"]) for c in doc["categories"]}
        h, w, n = int(video["height"]), int(video["width"]), int(video["length"])
        masks: list[dict[int, CropMask]] = [{} for _ in range(n)]
        category: dict[int, str] = {}
        for a in doc["annotations"]:
            tid = int(a["id"])
            category[tid] = cats[int(a["category_id"])]
            boxes = a.get("bboxes") or [None] * n
            for k, seg in enumerate(a["segmentations"]):
                if seg is None:
                    continue
                full = rle.decode(seg)
                bb = boxes[k]
                if bb is not None:  # crop by the stored box (no full-frame scan); from_crop tightens
                    x, y, bw, bh = (int(v) for v in bb)
                    m = CropMask.from_crop(full[y:y + bh, x:x + bw], x, y, (h, w))
                else:
                    m = CropMask.from_full(full)
                if m.area:
                    masks[k][tid] = m
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        raise ValueError(f"GT {path}: cannot read ({type(exc).__name__}: {exc})") from None
    return GtVideo((h, w), masks, category, stem_of_gt(path))


def crop_mask_iou(a: CropMask | None, b: CropMask | None) -> float:
    """IoU of two crop masks of the same image (0 when either is missing or empty)."""
    if a is None or b is None or not a.area or not b.area:
        return 0.0
    return crop_iou(a.crop, a.x0, a.y0, a.area, b.crop, b.x0, b.y0, b.area)


def shifted(m: CropMask, dx: float, dy: float) -> CropMask:
    """``m`` moved by (dx, dy) rounded to whole pixels, clipped to the image."""
    return CropMask.from_crop(m.crop, m.x0 + round(dx), m.y0 + round(dy), m.image_size)


def box_centre(b: tuple[float, float, float, float]) -> np.ndarray:
    return np.array([(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0])


def match_prompts(prompts: Sequence[Detection], gt: dict[int, CropMask], category: dict[int, str] | None = None,
                  min_iou: float = MATCH_IOU, min_iou_same_label: float = MATCH_IOU_SAME_LABEL) -> dict[int, int]:
    """{local id (prompt index + 1): GT track id}, greedy one-to-one on box IoU (prompt box vs the GT
    object's visible box): a pair needs IoU >= ``min_iou``, or >= ``min_iou_same_label`` where the
    prompt's label is the GT category (a 1 px jitter on a 3 x 5 px person leaves IoU ~0.3). Pairs
    with the right label go first, then by IoU."""
    if not prompts or not gt:
        return {}
    tids = sorted(gt)
    pb = np.array([p.box for p in prompts], np.float64)
    gb = np.array([gt[t].box for t in tids], np.float64)
    iou = box_iou_matrix(pb, gb)
    same = np.array([[category is not None and category.get(t, "").lower() == p.label.lower() for t in tids]
                     for p in prompts])
    ok = (iou >= min_iou) | (same & (iou >= min_iou_same_label))
    order = np.lexsort((-iou.ravel(), ~same.ravel()))  # label match first, then IoU, both descending
    out: dict[int, int] = {}
    used: set[int] = set()
    for flat in order:
        i, j = divmod(int(flat), len(tids))
        if not ok[i, j] or i + 1 in out or j in used:
            continue
        out[i + 1] = tids[j]
        used.add(j)
    return out


def box_mask(box: tuple[float, float, float, float], size: tuple[int, int]) -> CropMask:
    h, w = size
    x0, y0 = max(0, math.floor(box[0])), max(0, math.floor(box[1]))
    x1, y1 = min(w, math.ceil(box[2])), min(h, math.ceil(box[3]))
    if x1 <= x0 or y1 <= y0:
        return CropMask.empty(size)
    return CropMask(x0, y0, np.ones((y1 - y0, x1 - x0), bool), (h, w), (y1 - y0) * (x1 - x0))


class OracleSegmenter:
    """The ideal Segmenter: exact GT masks for the prompts that match a GT object (see the module doc)."""

    def __init__(self, gt: GtVideo, fp: str = "none") -> None:
        if fp not in ("none", "box"):
            raise ValueError(f"fp must be 'none' or 'box', got {fp!r}")
        self.gt = gt
        self.fp = fp
        self.frame = 0
        self._match: dict[int, int] = {}
        self._static: dict[int, CropMask] = {}

    @property
    def state_frames(self) -> int:
        return int(bool(self._match or self._static))

    def reset(self) -> None:
        self._match, self._static = {}, {}

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, CropMask]:
        self.reset()
        self._match = match_prompts(prompts, self.gt.masks[self.frame], self.gt.category)
        for j, p in enumerate(prompts):
            if self.fp == "box" and j + 1 not in self._match:
                m = box_mask(p.box, self.gt.size)
                if m.area:
                    self._static[j + 1] = m
        return self._out()

    def track(self, image: np.ndarray) -> dict[int, CropMask]:
        return self._out()

    def _out(self) -> dict[int, CropMask]:
        now = self.gt.masks[self.frame] if self.frame < self.gt.length else {}
        out = dict(self._static)
        for lo, tid in self._match.items():
            if tid in now:
                out[lo] = now[tid]
        return out


class ScriptedSegmenter:
    """Returns ``script[(segment start, frame)]`` (local id → mask) for whatever frame the harness says it
    is; the segment is the one ``start`` opened last (a segment also runs on the next keyframe)."""

    def __init__(self, script: dict[tuple[int, int], dict[int, CropMask]]) -> None:
        self.script = script
        self.frame = 0
        self.segment_start = 0

    @property
    def state_frames(self) -> int:
        return 0

    def reset(self) -> None:
        pass

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, CropMask]:
        self.segment_start = self.frame
        return dict(self.script.get((self.frame, self.frame), {}))

    def track(self, image: np.ndarray) -> dict[int, CropMask]:
        return dict(self.script.get((self.segment_start, self.frame), {}))


@dataclass
class SegmentRecord:
    """One segment as the wrapped Segmenter saw it: first frame, prompts, per frame its outputs."""

    start: int
    prompts: list[Detection]
    outputs: dict[int, dict[int, CropMask]] = field(default_factory=dict)  # frame → local id → mask
    ended: dict[int, tuple[int, str]] = field(default_factory=dict)  # local id → (frame, reason) it ended


# FlowSegmenter's debug messages when an object ends (reason classes for the loss analysis)
_END_REASONS = (("leaves the image", "left image"), ("vanished", "vanished"), ("area", "area change"),
                ("colour drift", "colour drift"))
_LOCAL = re.compile(r"local id (\d+)")


class RecordingSegmenter:
    """Wraps a Segmenter without changing what it returns; records prompts, outputs and end reasons."""

    def __init__(self, inner: Segmenter) -> None:
        self.inner = inner
        self.frame = 0
        self.segments: list[SegmentRecord] = []
        self._size: tuple[int, int] | None = None
        self._reasons = _ReasonLog()
        # the segmenter says why an object ends at DEBUG level: listen there, without passing it upwards
        self._logger = logging.getLogger(type(inner).__module__)
        self._saved = (self._logger.level, self._logger.propagate)
        self._logger.addHandler(self._reasons)
        self._logger.setLevel(logging.DEBUG)
        self._logger.propagate = False

    def close(self) -> None:
        """Detach from the segmenter's logger (restores its level and propagation)."""
        self._logger.removeHandler(self._reasons)
        self._logger.setLevel(self._saved[0])
        self._logger.propagate = self._saved[1]

    @property
    def state_frames(self) -> int:
        return self.inner.state_frames

    def reset(self) -> None:
        self.inner.reset()

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict:
        self._size = (int(image.shape[0]), int(image.shape[1]))
        self.segments.append(SegmentRecord(self.frame, list(prompts)))
        return self._record(self.inner.start(image, prompts))

    def track(self, image: np.ndarray) -> dict:
        return self._record(self.inner.track(image))

    def _record(self, out: dict) -> dict:
        seg = self.segments[-1]
        assert self._size is not None
        seg.outputs[self.frame] = {int(lo): as_crop_mask(m, self._size) for lo, m in out.items()}
        for lo, reason in self._reasons.drain():
            seg.ended.setdefault(lo, (self.frame, reason))
        return out


class _ReasonLog(logging.Handler):
    """Collects (local id, reason) from the wrapped segmenter's debug log."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.items: list[tuple[int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        found = _LOCAL.search(msg)
        if found is None or "skipping" in msg or "using" in msg or "mask-NMS" in msg:
            return
        reason = next((name for key, name in _END_REASONS if key in msg), None)
        if reason is not None:
            self.items.append((int(found.group(1)), reason))

    def drain(self) -> list[tuple[int, str]]:
        out, self.items = self.items, []
        return out
