"""Association baselines with LIA's ``assign`` / ``end_segment`` API (they plug into the engine's LIA slot).

- ``iou_first``: the rule of Grounded-SAM-2's continuous-id demo: a new object inherits the id of the
  first object of the previous segment (ascending id) whose last mask overlaps it with IoU > 0.8; here
  on boxes, since LIA sees boxes. One-to-one (an id is not handed to two objects of one frame).
- ``greedy_iou``: a plain greedy box-IoU tracker (ByteTrack-style matching, IoU >= 0.2, i.e. its
  1 - IoU cost <= 0.8) against the previous segment's objects only: no lost bank, no expiry logic.

Both reuse LIA's bank bookkeeping (fresh ids, hand-over, refresh, segment end) and only replace the
matching step; only tracks observed in the previous segment (the active set) are candidates.
``w/o LIA`` is ``LIAConfig(enabled=False)``.
"""

from __future__ import annotations

import numpy as np

from aerotrack_ros.core.boxes import box_iou_matrix
from aerotrack_ros.core.lia import LIA, LIAConfig


class _PrevSegmentMatcher(LIA):
    def _candidates(self, unassigned: list[int], b: np.ndarray, blocked: set[int]
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = np.flatnonzero(~self._lost)
        if blocked:
            rows = rows[~np.isin(self._gid[rows], np.fromiter(blocked, dtype=np.int64))]
        b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
        iou = box_iou_matrix(b, self._reference()[rows]) if rows.size else np.zeros((len(b), 0))
        return rows, np.asarray(unassigned, dtype=np.int64), iou


class FirstIoUMatcher(_PrevSegmentMatcher):
    """Grounded-SAM-2 continuous-id rule: first previous object (by id) with IoU > ``threshold``."""

    threshold = 0.8

    def _match(self, unassigned: list[int], b: np.ndarray, blocked: set[int]) -> list[tuple[int, int]]:
        rows, locs, iou = self._candidates(unassigned, b, blocked)
        order = np.argsort(self._gid[rows], kind="stable")
        used: set[int] = set()
        pairs: list[tuple[int, int]] = []
        for i in np.argsort(locs, kind="stable"):
            for j in order:
                g = int(self._gid[rows[j]])
                if iou[i, j] > self.threshold and g not in used:
                    used.add(g)
                    pairs.append((int(locs[i]), g))
                    break
        return pairs


class GreedyIoUMatcher(_PrevSegmentMatcher):
    """Greedy one-to-one matching by descending box IoU, IoU >= ``threshold``."""

    threshold = 0.2

    def _match(self, unassigned: list[int], b: np.ndarray, blocked: set[int]) -> list[tuple[int, int]]:
        rows, locs, iou = self._candidates(unassigned, b, blocked)
        li, tj = np.nonzero(iou >= self.threshold)
        gids = self._gid[rows[tj]]
        order = np.lexsort((gids, locs[li], -iou[li, tj]))
        used_l: set[int] = set()
        used_g: set[int] = set()
        pairs: list[tuple[int, int]] = []
        for k in order:
            lo, g = int(locs[li[k]]), int(gids[k])
            if lo not in used_l and g not in used_g:
                used_l.add(lo)
                used_g.add(g)
                pairs.append((lo, g))
        return pairs


def make_associator(config: LIAConfig | None = None, image_size: tuple[int, int] = (0, 0)) -> LIA:
    """The associator named by ``config.method``: the paper's LIA or one of the baselines."""
    config = config or LIAConfig()
    cls = {"lia": LIA, "iou_first": FirstIoUMatcher, "greedy_iou": GreedyIoUMatcher}[config.method]
    return cls(config, image_size)
