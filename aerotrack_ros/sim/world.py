"""The precomputed world canvas: textured ground (fields, roads, roofs, water) and occluders.

Built once per clip. ``ground`` is what lies under the objects; ``overlay`` (RGBA) holds the
occluders (tree canopies, the overpass deck) composited over the ground, alpha 255 where they hide
whatever is below.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .config import ScenarioConfig
from .paths import Path, chaikin, densify

LANE_W = 3.5  # metres
SIDEWALK_W = 2.5
SUN = np.array([0.55, 0.35])  # shadow offset per metre of height (world px per px of height)


@dataclass
class Lane:
    path: Path
    kind: str  # road | sidewalk | water
    elevated: bool = False  # drawn above the occluder overlay (overpass traffic)


@dataclass
class World:
    ground: np.ndarray  # Hw x Ww x 3 uint8 RGB
    overlay: np.ndarray  # Hw x Ww x 4 uint8: ground+occluders RGB, alpha = occluder
    lanes: list[Lane] = field(default_factory=list)
    parking: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, heading


def _noise(rng: np.random.Generator, h: int, w: int, cell: int) -> np.ndarray:
    """Smooth value noise in [-1, 1], ``cell`` px correlation length."""
    small = rng.uniform(-1, 1, (max(2, h // cell + 2), max(2, w // cell + 2))).astype(np.float32)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)


def _road_polylines(cfg: ScenarioConfig, rng: np.random.Generator, ww: int, hw: int) -> list[tuple[np.ndarray, bool]]:
    """(centre line control points, elevated) per road."""
    j = lambda s: rng.uniform(-s, s)
    roads: list[tuple[np.ndarray, bool]] = []
    xs = np.linspace(-0.1 * ww, 1.1 * ww, 7)
    if cfg.layout == "town":
        ya = 0.42 * hw
        roads.append((np.stack([xs, ya + np.array([j(0.05 * hw) for _ in xs])], 1), False))
        xb = 0.62 * ww
        roads.append((np.array([[xb + j(20), -0.1 * hw], [xb + j(30), 0.25 * hw], [xb, 0.56 * hw],
                                [0.8 * ww, 0.57 * hw + j(15)], [1.1 * ww, 0.55 * hw]]), False))
        if cfg.bridge:
            xc = 0.38 * ww
            roads.append((np.array([[xc - 0.05 * ww, -0.1 * hw], [xc, 0.42 * hw], [xc + 0.06 * ww, 1.1 * hw]]), True))
    else:  # highway: parallel roads, no level crossings
        for y in (0.40 * hw, 0.66 * hw):
            roads.append((np.stack([xs, y + np.array([j(0.02 * hw) for _ in xs])], 1), False))
    return roads


def build_world(cfg: ScenarioConfig, rng: np.random.Generator) -> World:
    ww, hw = int(cfg.width * cfg.world_scale), int(cfg.height * cfg.world_scale)
    ppm = cfg.ppm
    # -- fields ------------------------------------------------------------------------------
    palette = np.array([[86, 118, 58], [112, 132, 70], [140, 128, 84], [122, 104, 70], [96, 110, 64],
                        [150, 146, 96], [78, 96, 52]], np.float32)
    g = np.empty((hw, ww, 3), np.float32)
    g[:] = palette[0]
    for _ in range(int(ww * hw / 40000) + 8):
        cx, cy = rng.uniform(0, ww), rng.uniform(0, hw)
        sw, sh = rng.uniform(40, 220) * ppm / 5, rng.uniform(40, 220) * ppm / 5
        box = cv2.boxPoints(((cx, cy), (sw, sh), rng.uniform(0, 180))).astype(np.int32)
        col = palette[rng.integers(len(palette))] * rng.uniform(0.9, 1.1)
        cv2.fillPoly(g, [box], col.tolist())
        if rng.random() < 0.5:  # ploughed furrows
            m = np.zeros((hw, ww), np.uint8)
            cv2.fillPoly(m, [box], 1)
            ang = np.deg2rad(rng.uniform(0, 180))
            yy, xx = np.nonzero(m)
            stripes = np.sin((xx * np.cos(ang) + yy * np.sin(ang)) * (2 * np.pi / (1.6 * ppm)))
            g[yy, xx] *= (1 + 0.06 * stripes)[:, None]
    g *= (1 + 0.10 * _noise(rng, hw, ww, int(40 * ppm / 5)))[..., None]
    g *= (1 + 0.04 * _noise(rng, hw, ww, 8))[..., None]
    lanes: list[Lane] = []
    free = np.ones((hw, ww), np.uint8)  # where buildings may go
    shadow = np.zeros((hw, ww), np.float32)
    overlay_a = np.zeros((hw, ww), np.uint8)
    # -- water --------------------------------------------------------------------------------
    if cfg.water:
        xs = np.linspace(-0.1 * ww, 1.1 * ww, 6)
        river = chaikin(np.stack([xs, 0.69 * hw + rng.uniform(-0.03, 0.03, len(xs)) * hw], 1))
        width = int(22 * ppm)
        wm = np.zeros((hw, ww), np.uint8)
        cv2.polylines(wm, [river.astype(np.int32)], False, 1, width)
        bank = cv2.dilate(wm, np.ones((int(2 * ppm) | 1,) * 2, np.uint8))
        g[bank > 0] = (118, 112, 92)
        water = np.array([52, 88, 112], np.float32)
        ripple = 1 + 0.07 * _noise(rng, hw, ww, 5) + 0.05 * _noise(rng, hw, ww, 30)
        g[wm > 0] = water * ripple[wm > 0][:, None]
        free[cv2.dilate(bank, np.ones((15, 15), np.uint8)) > 0] = 0
        rp = Path(densify(river, 8))
        for off in (-6 * ppm, -2 * ppm, 2 * ppm, 6 * ppm):
            p = rp.offset(off)
            lanes.append(Lane(p if off > 0 else p.reversed(), "water"))
    # -- roads ----------------------------------------------------------------------------------
    k = cfg.lanes_per_direction
    decks: list[tuple[np.ndarray, int]] = []
    for ctrl, elevated in _road_polylines(cfg, rng, ww, hw):
        centre = Path(densify(chaikin(ctrl, 4), 6))
        half = k * LANE_W * ppm
        pts = centre.pts.astype(np.int32)
        if elevated:
            decks.append((pts, int(2 * half + 2 * ppm)))
        else:
            cv2.polylines(g, [pts], False, (150, 148, 140), int(2 * (half + SIDEWALK_W * ppm)))
            cv2.polylines(g, [pts], False, (74, 74, 76), int(2 * half))
            free_w = int(2 * (half + SIDEWALK_W * ppm) + 14 * ppm)
            cv2.polylines(free, [pts], False, 0, free_w)
            _markings(g, centre, k, ppm)
            for side in (-1, 1):
                sw = centre.offset(side * (half + SIDEWALK_W * ppm / 2))
                for o in (-0.6 * ppm, 0.6 * ppm):
                    lanes.append(Lane(sw.offset(o) if side > 0 else sw.offset(o).reversed(), "sidewalk"))
        for i in range(k):
            off = (i + 0.5) * LANE_W * ppm
            lanes.append(Lane(centre.offset(off), "road", elevated))
            lanes.append(Lane(centre.offset(-off).reversed(), "road", elevated))
    # -- buildings --------------------------------------------------------------------------------
    parking = _parking(cfg, rng, g, free, ww, hw, ppm)
    _buildings(rng, g, free, shadow, ww, hw, ppm)
    # -- occluders: trees and the overpass deck ----------------------------------------------------
    ov = g.copy()
    road_lanes = [ln for ln in lanes if ln.kind in ("road", "sidewalk") and not ln.elevated]
    for t in range(cfg.trees + cfg.roadside_trees):
        if t < cfg.roadside_trees and road_lanes:
            ln = road_lanes[rng.integers(len(road_lanes))]
            xy, _ = ln.path.at(rng.uniform(0.1, 0.9) * ln.path.length)
            x, y = float(xy[0, 0]), float(xy[0, 1])
        else:
            x, y = rng.uniform(0, ww), rng.uniform(0, hw)
        _tree(rng, ov, overlay_a, shadow, x, y, ppm)
    for pts, width in decks:
        sh = (pts + SUN * 7 * ppm).astype(np.int32)
        cv2.polylines(shadow, [sh], False, 0.55, width)
        cv2.polylines(ov, [pts], False, (168, 164, 156), width)
        cv2.polylines(overlay_a, [pts], False, 255, width)
        cv2.polylines(ov, [pts], False, (96, 96, 98), width - int(2 * ppm))
        cv2.polylines(ov, [pts], False, (190, 190, 180), max(1, int(0.25 * ppm)))
    shadow = cv2.GaussianBlur(shadow, (0, 0), max(1.0, 0.5 * ppm))
    dark = (1 - 0.5 * np.clip(shadow, 0, 1))[..., None]
    g *= dark
    ov *= dark
    g = cv2.GaussianBlur(g, (0, 0), 0.7)  # optics: UAV imagery is slightly soft
    ground = np.clip(g, 0, 255).astype(np.uint8)
    overlay = np.dstack([np.clip(ov, 0, 255).astype(np.uint8), overlay_a])
    return World(ground=ground, overlay=overlay, lanes=lanes, parking=parking)


def _markings(g: np.ndarray, centre: Path, k: int, ppm: float) -> None:
    white, thick = (215, 215, 205), max(1, round(0.18 * ppm))
    for off in (-0.15 * ppm, 0.15 * ppm) if k > 1 else (0.0,):
        cv2.polylines(g, [centre.offset(off).pts.astype(np.int32)], False, (200, 180, 90) if k > 1 else white, thick)
    dash, gap = 3 * ppm, 6 * ppm
    for i in range(1, k):
        for side in (-1, 1):
            p = centre.offset(side * i * LANE_W * ppm)
            for s in np.arange(0, p.length - dash, dash + gap):
                (a, _), (b, _) = p.at(s), p.at(s + dash)
                cv2.line(g, tuple(a[0].astype(int)), tuple(b[0].astype(int)), white, thick)
    for side in (-1, 1):
        cv2.polylines(g, [centre.offset(side * (k * LANE_W - 0.3) * ppm).pts.astype(np.int32)], False, white, thick)


def _buildings(rng: np.random.Generator, g: np.ndarray, free: np.ndarray, shadow: np.ndarray,
               ww: int, hw: int, ppm: float) -> None:
    roofs = np.array([[150, 70, 52], [120, 120, 124], [70, 70, 78], [176, 160, 140], [110, 60, 48]], np.float32)
    for _ in range(int(ww * hw / 3000)):
        cx, cy = rng.uniform(0, ww), rng.uniform(0, hw)
        w, h, ang = rng.uniform(9, 26) * ppm, rng.uniform(8, 18) * ppm, rng.uniform(0, 180)
        box = cv2.boxPoints(((cx, cy), (w, h), ang))
        bi = box.astype(np.int32)
        x0, y0 = np.clip(bi.min(0), 0, [ww - 1, hw - 1])
        x1, y1 = np.clip(bi.max(0), 0, [ww - 1, hw - 1])
        if x1 <= x0 or y1 <= y0 or not free[y0:y1 + 1, x0:x1 + 1].all():
            continue
        cv2.fillPoly(free, [bi], 0)
        height = rng.uniform(4, 12)
        cv2.fillPoly(shadow, [(box + SUN * height * ppm).astype(np.int32)], 1.0)
        col = roofs[rng.integers(len(roofs))]
        cv2.fillPoly(g, [bi], (col * 0.8).tolist())
        if rng.random() < 0.6:  # gable roof: two halves lit differently, ridge line
            a, b, c, d = box
            m1, m2 = (a + b) / 2, (c + d) / 2
            cv2.fillPoly(g, [np.array([a, m1, m2, d]).astype(np.int32)], (col * 1.05).tolist())
            cv2.line(g, tuple(m1.astype(int)), tuple(m2.astype(int)), (col * 0.6).tolist(), max(1, int(0.3 * ppm)))
        else:  # flat roof with AC units
            inner = cv2.boxPoints(((cx, cy), (w * 0.9, h * 0.9), ang)).astype(np.int32)
            cv2.fillPoly(g, [inner], (col * 1.0).tolist())
            for _ in range(rng.integers(1, 4)):
                u = cv2.boxPoints(((cx + rng.uniform(-w, w) / 4, cy + rng.uniform(-h, h) / 4),
                                   (1.5 * ppm, 1.5 * ppm), ang)).astype(np.int32)
                cv2.fillPoly(g, [u], (200, 200, 196))


def _parking(cfg: ScenarioConfig, rng: np.random.Generator, g: np.ndarray, free: np.ndarray,
             ww: int, hw: int, ppm: float) -> list[tuple[float, float, float]]:
    slots: list[tuple[float, float, float]] = []
    for r in range(cfg.parking_rows):
        y = (0.53 + 0.055 * (r % 2) if r < 2 else 0.2 + 0.055 * (r % 2)) * hw
        x0 = 0.3 * ww + rng.uniform(-20, 20)
        n = 14
        cv2.rectangle(g, (int(x0 - ppm), int(y - 3 * ppm)), (int(x0 + n * 2.8 * ppm + ppm), int(y + 3 * ppm)),
                      (88, 88, 90), -1)
        cv2.rectangle(free, (int(x0 - 5 * ppm), int(y - 8 * ppm)), (int(x0 + n * 2.8 * ppm + 5 * ppm),
                                                                    int(y + 8 * ppm)), 0, -1)
        for i in range(n):
            x = x0 + (i + 0.5) * 2.8 * ppm
            cv2.line(g, (int(x - 1.4 * ppm), int(y - 3 * ppm)), (int(x - 1.4 * ppm), int(y + 3 * ppm)),
                     (200, 200, 196), 1)
            if rng.random() < 0.85:
                slots.append((x, y, np.pi / 2 if rng.random() < 0.5 else -np.pi / 2))
    return slots


def _tree(rng: np.random.Generator, ov: np.ndarray, alpha: np.ndarray, shadow: np.ndarray,
          x: float, y: float, ppm: float) -> None:
    r0 = rng.uniform(2.5, 5.0) * ppm
    height = rng.uniform(6, 12)
    base = np.array([58, 86, 40], np.float32) * rng.uniform(0.8, 1.15)
    for _ in range(rng.integers(3, 7)):
        cx, cy = x + rng.normal(0, r0 * 0.5), y + rng.normal(0, r0 * 0.5)
        r = r0 * rng.uniform(0.5, 0.9)
        cv2.circle(shadow, (int(cx + SUN[0] * height * ppm), int(cy + SUN[1] * height * ppm)), int(r), 1.0, -1)
        cv2.circle(alpha, (int(cx), int(cy)), int(r), 255, -1)
        for layer, (dx, dy, f) in enumerate(((0, 0, 0.75), (-0.25, -0.25, 0.95), (-0.4, -0.4, 1.15))):
            rr = max(1, int(r * (1 - 0.3 * layer)))
            cv2.circle(ov, (int(cx + dx * r), int(cy + dy * r)), rr, (base * f).tolist(), -1)
    x0, x1 = int(max(0, x - 2 * r0)), int(min(ov.shape[1], x + 2 * r0))
    y0, y1 = int(max(0, y - 2 * r0)), int(min(ov.shape[0], y + 2 * r0))
    if x1 > x0 and y1 > y0:  # leaf texture
        m = alpha[y0:y1, x0:x1] > 0
        tex = 1 + 0.18 * rng.standard_normal(m.shape).astype(np.float32)
        ov[y0:y1, x0:x1][m] *= tex[m][:, None]
