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
The geometry helpers live in sim/uavdt_geometry.py, the scene building (targets, camera from the boxes,
headings, roads, occluders) in sim/uavdt_scene.py.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from ..eval.mot_formats import DEFAULT_SIZE, read_sequence
from .config import ScenarioConfig
from .detections import DetectorConfig
from .export import BagOptions, write_frames_bag
from .generator import SensorNoise, SimFrame, apply_shadows, draw_sprite, visible_objects
from .objects import N_BASE, make_template
from .uavdt_geometry import _angle, _apply, _corners, _fit_sprite, _smooth, _synthetic_motion
from .uavdt_scene import (
    _camera_from_boxes,
    _Episode,
    _extend_out_of_view,
    _heading,
    _occluders,
    _paint_roads,
    _pixels_per_metre,
    _Track,
)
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


def uavdt_frames(cfg: UavdtConfig) -> tuple[UavdtClip, Iterator[SimFrame]]:
    """Prepare the clip and return it with its frame iterator."""
    clip = load_clip(cfg)
    return clip, clip.frames()


def write_uavdt_bag(cfg: UavdtConfig, out: str | Path, opts: BagOptions | None = None,
                    det: DetectorConfig | None = None) -> tuple[Path, Path]:
    """Render ``cfg`` into the bag ``out`` (images, emulated /detections, query) + its GT beside it."""
    clip = load_clip(cfg)
    return write_frames_bag(clip.frames(), clip.scenario, out, opts, det or DetectorConfig(seed=cfg.seed), clip.info)
