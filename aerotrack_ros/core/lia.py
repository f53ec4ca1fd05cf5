"""Lifecycle-aware ID Association (paper §3.4, Algorithm 1), exactly as the released code.

Maps segment-local ids to video-level global ids with a lifecycle bank of active and lost tracks,
hard geometric gates, the 0.45·IoU + 0.30·centre + 0.25·area score, lost-track decay, a small
active ranking bonus, greedy one-to-one matching and expiry after ``t_lost`` missed segments.
Vectorised over (new local ids × bank tracks) with numpy. Its parameters and ValidBBox: core/lia_config.py.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from itertools import compress, repeat
from operator import is_, is_not

import numpy as np

from aerotrack_ros.core.boxes import Box, areas, as_boxes, valid_rows
from aerotrack_ros.core.lia_config import ASSOCIATORS, LIAConfig, valid_bbox
from aerotrack_ros.core.lia_score import pair_scores
from aerotrack_ros.core.motion import (
    MIN_HISTORY,
    MOVED_BOXES,
    CameraGate,
    KalmanBank,
    as_homography,
    warp_boxes,
)

__all__ = ["ASSOCIATORS", "LIA", "LIAConfig", "valid_bbox"]


class LIA:
    """The lifecycle bank and the per-frame association (docs/interfaces.md, "LIA as a Python plug-in")."""

    def __init__(self, config: LIAConfig | None = None, image_size: tuple[int, int] = (0, 0)) -> None:
        self.config = config or LIAConfig()
        h, w = image_size
        if h < 0 or w < 0:
            raise ValueError(f"image_size must be (H, W) >= 0, got {image_size!r}")
        self._pixels = h * w
        self._area_cap = self.config.max_mask_area_ratio * h * w if h and w else math.inf
        # The bank, one row per track: global id, last valid box, missed segments, lost flag.
        self._gid = np.empty(0, dtype=np.int64)
        self._box = np.empty((0, 4), dtype=np.float64)
        self._missed = np.empty(0, dtype=np.int64)
        self._lost = np.empty(0, dtype=bool)
        self._row: dict[int, int] = {}
        self._frames_seen: Counter[int] = Counter()
        self._next_gid = 1
        self._segment: int | None = None
        self._ended = True
        self._phi: dict[int, int] = {}  # local id → global id, current segment
        self._holder: dict[int, int] = {}  # global id → local id holding it, current segment
        self._observed: set[int] = set()
        self._frame_gids: set[int] = set()  # ids counted in frames_seen by the last assign()
        self.new_ids: set[int] = set()  # global ids issued by the last assign()
        cfg = self.config
        self._kf = KalmanBank(cfg.motion_process_noise, cfg.motion_measurement_noise) if cfg.motion_model else None
        # beyond the paper (camera motion / motion model): the paper's reference boxes (last observed, never
        # warped) are kept beside the moved ones; a moved box is used only when it is far from it (_motion_reference)
        self._paper: np.ndarray | None = np.empty((0, 4)) if cfg.camera_motion or cfg.motion_model else None
        self._camera = CameraGate(image_size) if cfg.camera_motion else None

    STRUCTURAL = ("enabled", "method", "camera_motion", "motion_model")

    def reconfigure(self, config: LIAConfig) -> None:
        """Swap thresholds between frames, keeping the bank; a structural change needs a new LIA."""
        changed = [f for f in self.STRUCTURAL if getattr(config, f) != getattr(self.config, f)]
        if changed:
            raise ValueError(f"lia.{changed[0]} cannot change on a running stream (restart it)")
        self.config = config
        self._area_cap = config.max_mask_area_ratio * self._pixels if self._pixels else math.inf
        if self._kf is not None:
            self._kf.set_noise(config.motion_process_noise, config.motion_measurement_noise)

    # -- read-only views -------------------------------------------------------------------------
    @property
    def active_ids(self) -> list[int]:
        return self._gid[~self._lost].tolist()

    @property
    def lost_ids(self) -> list[int]:
        return self._gid[self._lost].tolist()

    def track(self, gid: int) -> dict | None:
        """The bank entry of a global id (box, missed segments, state), or ``None``."""
        r = self._row.get(gid)
        if r is None:
            return None
        return {
            "box": tuple(float(v) for v in self._box[r]),
            "missed": int(self._missed[r]),
            "state": "lost" if self._lost[r] else "active",
        }

    def frames_seen(self, gid: int) -> int:
        return self._frames_seen.get(gid, 0)

    @property
    def segment_ids(self) -> set[int]:
        """Global ids matched or issued in the current segment (a copy)."""
        return set(self._holder)

    def bank(self) -> dict[int, tuple[Box, int, bool]]:
        """Every bank track: global id → (box, missed segments, lost), in bank order (a copy)."""
        return dict(zip(self._gid.tolist(), zip(map(tuple, self._box.tolist()), self._missed.tolist(),
                                                self._lost.tolist())))

    @property
    def next_id(self) -> int:
        """The global id the next new track gets (ids are never reused)."""
        return self._next_gid

    @next_id.setter
    def next_id(self, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, int) or value < self._next_gid:
            raise ValueError(f"next_id can only move forward (now {self._next_gid}), got {value!r}")
        self._next_gid = value

    # -- beyond the paper: camera motion and motion prediction ----------------------------------
    def apply_motion(self, transform: object) -> None:
        """Offer the previous → current frame camera motion (3x3 homography or 2x3 affine, or ``None``: no
        estimate this frame); call before this frame's ``assign``. With ``lia.camera_motion`` the bank (boxes
        and Kalman states) is warped only by consistent estimates, once their accumulated motion is
        significant (``motion.CameraGate``); without it (a direct call) every transform is applied."""
        if transform is None:
            if self._camera is not None:
                self._camera.offer(None)
            return
        h = as_homography(transform)
        if self._camera is not None:
            h = self._camera.offer(h)
            if h is None:
                return
        if self._gid.size:
            self._box = warp_boxes(h, self._box)
            if self._kf is not None:
                self._kf.warp(h)

    def _reference(self) -> np.ndarray:
        """Reference boxes of the bank: last boxes, or with the motion model their predicted centres."""
        if self._kf is None or not self._gid.size:
            return self._box
        half = 0.5 * (self._box[:, 2:] - self._box[:, :2])
        # only tracks with enough history are predicted; the others keep their (camera-moved) last box
        c = np.where(self._kf.seen[:, None] >= MIN_HISTORY, self._kf.x[:, :2], 0.5 * (self._box[:, :2] + self._box[:, 2:]))
        return np.concatenate([c - half, c + half], axis=1)

    def _gate_scale(self, rows: np.ndarray) -> np.ndarray | None:
        if self._kf is None:
            return None
        return 1.0 + self.config.gate_growth * np.where(self._lost[rows], self._missed[rows], 0)

    # -- Algorithm 1 -----------------------------------------------------------------------------
    def _split_valid(self, boxes: Mapping[int, Box | None]) -> tuple[list[int], np.ndarray, list[int]]:
        """(local ids with a valid box, their boxes (n, 4), local ids without); ``ValueError`` for bad input."""
        if not isinstance(boxes, Mapping):
            raise ValueError(f"boxes must map local id -> (x1, y1, x2, y2) or None, got {type(boxes).__name__}")
        keys = list(boxes)
        values = list(boxes.values())
        if not set(map(type, keys)) <= {int}:  # plain ints: one C-level pass; anything else is checked
            for local in keys:
                if isinstance(local, bool) or not isinstance(local, (int, np.integer)):
                    raise ValueError(f"local ids must be integers, got {local!r}")
            keys = [int(k) for k in keys]
        if None in values:  # C-level passes (map/compress), not per-item Python
            present = list(map(is_not, values, repeat(None)))
            none = list(compress(keys, map(is_, values, repeat(None))))
            given, rows = list(compress(keys, present)), list(compress(values, present))
        else:
            none, given, rows = [], keys, values
        raw = np.asarray(rows) if rows else np.empty((0, 4))
        if raw.dtype.kind not in "iuf" or raw.ndim != 2 or raw.shape[1] != 4:
            bad = next((b for b in rows if isinstance(b, (str, bytes)) or np.asarray(b).dtype.kind not in "iuf"
                        or np.shape(b) != (4,)), rows[0] if rows else None)
            raise ValueError(f"boxes must be 4 numbers (x1, y1, x2, y2) per local id, got {bad!r}")
        arr = as_boxes(raw)
        ok = valid_rows(arr) & (areas(arr) <= self._area_cap) if arr.size else np.zeros(0, bool)
        if ok.all():
            return given, arr, none
        flags = ok.tolist()
        return list(compress(given, flags)), arr[ok], none + [lo for lo, k in zip(given, flags) if not k]

    def _check_segment(self, segment: int) -> None:
        if isinstance(segment, bool) or not isinstance(segment, (int, np.integer)) or segment < 0:
            raise ValueError(f"segment must be an integer >= 0, got {segment!r}")
        if self._segment is not None and segment < self._segment:
            raise ValueError(f"segment {segment} is older than the current segment {self._segment}; "
                             "segments must not decrease")

    def _begin(self, segment: int) -> None:
        if self._segment is not None and segment != self._segment and not self._ended:
            self.end_segment(self._segment)
        self._segment = segment
        self._ended = False
        self._phi, self._holder, self._observed = {}, {}, set()

    def _new_gid(self) -> int:
        g = self._next_gid
        self._next_gid += 1
        self.new_ids.add(g)
        return g

    def assign(self, segment: int, boxes: Mapping[int, Box | None], same_frame: bool = False) -> dict[int, int]:
        """Associate one frame's local ids; returns local id → global id (-1 where no valid box).

        ``same_frame``: a second call on the frame of the previous call (the segment hand-over: the old
        segment's last frame is the new segment's first): the motion model does not predict again and
        ``frames_seen`` counts an id once per frame.

        ``ValueError`` (state untouched) for non-integer local ids, boxes that are not 4 numbers, or a
        segment older than the current one. A refresh frame (every valid local id already has its
        global id) costs a few whole-array operations, no work per local id beyond dict lookups.
        """
        self._check_segment(segment)
        locals_ok, arr, invalid = self._split_valid(boxes)
        if segment != self._segment or self._ended:
            self._begin(segment)
        self.new_ids = set()
        if self._kf is not None and not same_frame:
            self._kf.predict()
        out: dict[int, int] = dict.fromkeys(invalid, -1)
        phi = self._phi
        gids = list(map(phi.get, locals_ok))
        if None in gids:
            pick = [i for i, g in enumerate(gids) if g is None]
            unassigned = [locals_ok[i] for i in pick]
            if self.config.enabled:
                blocked = {g for g in gids if g is not None}
                for local, gid in self._match(unassigned, arr[pick], blocked):
                    old = self._holder.get(gid)
                    if old is not None:  # hand-over: the older local id of this segment lets go
                        del phi[old]
                    phi[local], self._holder[gid] = gid, local
                    self._lost[self._row[gid]] = False
            fresh = [(i, lo) for i, lo in zip(pick, unassigned) if lo not in phi]
            for _, local in fresh:
                gid = self._new_gid()
                phi[local], self._holder[gid] = gid, local
            if self.config.enabled and fresh:
                self._add_tracks([phi[lo] for _, lo in fresh], arr[[i for i, _ in fresh]])
            gids = list(map(phi.__getitem__, locals_ok))
        out.update(zip(locals_ok, gids))
        counted = self._frame_gids
        self._frame_gids = set(gids) | (counted if same_frame else set())
        self._frames_seen.update(gids if not same_frame else [g for g in gids if g not in counted])
        if not self._row:
            return out
        rows = list(map(self._row.get, gids))
        if None in rows:  # ids without a bank track (only with the bank disabled)
            keep = [i for i, r in enumerate(rows) if r is not None]
            rows, gids, arr = [rows[i] for i in keep], [gids[i] for i in keep], arr[keep]
        if rows:  # Observe: refresh the boxes inside the segment, no ageing
            idx = np.asarray(rows, dtype=np.int64)
            self._box[idx] = arr
            if self._paper is not None:
                self._paper[idx] = arr
            self._observed.update(gids)
            if self._kf is not None:
                if self.new_ids:
                    idx = idx[[g not in self.new_ids for g in gids]]
                if idx.size:
                    self._kf.update(idx, 0.5 * (self._box[idx, :2] + self._box[idx, 2:]))
        return out

    def _add_tracks(self, gids: list[int], boxes: np.ndarray) -> None:
        n = len(self._gid)
        self._row.update(zip(gids, range(n, n + len(gids))))
        self._gid = np.concatenate([self._gid, np.asarray(gids, dtype=np.int64)])
        self._box = np.concatenate([self._box, np.asarray(boxes, dtype=np.float64).reshape(-1, 4)])
        if self._paper is not None:
            self._paper = np.concatenate([self._paper, self._box[n:]])
        self._missed = np.concatenate([self._missed, np.zeros(len(gids), dtype=np.int64)])
        self._lost = np.concatenate([self._lost, np.zeros(len(gids), dtype=bool)])
        if self._kf is not None:
            nb = self._box[n:]
            self._kf.add(0.5 * (nb[:, :2] + nb[:, 2:]))

    def _match(self, unassigned: list[int], b: np.ndarray, blocked: set[int]) -> list[tuple[int, int]]:
        """Gated, scored, greedy one-to-one matching of new local ids (boxes ``b``, (n, 4)) against the bank."""
        cfg = self.config
        rows = np.flatnonzero(~(self._lost & (self._missed > cfg.t_lost)))
        if blocked:
            rows = rows[~np.isin(self._gid[rows], np.fromiter(blocked, dtype=np.int64))]
        if rows.size == 0:
            return []
        if self._paper is None:
            return self._greedy(unassigned, rows, *pair_scores(b, self._box[rows], cfg))
        ref, moved = self._motion_reference(rows)
        return self._greedy(unassigned, rows, *pair_scores(b, ref, cfg, np.where(moved, self._gate_scale(rows), 1.0)
                                                           if self._kf is not None else None))

    def _motion_reference(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Beyond the paper: the reference boxes of ``rows`` and which of them moved. A track's moved box
        (camera-warped, Kalman-predicted after ``MIN_HISTORY`` frames) replaces the paper's (its last observed
        box) only once it is ``MOVED_BOXES`` box sizes away from it; closer, the paper's box and gate stay, so
        a static camera, small motions and the segment hand-over are the paper's LIA. Measured: scoring both
        references, or falling back to the paper's box for moved tracks, lets a track that has left the view
        take a newcomer through its stale box (docs/paper_fidelity.md)."""
        paper, moved = self._paper[rows], self._reference()[rows]
        shift = 0.5 * np.hypot(moved[:, 0] + moved[:, 2] - paper[:, 0] - paper[:, 2],
                               moved[:, 1] + moved[:, 3] - paper[:, 1] - paper[:, 3])
        far = shift > MOVED_BOXES * np.sqrt(np.maximum(areas(paper), 1.0))
        return np.where(far[:, None], moved, paper), far

    def _greedy(self, unassigned: list[int], rows: np.ndarray, ui: np.ndarray, ti: np.ndarray,
                score: np.ndarray) -> list[tuple[int, int]]:
        """Lost decay, τ_life, active bonus and the released greedy one-to-one order over scored pairs."""
        if ui.size == 0:
            return []
        cfg = self.config
        lost = self._lost[rows[ti]]
        score = score - np.where(lost, cfg.lost_decay * np.maximum(1, self._missed[rows[ti]]), 0.0)
        keep = score >= cfg.tau_life
        ui, ti, score, lost = ui[keep], ti[keep], score[keep], lost[keep]
        rank = score + np.where(lost, 0.0, cfg.active_bonus)
        locals_arr = np.asarray(unassigned, dtype=np.int64)[ui]
        gids = self._gid[rows[ti]]
        # Descending ranking score; ties to the higher local id, then the higher global id: the released
        # code's ``candidates.sort(reverse=True)`` on (rank, local id, global id, source) tuples.
        order = np.lexsort((-gids, -locals_arr, -rank))
        used_l: set[int] = set()
        used_g: set[int] = set()
        pairs: list[tuple[int, int]] = []
        for lo, g in zip(locals_arr[order].tolist(), gids[order].tolist()):
            if lo in used_l or g in used_g:
                continue
            used_l.add(lo)
            used_g.add(g)
            pairs.append((lo, g))
        return pairs

    def end_segment(self, segment: int) -> None:
        """Segment end: observed → active (missed 0); unobserved → missed += 1, lost or expired."""
        self._check_segment(segment)
        if segment == self._segment and self._ended:
            return
        if segment != self._segment:  # a segment that never saw assign() (no local ids) ends too
            self._begin(segment)
        if self.config.enabled and self._gid.size:
            seen = np.isin(self._gid, np.fromiter(self._observed, dtype=np.int64, count=len(self._observed)))
            self._missed = np.where(seen, 0, self._missed + 1)
            self._lost = ~seen
            keep = self._missed <= self.config.t_lost
            if not keep.all():
                for g in self._gid[~keep].tolist():
                    self._frames_seen.pop(g, None)
                self._gid, self._box = self._gid[keep], self._box[keep]
                if self._paper is not None:
                    self._paper = self._paper[keep]
                self._missed, self._lost = self._missed[keep], self._lost[keep]
                if self._kf is not None:
                    self._kf.keep(keep)
                self._row = dict(zip(self._gid.tolist(), range(len(self._gid))))
        elif not self.config.enabled:
            self._frames_seen.clear()
        self._ended = True
