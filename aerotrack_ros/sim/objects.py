"""Object categories at UAV scale: sizes (m), speeds (m/s), colours and top-view shape templates.

A template is 8 base vertices (ground footprint) + 4 detail quads (windows, roof, cargo box, rider)
in local metres (x forward, y right), fixed-size so that a whole frame is transformed in one call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_BASE, N_DETAIL = 8, 4
N_PTS = N_BASE + 4 * N_DETAIL


@dataclass(frozen=True)
class CategorySpec:
    length: tuple[float, float]
    width: tuple[float, float]
    height: float
    speed: tuple[float, float]
    colours: tuple[tuple[int, int, int], ...]


CAR_COLOURS = ((230, 230, 228), (190, 192, 196), (30, 30, 34), (150, 20, 24), (24, 50, 120), (110, 112, 116),
               (40, 70, 50), (200, 170, 40), (230, 230, 228), (30, 30, 34))
SHIRTS = ((200, 40, 40), (30, 60, 150), (230, 230, 220), (40, 40, 40), (220, 180, 40), (60, 130, 70))
SPECS: dict[str, CategorySpec] = {
    "car": CategorySpec((4.0, 4.9), (1.7, 1.9), 1.5, (7.0, 13.0), CAR_COLOURS),
    "truck": CategorySpec((6.5, 10.0), (2.3, 2.5), 3.2, (6.0, 10.0), ((200, 60, 40), (40, 80, 160), (220, 220, 215),
                                                                         (60, 120, 60))),
    "bus": CategorySpec((10.5, 12.5), (2.5, 2.55), 3.2, (5.0, 9.0), ((220, 200, 40), (200, 50, 40), (40, 110, 180),
                                                                      (230, 230, 230))),
    "bicycle": CategorySpec((1.7, 1.9), (0.55, 0.65), 1.6, (3.0, 5.5), SHIRTS),
    "motorcycle": CategorySpec((2.0, 2.2), (0.75, 0.85), 1.5, (7.0, 12.0), ((20, 20, 22), (160, 20, 20),
                                                                             (40, 40, 120))),
    "tricycle": CategorySpec((2.6, 3.0), (1.2, 1.4), 1.8, (3.0, 6.0), ((30, 90, 170), (200, 90, 30), (60, 130, 60))),
    "person": CategorySpec((0.5, 0.6), (0.4, 0.5), 1.7, (0.9, 1.6), SHIRTS),
    "boat": CategorySpec((6.0, 12.0), (2.2, 3.4), 1.4, (2.0, 5.0), ((235, 235, 232), (200, 60, 40), (40, 80, 140),
                                                                     (230, 200, 60))),
}
_DARK = np.array([28, 34, 44], np.float32)  # glass


def _quad(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)


def _octagon(length: float, width: float, chamfer: float) -> np.ndarray:
    a, b, c = length / 2, width / 2, chamfer
    return np.array([[a, -b + c], [a, b - c], [a - c, b], [-a + c, b], [-a, b - c], [-a, -b + c], [-a + c, -b],
                     [a - c, -b]], np.float64)


def make_template(category: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """(points N_PTS x 2 in metres, detail colours 4x3, body colour 3, height m, length m)."""
    spec = SPECS[category]
    L, W = rng.uniform(*spec.length), rng.uniform(*spec.width)
    body = np.array(spec.colours[rng.integers(len(spec.colours))], np.float32) * rng.uniform(0.9, 1.08)
    zero = _quad(0, 0, 0, 0)
    details = [zero] * N_DETAIL
    cols = np.tile(body, (N_DETAIL, 1))
    if category == "boat":
        a, b = L / 2, W / 2
        base = np.array([[a, 0], [a, 0], [0.25 * L, b], [-a, b * 0.9], [-a, b * 0.9], [-a, -b * 0.9],
                         [-a, -b * 0.9], [0.25 * L, -b]], np.float64)
        details = [_quad(-0.45 * L, 0.2 * L, -0.38 * W, 0.38 * W), _quad(-0.2 * L, 0.05 * L, -0.28 * W, 0.28 * W),
                   _quad(0.0, 0.05 * L, -0.25 * W, 0.25 * W), zero]
        cols = np.array([body * 1.1, (215, 210, 200), _DARK, body], np.float32)
    elif category in ("person", "bicycle", "motorcycle"):
        base = _octagon(L, W, 0.35 * min(L, W))
        hw = 0.22 if category == "person" else 0.2
        details = [_quad(-hw, hw, -hw, hw), zero, zero, zero]
        hair = (40, 30, 24) if category == "person" else (rng.integers(20, 230), 30, 30)
        cols = np.array([hair, body, body, body], np.float32)
        if category != "person":  # dark frame, rider torso on it
            details = [_quad(-0.3, 0.25, -W * 0.45, W * 0.45), _quad(-0.12, 0.12, -0.12, 0.12), zero, zero]
            shirt = np.array(SHIRTS[rng.integers(len(SHIRTS))], np.float32)
            cols = np.array([shirt, hair, body, body], np.float32)
            body = np.array((30, 30, 32), np.float32) if category == "bicycle" else body
    else:
        base = _octagon(L, W, 0.18 * W)
        if category == "car":
            details = [_quad(0.12 * L, 0.27 * L, -0.4 * W, 0.4 * W), _quad(-0.36 * L, -0.27 * L, -0.38 * W, 0.38 * W),
                       _quad(-0.27 * L, 0.12 * L, -0.36 * W, 0.36 * W), zero]
            cols = np.array([_DARK, _DARK, body * 1.08, body], np.float32)
        elif category == "truck":
            cargo = np.array(((225, 225, 220), (190, 160, 110), (70, 90, 140))[rng.integers(3)], np.float32)
            details = [_quad(-0.5 * L, 0.27 * L, -0.5 * W, 0.5 * W), _quad(0.38 * L, 0.47 * L, -0.42 * W, 0.42 * W),
                       _quad(-0.45 * L, 0.22 * L, -0.05 * W, 0.05 * W), zero]
            cols = np.array([cargo, _DARK, cargo * 0.85, body], np.float32)
        elif category == "bus":
            details = [_quad(-0.45 * L, 0.42 * L, 0.36 * W, 0.47 * W), _quad(-0.45 * L, 0.42 * L, -0.47 * W, -0.36 * W),
                       _quad(-0.1 * L, 0.1 * L, -0.25 * W, 0.25 * W), _quad(0.44 * L, 0.49 * L, -0.42 * W, 0.42 * W)]
            cols = np.array([_DARK, _DARK, (210, 210, 206), _DARK], np.float32)
        else:  # tricycle: canopy over the cargo bed
            details = [_quad(-0.5 * L, 0.1 * L, -0.5 * W, 0.5 * W), _quad(0.2 * L, 0.35 * L, -0.15, 0.15), zero, zero]
            cols = np.array([body * 1.1, (40, 30, 24), body, body], np.float32)
            body = np.array((70, 70, 74), np.float32)
    pts = np.vstack([base, *details])
    return pts, np.clip(cols, 0, 255), np.clip(body, 0, 255), spec.height, L
