"""Open-Vocabulary Recognizer (paper Fig. 1a, Eq. 1): query parsing and prompt post-processing.

Candidates from any detector go through: confidence filter (score strictly above the threshold) → spatial de-duplication (box NMS)
→ keep the top ``max_detections`` by score → the first ``budget`` (target budget N).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from aerotrack_ros.core.boxes import box_iou_matrix, clip_to_image, valid_rows
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import Detection

log = logging.getLogger(__name__)

MAX_QUERY_CHARS = 1000
MAX_PHRASES = 64
MAX_COUNT = 2**31 - 1  # the largest ROS integer range bound of a count


@dataclass
class RecognizerConfig:
    """``recognizer.*`` parameters shared by every backend (defaults: the paper's ``car`` row).
    Rules: ``core/fields.py``, shared with the parameter table."""

    score_threshold: float = spec(0.25, lo=0.0, hi=1.0)
    nms_iou: float = spec(0.25, lo=0.0, hi=1.0)
    max_detections: int = spec(80, lo=1, hi=MAX_COUNT)
    budget: int = spec(60, lo=1, hi=MAX_COUNT)

    def __post_init__(self) -> None:
        check_fields(self, "recognizer.")


# The paper's per-category presets (N, max detections, each back-end's thresholds) live with the back-ends:
# aerotrack_ros/backends/presets.py (``recognizer.preset``).


def parse_query(query: str) -> list[str]:
    """Split a comma-separated query into phrases (trimmed, duplicates removed case-insensitively).

    Raises ``ValueError`` for an empty or over-long query.
    """
    if not isinstance(query, str):
        raise TypeError(f"query must be a string, got {type(query).__name__}")
    if len(query) > MAX_QUERY_CHARS:
        raise ValueError(f"query is {len(query)} characters long; at most {MAX_QUERY_CHARS} are accepted")
    phrases: list[str] = []
    seen: set[str] = set()
    for part in query.split(","):
        p = " ".join(part.split())
        if p and p.lower() not in seen:
            seen.add(p.lower())
            phrases.append(p)
    if not phrases:
        raise ValueError(f"query {query!r} holds no phrase; give comma-separated phrases such as 'car, person'")
    if len(phrases) > MAX_PHRASES:
        raise ValueError(f"query has {len(phrases)} phrases; at most {MAX_PHRASES} are accepted")
    return phrases


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float, max_keep: int | None = None) -> np.ndarray:
    """Greedy box NMS; returns kept indices by descending score (stable for ties), at most ``max_keep``.

    In score order, each kept box suppresses the remaining boxes it overlaps by more than
    ``iou_threshold``; the IoU row of a kept box is computed only against the boxes still in play, and
    the loop stops after ``max_keep`` keeps. So memory is O(n) (no n × n matrix: 20,000 candidates cost
    a few MB, not 3 GB) and the result is the first ``max_keep`` of the full NMS, exactly.
    Hand-written in numpy because the core must not depend on torch/torchvision or OpenCV.
    """
    order = np.argsort(-scores, kind="stable")
    limit = len(order) if max_keep is None else max(0, int(max_keep))
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    alive = order
    keep: list[int] = []
    while alive.size and len(keep) < limit:
        i, alive = alive[0], alive[1:]
        keep.append(int(i))
        if alive.size and len(keep) < limit:
            alive = alive[~(box_iou_matrix(boxes[i], boxes[alive])[0] > iou_threshold)]
    return np.asarray(keep, dtype=np.int64)


def postprocess(
    candidates: Sequence[Detection],
    config: RecognizerConfig,
    image_size: tuple[int, int] | None = None,
) -> tuple[list[Detection], int]:
    """The paper's prompt post-processing; returns (prompts by descending score, rejected box count).

    Candidates with invalid boxes (NaN/inf, inverted, zero-area, entirely outside the image) are
    dropped and counted; partly-outside boxes are clipped. NMS is class-agnostic (spatial de-duplication).
    """
    if not candidates:
        return [], 0
    boxes = np.array([d.box for d in candidates], dtype=np.float64).reshape(-1, 4)
    scores = np.array([d.score for d in candidates], dtype=np.float64)
    if image_size is not None:
        boxes = clip_to_image(boxes, image_size)
    ok = valid_rows(boxes) & np.isfinite(scores)
    rejected = int(np.count_nonzero(~ok))
    if rejected:
        log.debug("dropped %d candidate(s) with invalid boxes", rejected)
    # strictly above, as the released back-ends: Grounding DINO ``logits.max > box_threshold``, YOLO-World
    # ``scores > score_thr`` (docs/paper_fidelity.md)
    idx = np.flatnonzero(ok & (scores > config.score_threshold))
    if idx.size == 0:
        return [], rejected
    # NMS, then the top max_detections, then the budget (as the released code); only that many are kept
    order = idx[nms(boxes[idx], scores[idx], config.nms_iou, min(config.max_detections, config.budget))]
    return [Detection(tuple(map(float, boxes[i])), candidates[i].label, float(scores[i]))  # type: ignore[arg-type]
            for i in order], rejected
