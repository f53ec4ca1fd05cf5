"""Frame generator: agents moving on the world's lanes, a moving camera, exact instance ground truth.

Per frame: warp the precomputed ground (homography of the camera), cast soft object shadows, draw
every object (footprint extruded by its height for the oblique view, details on its top face), then
the occluder overlay, which also clears the label image where it hides objects; overpass traffic is
drawn last. The label image is drawn with the same polygons as the pixels, so it is exact.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import cv2
import numpy as np

from .config import CATEGORIES, ScenarioConfig
from .objects import N_BASE, N_DETAIL, N_PTS, SPECS, make_template
from .world import SUN, Lane, World, build_world

log = logging.getLogger(__name__)
_SHIFT = 4  # sub-pixel bits for cv2.fillPoly
_ONE = 1 << _SHIFT
_MIN_GAP = {"person": 0.4, "boat": 4.0}


class SimObject(NamedTuple):
    """One visible object in one frame; ``visible_box`` = (x1, y1, x2, y2) of its visible pixels, x2/y2 exclusive."""

    track_id: int
    category: str
    visible_box: tuple[int, int, int, int]
    visible_px: int


@dataclass
class SimFrame:
    index: int
    stamp_ns: int
    image_rgb: np.ndarray  # H x W x 3 uint8
    instance_ids: np.ndarray  # H x W uint16, 0 = background
    objects: list[SimObject] = field(default_factory=list)
    homography: np.ndarray | None = None  # 3x3 world → image
    ground_px: dict[int, tuple[float, float]] = field(default_factory=dict)  # geo scenes: drawn objects' centres


@dataclass
class _Agent:
    track_id: int
    category: str
    lane: int  # index into world.lanes, -1 = parked
    s: float  # arc length, world px
    v: float  # m/s
    v_pref: float
    period: float
    phase: float
    stop_at: float  # seconds; inf = never
    stop_for: float
    pts: np.ndarray  # N_PTS x 2 metres
    cols: np.ndarray  # N_DETAIL x 3
    body: np.ndarray
    height: float
    length: float
    xy: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0


class _Scene:
    def __init__(self, cfg: ScenarioConfig) -> None:
        self.cfg = cfg
        root = np.random.SeedSequence([cfg.seed, 0xAE70])
        world_ss, agent_ss, noise_ss = root.spawn(3)
        self.rng = np.random.default_rng(agent_ss)
        self.world: World = build_world(cfg, np.random.default_rng(world_ss))
        self.noise = SensorNoise(np.random.default_rng(noise_ss), (cfg.height, cfg.width), cfg.noise_sigma)
        self.next_id = 1
        self.agents: list[_Agent] = []
        mix = [(c, w) for c, w in cfg.road_mix if w > 0]
        self.road_cats = [c for c, _ in mix]
        p = np.array([w for _, w in mix], np.float64)
        self.road_p = p / p.sum()
        self._populate()

    # -- agents ------------------------------------------------------------------------------------
    def _density(self, lane: Lane) -> float:
        if lane.kind == "road":
            return self.cfg.lane_density * (0.5 if lane.elevated else 1.0)
        if lane.kind == "sidewalk":
            return self.cfg.people_density / 2
        return 0.0

    def _category(self, lane: Lane) -> str:
        if lane.kind == "sidewalk":
            return "person"
        if lane.kind == "water":
            return "boat"
        return self.road_cats[self.rng.choice(len(self.road_cats), p=self.road_p)]

    def _spawn(self, lane_idx: int, s: float, category: str | None = None, t: float = 0.0) -> _Agent:
        lane = self.world.lanes[lane_idx] if lane_idx >= 0 else None
        cat = category or self._category(lane)  # type: ignore[arg-type]
        pts, cols, body, height, length = make_template(cat, self.rng)
        v_pref = self.rng.uniform(*SPECS[cat].speed)
        stops = lane is not None and lane.kind == "road" and self.rng.random() < self.cfg.stop_prob
        a = _Agent(self.next_id, cat, lane_idx, s, v_pref if lane_idx >= 0 else 0.0, v_pref,
                   self.rng.uniform(5, 14), self.rng.uniform(0, 2 * np.pi),
                   t + self.rng.uniform(0, self.cfg.frames / self.cfg.fps) if stops else math.inf,
                   self.rng.uniform(1.5, 5.0), pts, cols, body, height, length)
        self.next_id += 1
        if self.next_id > 65535:
            raise ValueError("more than 65535 tracks in one clip: lower the densities or the frame count")
        return a

    def _populate(self) -> None:
        ppm = self.cfg.ppm
        for i, lane in enumerate(self.world.lanes):
            if lane.kind == "water":
                continue
            n = int(self.rng.poisson(self._density(lane) * lane.path.length / ppm / 100))
            for s in np.sort(self.rng.uniform(0, lane.path.length, n))[::-1]:
                if all(abs(a.s - s) > 9 * ppm for a in self.agents if a.lane == i):
                    self.agents.append(self._spawn(i, float(s)))
        water = [i for i, ln in enumerate(self.world.lanes) if ln.kind == "water"]
        for b in range(self.cfg.boats if water else 0):
            lane = water[b % len(water)]
            self.agents.append(self._spawn(lane, float(self.rng.uniform(0.2, 0.8) * self.world.lanes[lane].path.length),
                                           "boat"))
        for x, y, h in self.world.parking:
            a = self._spawn(-1, 0.0, "car")
            self.agents.append(a)
            a.xy, a.heading = (x, y), h
        self._positions()

    def step(self, t: float) -> None:
        """Advance every agent by one frame (car following, speed changes, stops, exits, entries)."""
        ppm, dt = self.cfg.ppm, 1.0 / self.cfg.fps
        by_lane: dict[int, list[_Agent]] = {}
        for a in self.agents:
            if a.lane >= 0:
                by_lane.setdefault(a.lane, []).append(a)
        keep: list[_Agent] = [a for a in self.agents if a.lane < 0]
        for li, group in by_lane.items():
            group.sort(key=lambda a: -a.s)
            lane = self.world.lanes[li]
            leader: _Agent | None = None
            for a in group:
                target = a.v_pref * (1 + 0.25 * math.sin(2 * math.pi * t / a.period + a.phase))
                if a.stop_at <= t < a.stop_at + a.stop_for:
                    target = 0.0
                if leader is not None:
                    gap = (leader.s - a.s) / ppm - (leader.length + a.length) / 2
                    target = min(target, max(0.0, (gap - _MIN_GAP.get(a.category, 2.0)) / 1.2))
                dv = target - a.v
                a.v = max(0.0, a.v + max(-6 * dt, min(2.5 * dt, dv)))
                a.s += a.v * dt * ppm
                if a.s < lane.path.length:
                    keep.append(a)
                    leader = a
            if lane.kind != "water":  # inflow keeps the density
                rate = self._density(lane) / 100 * (sum(SPECS[c].speed[0] for c in self.road_cats) / len(self.road_cats)
                                                     if lane.kind == "road" else 1.2)
                last = min((a.s for a in group if a.s < lane.path.length), default=math.inf)
                if self.rng.random() < rate * dt and last > 10 * ppm:
                    keep.append(self._spawn(li, 0.0, t=t))
        for li, lane in enumerate(self.world.lanes):  # lanes that had no agent at all
            dens = self._density(lane)
            if li not in by_lane and lane.kind != "water" and dens > 0 and self.rng.random() < dens / 100 * 8 * dt:
                keep.append(self._spawn(li, 0.0, t=t))
        self.agents = keep
        self._positions()

    def _positions(self) -> None:
        by_lane: dict[int, list[_Agent]] = {}
        for a in self.agents:
            if a.lane >= 0:
                by_lane.setdefault(a.lane, []).append(a)
        for li, group in by_lane.items():
            xy, hd = self.world.lanes[li].path.at(np.array([a.s for a in group]))
            for a, p, h in zip(group, xy, hd, strict=True):
                a.xy, a.heading = (float(p[0]), float(p[1])), float(h)

    # -- camera -----------------------------------------------------------------------------------
    def homography(self, k: int) -> np.ndarray:
        cfg = self.cfg
        n = max(1, cfg.frames - 1)
        u = k / n
        hw, ww = self.world.ground.shape[:2]
        if cfg.geo is not None:  # the exact pinhole view (sim/geo_camera.py)
            return cfg.geo.homography(k / cfg.fps, n / cfg.fps, u, (ww, hw), cfg.ppm, (cfg.width, cfg.height))
        pan = np.array(cfg.pan_px) * n
        c = np.array([ww / 2, hw / 2]) + pan * (u - 0.5) + 2.0 * np.array([math.sin(k / 23), math.cos(k / 31)])
        th = math.radians(cfg.rotation_deg) * (u - 0.5)
        z = cfg.zoom[0] + (cfg.zoom[1] - cfg.zoom[0]) * (1 - math.cos(math.pi * u)) / 2
        ct, st = math.cos(th), math.sin(th)
        w2, h2 = cfg.width / 2, cfg.height / 2
        s = np.array([[z * ct, z * st, 0], [-z * st, z * ct, 0], [0, 0, 1]])
        s[:2, 2] = -s[:2, :2] @ c + [w2, h2]
        tilt = math.radians(cfg.tilt_deg)
        q = -2 * 0.25 * math.sin(tilt) / cfg.height
        p = np.array([[1, 0, 0], [0, math.cos(tilt) ** 0.5, 0], [0, q, 1]])
        tc, tci = np.eye(3), np.eye(3)
        tc[:2, 2], tci[:2, 2] = [w2, h2], [-w2, -h2]
        return tc @ p @ tci @ s


class SensorNoise:
    """Additive Gaussian sensor noise: a few precomputed fields, one drawn per frame (cheap, seeded)."""

    def __init__(self, rng: np.random.Generator, size: tuple[int, int], sigma: float, fields: int = 6) -> None:
        shape = (size[0], size[1], 3)
        self.rng = rng
        self.fields = [(np.clip(rng.normal(0, sigma, shape), 0, 255).astype(np.uint8),
                        np.clip(-rng.normal(0, sigma, shape), 0, 255).astype(np.uint8))
                       for _ in range(fields)] if sigma > 0 else []

    def __call__(self, img: np.ndarray) -> np.ndarray:
        if not self.fields:
            return img
        pos, neg = self.fields[int(self.rng.integers(len(self.fields)))]
        return cv2.subtract(cv2.add(img, pos), neg)


def render(scene: _Scene, k: int) -> SimFrame:
    cfg = scene.cfg
    w, h = cfg.width, cfg.height
    hm = scene.homography(k)
    img = cv2.warpPerspective(scene.world.ground, hm, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    ov = cv2.warpPerspective(scene.world.overlay, hm, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    occ = ov[:, :, 3] >= 128
    labels = np.zeros((h, w), np.uint16)
    agents = scene.agents
    if agents:
        ppm = cfg.ppm
        n = len(agents)
        local = np.stack([a.pts for a in agents]) * ppm  # n x N_PTS x 2 world px
        hd = np.array([a.heading for a in agents])
        cs, sn = np.cos(hd)[:, None], np.sin(hd)[:, None]
        ctr = np.array([a.xy for a in agents])[:, None, :]
        wx = ctr[..., 0] + cs * local[..., 0] - sn * local[..., 1]
        wy = ctr[..., 1] + sn * local[..., 0] + cs * local[..., 1]
        world_pts = np.stack([wx, wy], -1)
        heights = np.array([a.height for a in agents])
        shadow_pts = world_pts[:, :N_BASE] + SUN * (heights * ppm)[:, None, None]
        probe = np.concatenate([ctr, ctr + [[ppm, 0.0]]], 1)
        allp = np.concatenate([world_pts, shadow_pts, probe], 1).reshape(-1, 1, 2)
        ip = cv2.perspectiveTransform(allp, hm).reshape(n, N_PTS + N_BASE + 2, 2)
        scale = np.hypot(*(ip[:, -1] - ip[:, -2]).T)  # image px per metre
        up = np.zeros((n, 1, 2))
        up[:, 0, 1] = -heights * scale * math.sin(math.radians(cfg.tilt_deg)) * 0.8
        img_pts = ip[:, :N_PTS]
        lo, hi = img_pts[:, :N_BASE].min(1) + np.minimum(up[:, 0], 0), img_pts[:, :N_BASE].max(1)
        vis = (hi[:, 0] > -2) & (hi[:, 1] > -2) & (lo[:, 0] < w + 2) & (lo[:, 1] < h + 2)
        order = [i for i in np.argsort([a.height for a in agents], kind="stable") if vis[i]]
        ground_first = [i for i in order if agents[i].lane < 0 or not scene.world.lanes[agents[i].lane].elevated]
        elevated = [i for i in order if i not in set(ground_first)]
        img = apply_shadows(img, [np.concatenate([img_pts[i, :N_BASE], ip[i, N_PTS:N_PTS + N_BASE]])
                                  for i in ground_first], max(0.6, 0.25 * ppm))
        rois: dict[int, tuple[int, int, int, int]] = {}
        for i in ground_first:
            rois[i] = draw_sprite(img, labels, agents[i], img_pts[i], up[i])
        np.copyto(img, ov[:, :, :3], where=occ[..., None])
        labels[occ] = 0
        for i in elevated:
            rois[i] = draw_sprite(img, labels, agents[i], img_pts[i], up[i])
        objects = visible_objects(labels, [(agents[i].track_id, agents[i].category, roi) for i, roi in rois.items()])
    else:
        np.copyto(img, ov[:, :, :3], where=occ[..., None])
        objects = []
    img = scene.noise(img)
    stamp = cfg.start_ns + round(k * 1e9 / cfg.fps)
    ground = {agents[i].track_id: agents[i].xy for i in rois} if agents and cfg.geo is not None else {}
    return SimFrame(k, stamp, img, labels, objects, hm, ground)


def apply_shadows(img: np.ndarray, outlines: list[np.ndarray], sigma: float) -> np.ndarray:
    """Darken ``img`` under the convex hulls of ``outlines`` (each K x 2 image px) by up to 50 %, soft edges."""
    if not outlines:
        return img
    h, w = img.shape[:2]
    shadow = np.zeros((h, w), np.uint8)
    polys = [np.round(cv2.convexHull(o.astype(np.float32)) * _ONE).astype(np.int32) for o in outlines]
    cv2.fillPoly(shadow, polys, 255, cv2.LINE_8, _SHIFT)
    shadow = cv2.GaussianBlur(shadow, (0, 0), sigma)
    factor = cv2.cvtColor(255 - (shadow >> 1), cv2.COLOR_GRAY2RGB)
    return cv2.multiply(img, factor, scale=1 / 255)


class Sprite(Protocol):
    """What :func:`draw_sprite` needs of an object: its label value and colours (see objects.make_template)."""

    track_id: int
    body: np.ndarray
    cols: np.ndarray


def draw_sprite(img: np.ndarray, labels: np.ndarray, a: Sprite, pts: np.ndarray,
                up: np.ndarray) -> tuple[int, int, int, int]:
    """Draw one object: image-space template points ``pts`` (N_PTS x 2) extruded by ``up`` (1 x 2, the
    top face's offset); writes ``a.track_id`` into ``labels`` with the same polygon. Returns its ROI."""
    base = pts[:N_BASE]
    top = base + up
    sil = cv2.convexHull(np.concatenate([base, top]).astype(np.float32)).reshape(-1, 2)
    si = np.round(sil * _ONE).astype(np.int32)
    cv2.fillPoly(labels, [si], a.track_id, cv2.LINE_8, _SHIFT)
    cv2.fillPoly(img, [si], (a.body * 0.62).tolist(), cv2.LINE_8, _SHIFT)
    cv2.fillPoly(img, [np.round(top * _ONE).astype(np.int32)], a.body.tolist(), cv2.LINE_8, _SHIFT)
    for d in range(N_DETAIL):
        q = pts[N_BASE + 4 * d: N_BASE + 4 * d + 4]
        if np.ptp(q[:, 0]) + np.ptp(q[:, 1]) < 0.05:
            continue
        cv2.fillPoly(img, [np.round((q + up) * _ONE).astype(np.int32)], a.cols[d].tolist(), cv2.LINE_8, _SHIFT)
    x0, y0 = np.floor(sil.min(0)).astype(int) - 1
    x1, y1 = np.ceil(sil.max(0)).astype(int) + 2
    return int(x0), int(y0), int(x1), int(y1)


def visible_objects(labels: np.ndarray, drawn: list[tuple[int, str, tuple[int, int, int, int]]]) -> list[SimObject]:
    """SimObjects of the drawn ``(track_id, category, roi)`` that kept pixels in ``labels``, by track id."""
    h, w = labels.shape
    if not drawn:
        return []
    counts = np.bincount(labels.ravel(), minlength=max(t for t, _, _ in drawn) + 1)
    out = []
    for tid, cat, (x0, y0, x1, y1) in drawn:
        px = int(counts[tid])
        if px == 0:
            continue
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        m = labels[y0:y1, x0:x1] == tid
        cols, rows = np.flatnonzero(m.any(0)), np.flatnonzero(m.any(1))
        out.append(SimObject(tid, cat, (x0 + int(cols[0]), y0 + int(rows[0]), x0 + int(cols[-1]) + 1,
                                        y0 + int(rows[-1]) + 1), px))
    out.sort(key=lambda o: o.track_id)
    return out


def generate(scenario: ScenarioConfig) -> Iterator[SimFrame]:
    """Yield ``scenario.frames`` frames; deterministic in (config, seed)."""
    cfg = scenario.validate()
    scene = _Scene(cfg)
    for k in range(cfg.frames):
        if k:
            scene.step(k / cfg.fps)
        yield render(scene, k)


__all__ = ["CATEGORIES", "SensorNoise", "SimFrame", "SimObject", "apply_shadows", "draw_sprite", "generate", "visible_objects"]
