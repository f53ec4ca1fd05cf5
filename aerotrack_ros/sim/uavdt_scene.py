"""The scene of a UAVDT render (sim/uavdt.py): targets, camera from the boxes, headings, roads, occluders."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from .objects import N_BASE, N_PTS
from .uavdt_geometry import _apply, _similarity


@dataclass
class _Track:
    """One target over the clip: per clip frame its box (x1, y1, x2, y2; NaN = absent) and flags."""

    track_id: int
    category: str
    boxes: np.ndarray  # n x 4 float
    occluded: np.ndarray  # n float: hidden share from the occlusion flag (and out-of-view off the border)
    out_share: np.ndarray  # n float: out-of-view share
    heading: np.ndarray = field(default_factory=lambda: np.zeros(0))  # n, radians in clip-frame-0 coordinates
    pts: np.ndarray = field(default_factory=lambda: np.zeros((N_PTS, 2)))  # template, metres
    body: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cols: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))


def _extend_out_of_view(tracks: list[_Track], w: int, h: int) -> None:
    """Out-of-view boxes on the image border: the vehicle goes on beyond it (visible part = the box).
    Off the border the flag cannot mean the frame edge; it is rendered as that share occluded."""
    for t in tracks:
        for k in np.flatnonzero(t.out_share > 0):
            x1, y1, x2, y2 = t.boxes[k]
            keep = 1.0 - t.out_share[k]
            if x1 <= 1.0:
                t.boxes[k, 0] = x2 - (x2 - x1) / keep
            elif x2 >= w - 1.0:
                t.boxes[k, 2] = x1 + (x2 - x1) / keep
            elif y1 <= 1.0:
                t.boxes[k, 1] = y2 - (y2 - y1) / keep
            elif y2 >= h - 1.0:
                t.boxes[k, 3] = y1 + (y2 - y1) / keep
            else:
                t.occluded[k] = max(t.occluded[k], t.out_share[k])


def _camera_from_boxes(tracks: list[_Track], n: int, tol: float) -> list[np.ndarray]:
    """Per frame 3x3 clip-frame-0 px → frame px, chained from box-centre similarities."""
    centres = np.stack([(t.boxes[:, :2] + t.boxes[:, 2:]) / 2 for t in tracks])  # tracks x n x 2
    out = [np.eye(3)]
    for k in range(1, n):
        both = ~np.isnan(centres[:, k - 1, 0]) & ~np.isnan(centres[:, k, 0])
        m = _similarity(centres[both, k - 1], centres[both, k], tol)
        out.append(m @ out[-1])
    return out


def _pixels_per_metre(tracks: list[_Track]) -> float:
    """Ground texture scale from the vehicles' box sizes (a car's long side ~ 4.5 m; oblique boxes run long)."""
    sides = [np.nanmedian(np.maximum(t.boxes[:, 2] - t.boxes[:, 0], t.boxes[:, 3] - t.boxes[:, 1]))
             for t in tracks if t.category == "car"] or [20.0]
    return float(np.clip(np.median(sides) / 5.0, 0.5, 50.0))


def _aspect_angle(bw: float, bh: float, r: float) -> float:
    """|heading| in [0, π/2] at which an r:1 rectangle's bounding box has the aspect bw : bh."""
    t = bw / max(bh, 1e-6)
    if t >= r:
        return 0.0
    if t <= 1.0 / r:
        return math.pi / 2
    lo, hi = 0.0, math.pi / 2  # (r cos + sin) / (r sin + cos) falls monotonically from r to 1/r
    for _ in range(30):
        mid = (lo + hi) / 2
        c, s = math.cos(mid), math.sin(mid)
        lo, hi = (mid, hi) if (r * c + s) / (r * s + c) > t else (lo, mid)
    return (lo + hi) / 2


def _heading(t: _Track, real: list[np.ndarray], up_frac: float) -> None:
    """Image-frame heading per frame. The box's aspect fixes the angle to the image axes (for the
    vehicle's length : width); the motion over the ground (over ±5 frames, where it is clearly above
    the camera fit's noise) picks which diagonal and which way the vehicle faces; standing vehicles
    keep their last choice. Headings are consistent with the boxes, so shapes do not jitter."""
    n = len(t.boxes)
    base = t.pts[:N_BASE]
    r = float(np.ptp(base[:, 0]) / max(np.ptp(base[:, 1]), 1e-6))
    ctr = (t.boxes[:, :2] + t.boxes[:, 2:]) / 2
    ground = np.full((n, 2), np.nan)
    present = np.flatnonzero(~np.isnan(ctr[:, 0]))
    for k in present:
        ground[k] = _apply(np.linalg.inv(real[k]), ctr[k])[0]
    angle = np.zeros(n)
    motion = np.full(n, np.nan)
    for k in present:
        bw, bh = t.boxes[k, 2:] - t.boxes[k, :2]
        angle[k] = _aspect_angle(bw, bh * (1 - up_frac), r)
        lo, hi = max(0, k - 5), min(n - 1, k + 5)
        if hi > lo and not np.isnan(ground[lo, 0]) and not np.isnan(ground[hi, 0]):
            v = _apply(real[k], ground[hi])[0] - _apply(real[k], ground[lo])[0]  # ground motion, image axes
            if math.hypot(*v) / (hi - lo) > max(0.4, 0.01 * min(bw, bh)):
                motion[k] = math.atan2(v[1], v[0])
    head = np.zeros(n)
    informed = [k for k in present if not np.isnan(motion[k])]
    first = informed[0] if informed else int(present[0])
    prev = float(motion[first]) if informed else float(angle[first])
    # from the first frame with a clear motion forwards, then backwards from it (standing at the start)
    for order in (present[present >= first], present[present < first][::-1]):
        ref = prev
        for k in order:
            a = angle[k]
            cands = np.array([a, math.pi - a, math.pi + a, -a])
            target = motion[k] if not np.isnan(motion[k]) else ref
            ref = float(cands[int(np.argmin(np.abs((cands - target + math.pi) % (2 * math.pi) - math.pi)))])
            head[k] = ref
        prev = float(head[first])
    t.heading = head


def _canvas_path(t: _Track, real: list[np.ndarray], to_canvas: np.ndarray) -> tuple[np.ndarray, float]:
    idx = np.flatnonzero(~np.isnan(t.boxes[:, 0]))
    ctr = (t.boxes[idx, :2] + t.boxes[idx, 2:]) / 2
    pts = np.concatenate([_apply(to_canvas @ np.linalg.inv(real[k]), c) for k, c in zip(idx, ctr, strict=True)])
    size = float(np.median(np.min(t.boxes[idx, 2:] - t.boxes[idx, :2], axis=1)))
    return pts, size


def _paint_roads(ground: np.ndarray, tracks: list[_Track], real: list[np.ndarray], to_canvas: np.ndarray,
                 rng: np.random.Generator) -> None:
    """Asphalt (with a kerb) along every trajectory on the ground canvas, in place; then optics blur."""
    hw, ww = ground.shape[:2]
    paths = [_canvas_path(t, real, to_canvas) for t in tracks]
    for colour, widen in (((150, 148, 140), 2.4), ((74, 74, 76), 1.9)):
        for pts, size in paths:
            thick = max(3, int(widen * size))
            p = np.round(pts[:: max(1, len(pts) // 60)]).astype(np.int32)
            if np.ptp(pts, axis=0).max() < 0.5 * size:  # standing vehicle: a parking bay
                c = np.round(pts.mean(0)).astype(int)
                cv2.circle(ground, (int(c[0]), int(c[1])), thick, colour, -1)
            else:
                cv2.polylines(ground, [p.reshape(-1, 1, 2)], False, colour, thick)
    tex = rng.uniform(0.94, 1.06, (max(2, hw // 6), max(2, ww // 6))).astype(np.float32)
    tex = cv2.resize(tex, (ww, hw), interpolation=cv2.INTER_CUBIC)
    asphalt = np.all(ground == (74, 74, 76), axis=2)
    ground[asphalt] = np.clip(ground[asphalt] * tex[asphalt][:, None], 0, 255).astype(np.uint8)
    ground[:] = cv2.GaussianBlur(ground, (0, 0), 0.7)


@dataclass
class _Episode:
    """An occluder: canvas-space quads (4 x 2 each) that hide one target during frames first..last."""

    first: int
    last: int
    quads: list[np.ndarray]


def _occluders(tracks: list[_Track], real: list[np.ndarray], to_canvas: np.ndarray,
               rng: np.random.Generator) -> list[_Episode]:
    """One canopy per occlusion episode (run of occluded frames of a target): the union of the strips
    that hide the flagged share of its box on one side of its path (across the motion). It is fixed
    on the ground and present during the episode only (a standing vehicle is hidden exactly while
    flagged; anything else passing under it meanwhile is hidden too)."""
    out: list[_Episode] = []
    for t in tracks:
        share = np.where(np.isnan(t.boxes[:, 0]), 0.0, t.occluded)
        idx = np.flatnonzero(share > 0)
        if idx.size == 0:
            continue
        for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
            quads = []
            centre = (t.boxes[run, :2] + t.boxes[run, 2:]) / 2
            motion = centre[-1] - centre[0] if len(run) > 1 else np.zeros(2)
            horizontal = abs(motion[0]) >= abs(motion[1]) if np.hypot(*motion) > 2 else rng.random() < 0.5
            side = rng.random() < 0.5  # which side of the path the canopy stands on
            for k in run:
                x1, y1, x2, y2 = t.boxes[k]
                f = share[k]
                if horizontal:  # moving along x: the canopy hides a band of rows
                    a, b, c, d = (x1, y1, x2, y1 + f * (y2 - y1)) if side else (x1, y2 - f * (y2 - y1), x2, y2)
                else:
                    a, b, c, d = (x1, y1, x1 + f * (x2 - x1), y2) if side else (x2 - f * (x2 - x1), y1, x2, y2)
                corners = np.array([[a, b], [c, b], [c, d], [a, d]]) - 0.5  # pixel i is centred at i
                quads.append(_apply(to_canvas @ np.linalg.inv(real[k]), corners))
            out.append(_Episode(int(run[0]), int(run[-1]), quads))
    return out
