"""Real UAVDT box trajectories rendered as textured scenes with exact per-pixel ground truth.

Each GT box of a UAVDT ``M####_gt_whole.txt`` becomes a textured vehicle sprite (the generator's car /
truck / bus templates, drawn by :func:`generator.draw_sprite`) that fills the box in every frame: the
box's aspect sets the vehicle's angle to the image axes, its motion over the ground which diagonal and
which way it faces; the template is extruded upwards for the oblique view and fitted to the box
exactly. The ground is the generator's textured world (:func:`world.build_world`), with asphalt
painted along the real trajectories. The real flags are rendered: ``occlusion`` (small / medium /
large) puts a canopy, fixed on the ground, over the side of the vehicle's path that hides about that
share of it, present while the flag is set (it hides whatever else passes under it meanwhile);
``out_of_view`` on a box that touches the image border extends the vehicle beyond that border, so
the visible part is the GT box.

Camera: UAVDT's boxes already carry the real camera motion. With ``camera="boxes"`` the background
follows a frame-to-frame similarity fitted (RANSAC) to the box centres of consecutive frames, so
parked vehicles stay put on the ground; where most vehicles move alike this estimate absorbs part of
the traffic flow. ``camera="static"`` keeps the background still. ``pan_px`` / ``rotation_deg`` /
``zoom`` add a synthetic camera motion on top (objects and background together).

Deterministic in (file, config): every random choice comes from a seed derived from ``seed``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from ..eval.mot_formats import DEFAULT_SIZE, read_sequence
from .config import ScenarioConfig
from .detections import DetectorConfig
from .export import BagOptions, write_frames_bag
from .generator import SensorNoise, SimFrame, apply_shadows, draw_sprite, visible_objects
from .objects import N_BASE, N_PTS, make_template
from .world import SUN, build_world

log = logging.getLogger(__name__)

# UAVDT attribute codes → hidden share of the object (the benchmark's bins: small 1-30 %, medium
# 30-70 %, large 70-100 % occluded; small-out 1-30 %, medium-out 30-50 % outside the frame)
OCCLUSION_SHARE = {1: 0.0, 2: 0.75, 3: 0.45, 4: 0.15}
OUT_OF_VIEW_SHARE = {1: 0.0, 2: 0.4, 3: 0.15}
CAMERAS = ("boxes", "static")
_MAX_WORLD_SIDE = 4096  # beyond this the ground is mirrored at its border (warpPerspective BORDER_REFLECT)


@dataclass(frozen=True)
class UavdtConfig:
    """How one UAVDT sequence becomes a clip; same config and file → same frames."""

    path: str
    frames: int = 0  # 0 = every frame from start_frame on
    start_frame: int = 0  # first frame of the clip, 0-based sequence frame
    seed: int = 0
    size: tuple[int, int] | None = None  # (W, H) of the clip; boxes are scaled. None = UAVDT's 1024 x 540
    camera: str = "boxes"  # boxes | static (see the module doc)
    pan_px: tuple[float, float] = (0.0, 0.0)  # extra synthetic camera pan, px per frame
    rotation_deg: float = 0.0  # extra synthetic yaw over the clip
    zoom: tuple[float, float] = (1.0, 1.0)  # extra synthetic zoom at start, at end
    smooth: int = 5  # moving-average window (frames) over the box edges: sub-pixel motion; 1 = raw boxes
    up_frac: float = 0.15  # oblique view: share of the box height taken by the vehicle's side
    noise_sigma: float = 2.0
    fps: float = 30.0
    start_ns: int = 1_700_000_000_000_000_000

    def validate(self) -> UavdtConfig:
        if self.frames < 0 or self.start_frame < 0:
            raise ValueError(f"frames and start_frame must be >= 0, got {self.frames}, {self.start_frame}")
        if self.size is not None and not all(16 <= v <= 4096 for v in self.size):
            raise ValueError(f"image size {self.size[0]}x{self.size[1]} must be within 16..4096")
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {self.camera!r}")
        if self.smooth < 1:
            raise ValueError(f"smooth must be >= 1 frame, got {self.smooth}")
        if not 0.0 <= self.up_frac <= 0.5:
            raise ValueError(f"up_frac must be within 0..0.5, got {self.up_frac}")
        if not all(0.2 <= z <= 5.0 for z in self.zoom):
            raise ValueError(f"zoom must be within 0.2..5, got {self.zoom}")
        if not self.fps > 0 or self.noise_sigma < 0:
            raise ValueError(f"need fps > 0 and noise_sigma >= 0, got {self.fps}, {self.noise_sigma}")
        return self

    def with_(self, **changes: object) -> UavdtConfig:
        return replace(self, **changes).validate()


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


@dataclass
class UavdtClip:
    """A prepared clip: ``scenario`` describes it for the bag/GT writers, ``frames()`` renders it."""

    config: UavdtConfig
    scenario: ScenarioConfig
    info: dict
    tracks: list[_Track]
    camera: list[np.ndarray]  # per frame 3x3: world canvas → image
    ground: np.ndarray
    canopy: np.ndarray  # canvas-sized leaf texture of the occluders
    episodes: list[_Episode]  # occluders, each present during one occlusion episode

    def frames(self) -> Iterator[SimFrame]:
        noise = SensorNoise(np.random.default_rng(np.random.SeedSequence([self.config.seed, 0x0A15E])),
                            (self.scenario.height, self.scenario.width), self.config.noise_sigma)
        for k in range(self.scenario.frames):
            yield self._render(k, noise)

    # ------------------------------------------------------------------ one frame
    def _render(self, k: int, noise: SensorNoise) -> SimFrame:
        w, h = self.scenario.width, self.scenario.height
        hm = self.camera[k]
        img = cv2.warpPerspective(self.ground, hm, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        occ = self._occluder_mask(k, hm)
        labels = np.zeros((h, w), np.uint16)
        synth = self._synthetic(k)
        todo = []
        for t in self.tracks:
            box = t.boxes[k]
            if np.isnan(box[0]):
                continue
            pts, up = _fit_sprite(t.pts, t.heading[k] + _angle(synth), _corners(box, synth), self.config.up_frac)
            lo, hi = pts[:N_BASE].min(0) + np.minimum(up[0], 0), pts[:N_BASE].max(0)
            if hi[0] < -2 or hi[1] < -2 or lo[0] > w + 2 or lo[1] > h + 2:
                continue
            todo.append((float(hi[1]), t.track_id, t, pts, up))
        todo.sort(key=lambda x: (x[0], x[1]))  # oblique view: lower in the image = nearer, drawn later
        if todo:  # soft cast shadows: the footprint shifted away from the sun by ~0.6 vehicle widths
            minor = [float(np.ptp(pts[:N_BASE], axis=0).min()) for _, _, _, pts, _ in todo]
            outlines = [np.concatenate([pts[:N_BASE], pts[:N_BASE] + SUN * 0.6 * m])
                        for (_, _, _, pts, _), m in zip(todo, minor, strict=True)]
            img = apply_shadows(img, outlines, max(0.6, 0.12 * float(np.median(minor))))
        drawn = []
        for _, tid, t, pts, up in todo:
            drawn.append((tid, t.category, draw_sprite(img, labels, t, pts, up)))
        if occ is not None:
            tex = cv2.warpPerspective(self.canopy, hm, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT)
            np.copyto(img, tex, where=occ[..., None])
            labels[occ] = 0
        img = noise(img)
        stamp = self.config.start_ns + round(k * 1e9 / self.config.fps)
        return SimFrame(k, stamp, img, labels, visible_objects(labels, drawn), hm)

    def _occluder_mask(self, k: int, hm: np.ndarray) -> np.ndarray | None:
        """Pixels hidden by the occluders of the episodes active at frame ``k`` (None: nothing hidden)."""
        active = [e for e in self.episodes if e.first <= k <= e.last]
        if not active:
            return None
        mask = np.zeros((self.scenario.height, self.scenario.width), np.uint8)
        for e in active:
            for q in e.quads:  # one at a time: fillPoly on overlapping polygons would cancel their overlaps
                cv2.fillConvexPoly(mask, np.round(_apply(hm, q) * 16).astype(np.int32), 1, cv2.LINE_8, 4)
        return mask.astype(bool) if mask.any() else None

    def _synthetic(self, k: int) -> np.ndarray:
        return _synthetic_motion(self.config, k, self.scenario.frames, self.scenario.width, self.scenario.height)

    @property
    def n_frames(self) -> int:
        return self.scenario.frames


# ---------------------------------------------------------------------- geometry helpers
def _angle(m: np.ndarray) -> float:
    return math.atan2(m[1, 0], m[0, 0])


def _apply(m: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = np.asarray(xy, np.float64).reshape(-1, 2)
    q = p @ m[:2, :2].T + m[:2, 2]
    if m[2, 0] or m[2, 1]:
        q /= (p @ m[2, :2] + m[2, 2])[:, None]
    return q


def _corners(box: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Axis-aligned box (x1, y1, x2, y2) after the similarity ``m``: the box of its mapped corners."""
    x1, y1, x2, y2 = box
    q = _apply(m, np.array([[x1, y1], [x2, y1], [x2, y2], [x1, y2]]))
    return np.concatenate([q.min(0), q.max(0)])


def _synthetic_motion(cfg: UavdtConfig, k: int, n: int, w: int, h: int) -> np.ndarray:
    """Extra camera motion at frame ``k``: pan, yaw and zoom about the image centre (identity at k = 0)."""
    u = k / max(1, n - 1)
    th = math.radians(cfg.rotation_deg) * u
    z = (cfg.zoom[0] + (cfg.zoom[1] - cfg.zoom[0]) * (1 - math.cos(math.pi * u)) / 2) / cfg.zoom[0] \
        if cfg.zoom != (1.0, 1.0) else 1.0
    c, s = math.cos(th) * z, math.sin(th) * z
    cx, cy = w / 2, h / 2
    m = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    m[:2, 2] = [cx, cy] - m[:2, :2] @ [cx, cy] - np.array(cfg.pan_px) * k
    return m


def _fit_sprite(template: np.ndarray, heading: float, box: np.ndarray, up_frac: float) -> tuple[np.ndarray, np.ndarray]:
    """Template points (metres, x forward) turned to ``heading`` and fitted so that the drawn silhouette
    (base + base lifted by ``up``) fills ``box`` exactly; returns (N_PTS x 2 image px, 1 x 2 ``up``)."""
    x1, y1, x2, y2 = box
    # the rasteriser fills pixel i (centred at i) when the polygon reaches it and also paints the outline,
    # so the polygon spans [x1 - 0.5, x2 - 1]: the filled pixels are then those of [x1, x2)
    bw, bh = max(x2 - x1 - 0.5, 0.5), max(y2 - y1 - 0.5, 0.5)
    u = up_frac * bh
    bh_base = max(bh - u, 0.5)
    base = template[:N_BASE]
    length, width = float(np.ptp(base[:, 0])), float(np.ptp(base[:, 1]))
    c, s = abs(math.cos(heading)), abs(math.sin(heading))
    # vehicle length a and width b (px) whose turned rectangle has the box's size: a·c + b·s = bw, a·s + b·c = bh
    det = c * c - s * s
    a = b = None
    if abs(det) > 0.2:
        a, b = (bw * c - bh_base * s) / det, (bh_base * c - bw * s) / det
        if not (a > 0 and b > 0 and a >= 0.8 * b):
            a = b = None
    if a is None:  # ill-posed (near 45°, or the box contradicts the heading): keep the template's proportions
        k = min(bw, bh_base) / max(length * c + width * s, length * s + width * c, 1e-6)
        a, b = length * k, width * k
    local = template * [a / max(length, 1e-6), b / max(width, 1e-6)]
    cs, sn = math.cos(heading), math.sin(heading)
    turned = local @ np.array([[cs, sn], [-sn, cs]])
    lo, hi = turned[:N_BASE].min(0), turned[:N_BASE].max(0)
    scale = np.array([bw, bh_base]) / np.maximum(hi - lo, 1e-6)  # exact fit of the base to the box
    pts = (turned - lo) * scale + [x1 - 0.5, y1 + u - 0.5]
    return pts, np.array([[0.0, -u]])


def _similarity(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """3x3 similarity a → b (RANSAC on ≥ 3 points, median shift on fewer, identity on none)."""
    m = np.eye(3)
    if len(a) >= 3:
        est, _ = cv2.estimateAffinePartial2D(a.astype(np.float32), b.astype(np.float32), method=cv2.RANSAC,
                                             ransacReprojThreshold=tol, maxIters=500, confidence=0.99, refineIters=5)
        if est is not None:
            m[:2] = est
            return m
    if len(a):
        m[:2, 2] = np.median(b - a, axis=0)
    return m


def _smooth(boxes: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over each contiguous run of present boxes (see _moving_average): box
    centres over ``window`` frames, sizes over ``3 * window`` (annotated sizes jitter, vehicles do not)."""
    if window <= 1:
        return boxes
    out = boxes.copy()
    idx = np.flatnonzero(~np.isnan(boxes[:, 0]))
    if idx.size == 0:
        return out
    for r in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        ctr = _moving_average((boxes[r, :2] + boxes[r, 2:]) / 2, window)
        size = _moving_average(boxes[r, 2:] - boxes[r, :2], 3 * window)
        out[r] = np.hstack([ctr - size / 2, ctr + size / 2])
    return out


def _moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average; near the ends the window shrinks symmetrically (linear motion is kept)."""
    n = len(x)
    k = np.arange(n)
    half = np.minimum(window // 2, np.minimum(k, n - 1 - k))
    cum = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    return (cum[k + half + 1] - cum[k - half]) / (2 * half + 1)[:, None]


def _read_flags(path: Path, first: int, n: int) -> dict[tuple[int, int], tuple[int, int]]:
    """(clip frame, target id) → (out_of_view, occlusion) codes; the file was validated by read_sequence."""
    flags: dict[tuple[int, int], tuple[int, int]] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        cols = [c for c in line.replace(" ", ",").split(",") if c.strip()]
        if len(cols) < 9:
            continue
        k = int(float(cols[0])) - 1 - first
        if 0 <= k < n:
            flags[(k, int(float(cols[1])))] = (int(float(cols[6])), int(float(cols[7])))
    return flags


# ---------------------------------------------------------------------- preparing a clip
def load_clip(cfg: UavdtConfig) -> UavdtClip:
    """Read the sequence, fit the camera, build the world and the vehicles; ValueError on bad input."""
    cfg = cfg.validate()
    path = Path(cfg.path)
    if not path.is_file():
        raise ValueError(f"UAVDT file {str(path)!r} does not exist")
    seq = read_sequence(path, "uavdt")
    if seq.max_frame <= cfg.start_frame:
        raise ValueError(f"{path}: start frame {cfg.start_frame} is beyond the sequence's {seq.max_frame} frames")
    n = seq.max_frame - cfg.start_frame if cfg.frames == 0 else min(cfg.frames, seq.max_frame - cfg.start_frame)
    src_h, src_w = DEFAULT_SIZE["uavdt"]
    w, h = cfg.size or (src_w, src_h)
    sx, sy = w / src_w, h / src_h
    flags = _read_flags(path, cfg.start_frame, n)
    tracks: list[_Track] = []
    for bt in seq.tracks:
        if not 1 <= bt.target_id <= 65535:
            raise ValueError(f"{path}: target id {bt.target_id} is outside 1..65535 (label image values)")
        boxes = np.full((n, 4), np.nan)
        occl, outs = np.zeros(n), np.zeros(n)
        for f, (x, y, bw, bh) in bt.boxes.items():
            k = f - cfg.start_frame
            if 0 <= k < n and bw > 0 and bh > 0:
                boxes[k] = [x * sx, y * sy, (x + bw) * sx, (y + bh) * sy]
                oov, oc = flags.get((k, bt.target_id), (1, 1))
                occl[k], outs[k] = OCCLUSION_SHARE.get(oc, 0.0), OUT_OF_VIEW_SHARE.get(oov, 0.0)
        if np.isnan(boxes[:, 0]).all():
            continue
        tracks.append(_Track(bt.target_id, bt.category, _smooth(boxes, cfg.smooth), occl, outs))
    if not tracks:
        raise ValueError(f"{path}: no boxes in frames {cfg.start_frame}..{cfg.start_frame + n - 1}")
    _extend_out_of_view(tracks, w, h)
    real = _camera_from_boxes(tracks, n, 1.5 * max(sx, sy)) if cfg.camera == "boxes" else [np.eye(3)] * n
    # world canvas: the clip's first view in the middle, large enough for every later view
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
    seen = np.concatenate([_apply(np.linalg.inv(_synthetic_motion(cfg, k, n, w, h) @ real[k]), corners)
                           for k in range(n)])
    lo, hi = seen.min(0) - 0.1 * np.array([w, h]), seen.max(0) + 0.1 * np.array([w, h])
    scale = float(np.clip(max((hi - lo)[0] / w, (hi - lo)[1] / h), 1.2, _MAX_WORLD_SIDE / max(w, h)))
    ppm = _pixels_per_metre(tracks)
    rng_root = np.random.SeedSequence([cfg.seed, 0x0AD7])
    world_ss, look_ss, occ_ss = rng_root.spawn(3)
    scen = ScenarioConfig(name=Path(cfg.path).name.split(".")[0].removesuffix("_gt_whole"), seed=cfg.seed, frames=n,
                          width=w, height=h, fps=cfg.fps, start_ns=cfg.start_ns, world_scale=scale, ppm=ppm,
                          tilt_deg=0.0, trees=0, roadside_trees=0, water=False, bridge=False, boats=0,
                          noise_sigma=cfg.noise_sigma).validate()
    world = build_world(scen, np.random.default_rng(world_ss))
    ww, hw = world.ground.shape[1], world.ground.shape[0]
    # canvas px = clip-frame-0 px + offset: centre the views' extent on the canvas
    offset = np.array([ww, hw]) / 2 - (lo + hi) / 2
    to_canvas = np.array([[1.0, 0, offset[0]], [0, 1.0, offset[1]], [0, 0, 1.0]])
    from_canvas = np.linalg.inv(to_canvas)
    camera = [_synthetic_motion(cfg, k, n, w, h) @ real[k] @ from_canvas for k in range(n)]
    ground = world.ground
    _paint_roads(ground, tracks, real, to_canvas, np.random.default_rng(look_ss))
    occ_rng = np.random.default_rng(occ_ss)
    episodes = _occluders(tracks, real, to_canvas, occ_rng)
    leaf = (1 + 0.18 * occ_rng.standard_normal(ground.shape[:2])).astype(np.float32)  # as world._tree's leaves
    canopy = np.clip(np.array([58, 86, 40], np.float32) * leaf[..., None], 0, 255).astype(np.uint8)
    for t in tracks:  # one stream per target: its look does not depend on the other targets or the window
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0x5B17E, t.track_id]))
        t.pts, t.cols, t.body, _, _ = make_template(t.category, rng)
        _heading(t, real, cfg.up_frac)
    info = {"source": "uavdt", "sequence": scen.name, "start_frame": cfg.start_frame, "camera": cfg.camera,
            "smooth": cfg.smooth, "uavdt_size": [src_w, src_h]}
    log.info("%s: %d frames from %d, %d tracks, world %dx%d, %.1f px/m", scen.name, n, cfg.start_frame,
             len(tracks), ww, hw, ppm)
    return UavdtClip(cfg, scen, info, tracks, camera, ground, canopy, episodes)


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


def uavdt_frames(cfg: UavdtConfig) -> tuple[UavdtClip, Iterator[SimFrame]]:
    """Prepare the clip and return it with its frame iterator."""
    clip = load_clip(cfg)
    return clip, clip.frames()


def write_uavdt_bag(cfg: UavdtConfig, out: str | Path, opts: BagOptions | None = None,
                    det: DetectorConfig | None = None) -> tuple[Path, Path]:
    """Render ``cfg`` into the bag ``out`` (images, emulated /detections, query) + its GT beside it."""
    clip = load_clip(cfg)
    return write_frames_bag(clip.frames(), clip.scenario, out, opts, det or DetectorConfig(seed=cfg.seed), clip.info)
