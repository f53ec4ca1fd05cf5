"""LIA cost per frame against the released code's association, on the same streams of moving targets.

A stream: ``n`` targets per frame move over a 3840x2160 image; every segment (Δ = 25 frames) the
segmenter restarts, so the targets come back under new, shuffled local ids (10 % missed per segment,
5 % replaced by new targets, 3 % of the per-frame boxes invalid). The first frame of a segment is an
association frame (every local id new), the others are refresh frames (every local id already has
a global id). ``ReleasedLIA`` restates the released code's association path per frame (its
``LifecycleIDAssociation.assign_frame``, the caller's per-instance ``get_global_id`` / ``valid_bbox``
/ ``observe`` loop, and ``end_segment`` of ``TrackLifecycleBank``) on boxes instead of masks, which
only spares it the mask scans; the benchmark first checks that it issues the same ids as ours.

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_lia.py   → prints JSON, writes
benchmarks/results/lia.{json,png}. Per frame, the fastest of 3 passes counts (shared host).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from timing import time_steps

from aerotrack_ros.core.lia import LIA, LIAConfig

SIZE = (2160, 3840)
DELTA = 25
Box = tuple[float, float, float, float]


# ---------------------------------------------------------------------------------- released code
class _Track:
    __slots__ = ("bbox", "gid", "last_segment", "missed")

    def __init__(self, gid: int, bbox: Box, last_segment: int, missed: int = 0) -> None:
        self.gid, self.bbox, self.last_segment, self.missed = gid, bbox, last_segment, missed


def _as_bbox(b: object) -> Box | None:
    if b is None:
        return None
    try:
        x1, y1, x2, y2 = (float(v) for v in b)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in (x1, y1, x2, y2)) or x2 <= x1 or y2 <= y1:
        return None
    return (x1, y1, x2, y2)


def _iou(a: Box, b: Box) -> float:
    a2, b2 = _as_bbox(a), _as_bbox(b)
    if a2 is None or b2 is None:
        return 0.0
    iw = max(0.0, min(a2[2], b2[2]) - max(a2[0], b2[0]))
    ih = max(0.0, min(a2[3], b2[3]) - max(a2[1], b2[1]))
    inter = iw * ih
    if inter <= 0.0:
        return 0.0
    union = (a2[2] - a2[0]) * (a2[3] - a2[1]) + (b2[2] - b2[0]) * (b2[3] - b2[1]) - inter
    return inter / union if union > 0.0 else 0.0


class ReleasedLIA:
    """The released code's per-frame association, restated on boxes (its global ids start at 0)."""

    def __init__(self, cfg: LIAConfig, size: tuple[int, int]) -> None:
        self.c = cfg
        self.frame_area = size[0] * size[1]
        self.active: dict[int, _Track] = {}
        self.lost: dict[int, _Track] = {}
        self.id_remap: dict[tuple[int, int], int] = {}
        self.next_global_id = 0
        self.seg_last: dict[int, Box] = {}

    def valid_bbox(self, b: Box | None) -> Box | None:  # mask area and box area cap; here both are the box's
        if b is None:
            return None
        area = (b[2] - b[0]) * (b[3] - b[1])
        if area <= 0 or area > self.frame_area * self.c.max_mask_area_ratio:
            return None
        return b

    def _score(self, cur: Box, t: _Track, lost: bool) -> float | None:
        ref = _as_bbox(t.bbox)
        if ref is None:
            return None
        ca = max(0.0, cur[2] - cur[0]) * max(0.0, cur[3] - cur[1])
        ra = max(0.0, ref[2] - ref[0]) * max(0.0, ref[3] - ref[1])
        if ca <= 0.0 or ra <= 0.0:
            return None
        rel = ca / ra
        if rel < self.c.rho_min or rel > self.c.rho_max:
            return None
        dist = math.hypot((cur[0] + cur[2]) * 0.5 - (ref[0] + ref[2]) * 0.5, (cur[1] + cur[3]) * 0.5 - (ref[1] + ref[3]) * 0.5)
        gate = max(1.0, self.c.gamma * math.sqrt(max(ca, ra)))
        if dist > gate:
            return None
        s = 0.45 * _iou(cur, ref) + 0.30 * max(0.0, 1.0 - dist / gate) + 0.25 * min(ca, ra) / max(ca, ra)
        if lost:
            s -= self.c.lost_decay * max(1, int(t.missed))
        return float(s)

    def _bank_assign(self, boxes: dict[int, Box], segment: int, forbidden: list[int]) -> dict[int, int]:
        blocked = set(forbidden)
        known = set(blocked) | set(self.active) | set(self.lost)

        def new_gid() -> int:
            while self.next_global_id in known:
                self.next_global_id += 1
            g = self.next_global_id
            known.add(g)
            self.next_global_id = g + 1
            return g

        valid = {lo: b2 for lo, b in boxes.items() if (b2 := _as_bbox(b)) is not None}
        out: dict[int, int] = {}
        cands = []
        for lo, b in valid.items():
            for g, t in self.active.items():
                if g in blocked:
                    continue
                s = self._score(b, t, False)
                if s is not None and s >= self.c.tau_life:
                    cands.append((s + self.c.active_bonus, lo, g, "active"))
            for g, t in self.lost.items():
                if g in blocked or t.missed > self.c.t_lost:
                    continue
                s = self._score(b, t, True)
                if s is not None and s >= self.c.tau_life:
                    cands.append((s, lo, g, "lost"))
        cands.sort(reverse=True)
        for _, lo, g, src in cands:
            if lo in out or g in blocked:
                continue
            out[lo] = g
            blocked.add(g)
            if src == "lost":
                self.lost.pop(g, None)
            self.active[g] = _Track(g, valid[lo], segment)
        for lo, b in valid.items():
            if lo not in out:
                g = new_gid()
                out[lo] = g
                self.active[g] = _Track(g, b, segment)
        return out

    def assign_frame(self, segment: int, boxes: dict[int, Box | None]) -> dict[int, int]:
        """One frame: association (released ``assign_frame``) + the caller's per-instance observe loop."""
        lids = list(boxes)
        keys = [(segment, lo) for lo in lids]
        cur = {lo: self.valid_bbox(boxes[lo]) for lo in lids}
        valid_lids = {lo for lo, b in cur.items() if b is not None}
        if not all(k in self.id_remap for lo, k in zip(lids, keys, strict=True) if lo in valid_lids):
            unresolved = {lo: cur[lo] for lo, k in zip(lids, keys, strict=True) if lo in valid_lids and k not in self.id_remap}
            forbidden = [self.id_remap[k] for lo, k in zip(lids, keys, strict=True) if lo in valid_lids and k in self.id_remap]
            used = set(self.id_remap.values()) | set(self.active) | set(self.lost)
            if used:
                self.next_global_id = max(self.next_global_id, max(used) + 1)
            assigned = self._bank_assign(unresolved, segment, forbidden)  # type: ignore[arg-type]
            self.next_global_id = max(self.next_global_id, max(assigned.values(), default=-1) + 1)
            for lo, g in assigned.items():
                for old_key, old_g in list(self.id_remap.items()):  # hand-over from an invalid older local id
                    if old_key[0] == segment and old_g == g and old_key[1] != lo and old_key[1] not in valid_lids:
                        del self.id_remap[old_key]
                self.id_remap[(segment, lo)] = g
        out = {lo: (self.id_remap.get(k, -1) if lo in valid_lids else -1) for lo, k in zip(lids, keys, strict=True)}
        frame_boxes: dict[int, Box] = {}
        for lo in lids:  # the caller's loop over the frame's instances
            g = self.id_remap.get((segment, lo))
            if g is None:
                continue
            b = self.valid_bbox(boxes[lo])
            if b is None:
                continue
            frame_boxes[g] = b
        for g, b in frame_boxes.items():
            self.seg_last[g] = b
            box = _as_bbox(b)
            if box is not None:  # observe()
                self.lost.pop(g, None)
                self.active[g] = _Track(g, box, segment)
        return out

    def end_segment(self, segment: int) -> None:
        observed = {g: b2 for g, b in self.seg_last.items() if (b2 := _as_bbox(b)) is not None}
        self.seg_last = {}
        for g, b in observed.items():
            self.lost.pop(g, None)
            self.active[g] = _Track(g, b, segment)
        for g in list(self.active):
            if g in observed:
                continue
            t = self.active.pop(g)
            t.missed += 1
            t.last_segment = segment
            if t.missed <= self.c.t_lost:
                self.lost[g] = t
        for g in list(self.lost):
            if g in observed:
                continue
            t = self.lost[g]
            if t.last_segment == segment:
                continue
            t.missed += 1
            t.last_segment = segment
            if t.missed > self.c.t_lost:
                del self.lost[g]


# ---------------------------------------------------------------------------------- streams
def stream(n: int, segments: int, seed: int) -> list[list[dict[int, Box | None]]]:
    """Per segment, per frame: local id → box (None: invalid mask this frame)."""
    rng = np.random.default_rng(seed)
    h, w = SIZE

    def spawn(k: int) -> np.ndarray:
        return np.column_stack([rng.uniform(50, w - 90, k), rng.uniform(50, h - 90, k),
                                rng.uniform(6, 40, k), rng.uniform(6, 40, k),
                                rng.normal(0, 2, k), rng.normal(0, 2, k)])

    t = spawn(n)
    out = []
    for _ in range(segments):
        churn = rng.random(n) < 0.05
        t[churn] = spawn(int(churn.sum()))
        seen = np.flatnonzero(rng.random(n) >= 0.10)
        local = {int(k): i + 1 for i, k in enumerate(rng.permutation(seen))}
        frames = []
        for _ in range(DELTA):
            t[:, 0] = np.clip(t[:, 0] + t[:, 4], 0, w - 45)
            t[:, 1] = np.clip(t[:, 1] + t[:, 5], 0, h - 45)
            bad = rng.random(n) < 0.03
            jit = rng.normal(0, 0.7, (n, 4))
            frames.append({lo: None if bad[k] else (float(t[k, 0] + jit[k, 0]), float(t[k, 1] + jit[k, 1]),
                                                   float(t[k, 0] + t[k, 2] + jit[k, 2]),
                                                   float(t[k, 1] + t[k, 3] + jit[k, 3]))
                           for k, lo in local.items()})
        out.append(frames)
    return out


def run(assoc: object, frames_by_segment: list, released: bool) -> tuple[list[list[dict]], np.ndarray]:
    """Outputs and the wall time (ms) of every frame, segment end included in its segment's last frame
    (timed by ``timing.time_steps``: the garbage collector off)."""
    fn = assoc.assign_frame if released else assoc.assign  # type: ignore[attr-defined]

    def frame(item: tuple[int, dict, bool]) -> dict:
        s, boxes, last = item
        out = fn(s, boxes)
        if last:
            assoc.end_segment(s)  # type: ignore[attr-defined]
        return out

    items = [(s, boxes, f == len(frames) - 1) for s, frames in enumerate(frames_by_segment)
             for f, boxes in enumerate(frames)]
    flat, wall, _ = time_steps(items, frame)
    outs, k = [], 0
    for frames in frames_by_segment:
        outs.append(flat[k:k + len(frames)])
        k += len(frames)
    return outs, wall[:, 0]


def check_faithful() -> dict:
    """The transcription issues the same ids as our LIA (its ids are ours - 1) on random streams."""
    frames_checked = 0
    for cfg in (LIAConfig(), LIAConfig.code_defaults()):
        for seed in range(3):
            data = stream(60, 6, seed)
            ours, _ = run(LIA(cfg, SIZE), data, False)
            rel, _ = run(ReleasedLIA(cfg, SIZE), data, True)
            for so, sr in zip(ours, rel, strict=True):
                for fo, fr in zip(so, sr, strict=True):
                    shifted = {lo: (g + 1 if g >= 0 else -1) for lo, g in fr.items()}
                    if fo != shifted:
                        raise SystemExit(f"released transcription disagrees with LIA (seed {seed}, {cfg})")
                    frames_checked += 1
    return {"frames_checked": frames_checked, "identical_ids": True}


def measure(n: int, with_released: bool, segments: int = 4, repeats: int = 3, seed: int = 0) -> dict:
    """Per frame the fastest of ``repeats`` passes (the host is shared: a preempted frame is not the
    code's cost), then the mean over the stream and the median per frame kind."""
    data = stream(n, segments, seed)
    ours = np.min([run(LIA(LIAConfig(), SIZE), data, False)[1] for _ in range(repeats)], axis=0)
    assoc = np.arange(ours.size) % DELTA == 0
    row = {"targets_per_frame": n, "frames": int(ours.size),
           "lia_ms_per_frame": float(ours.mean()), "lia_association_frame_ms": float(np.median(ours[assoc])),
           "lia_refresh_frame_ms": float(np.median(ours[~assoc])),
           "lia_refresh_frame_max_ms": float(ours[~assoc].max())}
    if with_released:
        rel = np.min([run(ReleasedLIA(LIAConfig(), SIZE), data, True)[1] for _ in range(repeats)], axis=0)
        row.update({"released_ms_per_frame": float(rel.mean()),
                    "released_association_frame_ms": float(np.median(rel[assoc])),
                    "released_refresh_frame_ms": float(np.median(rel[~assoc])),
                    "speedup_per_frame": float(rel.mean() / ours.mean()),
                    "speedup_refresh_frame": float(np.median(rel[~assoc]) / np.median(ours[~assoc]))})
    return row


def main() -> int:
    faithful = check_faithful()
    sizes = [(10, True), (50, True), (200, True), (500, True), (1000, False)]
    rows = [measure(n, rel) for n, rel in sizes]
    result = {"image": list(SIZE), "delta": DELTA, "repeats": 3, "faithfulness": faithful, "rows": rows}
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "lia.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return 0
    fig, ax = plt.subplots(figsize=(6, 4))
    n = [r["targets_per_frame"] for r in rows]
    ax.loglog(n, [r["lia_ms_per_frame"] for r in rows], "o-", label="LIA, mean per frame")
    ax.loglog(n, [r["lia_refresh_frame_ms"] for r in rows], "s--", label="LIA, refresh frame")
    rel = [r for r in rows if "released_ms_per_frame" in r]
    ax.loglog([r["targets_per_frame"] for r in rel], [r["released_ms_per_frame"] for r in rel], "^-",
              label="released code, mean per frame")
    ax.loglog([r["targets_per_frame"] for r in rel], [r["released_refresh_frame_ms"] for r in rel], "v--",
              label="released code, refresh frame")
    ax.set_xlabel("targets per frame")
    ax.set_ylabel("ms / frame")
    ax.set_title(f"LIA vs released association, Δ = {DELTA}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "lia.png", dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
