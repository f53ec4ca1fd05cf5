"""Emulated onboard detector: GT visible boxes with misses, jitter, false positives, coarse labels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.types import Detection
from .config import CATEGORIES
from .generator import SimFrame

COARSE = {"car": "vehicle", "truck": "vehicle", "bus": "vehicle"}
_BASE_SCORE = {"car": 0.8, "truck": 0.72, "bus": 0.78, "person": 0.55, "bicycle": 0.5, "motorcycle": 0.58,
               "tricycle": 0.5, "boat": 0.7}


@dataclass(frozen=True)
class DetectorConfig:
    """Detector emulation; rates are probabilities per GT object (``fp_rate``: expected FPs per GT object)."""

    miss_rate: float = 0.1
    jitter: float = 1.0  # std of each box edge, px
    fp_rate: float = 0.05
    vehicle_label_rate: float = 0.2  # car/truck/bus labelled "vehicle"
    score_noise: float = 0.08
    min_visible_px: int = 6  # objects with fewer visible pixels are never detected
    seed: int = 0

    def validate(self) -> DetectorConfig:
        for name in ("miss_rate", "vehicle_label_rate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be within 0..1, got {v}")
        for name in ("jitter", "fp_rate", "score_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        return self


class DetectorEmulator:
    """Stateful (one seeded stream per clip): call once per frame, in order."""

    def __init__(self, cfg: DetectorConfig) -> None:
        self.cfg = cfg.validate()
        self.rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0xDE7]))

    def __call__(self, frame: SimFrame) -> list[Detection]:
        c, rng = self.cfg, self.rng
        h, w = frame.instance_ids.shape
        out: list[Detection] = []
        gts = [o for o in frame.objects if o.visible_px >= c.min_visible_px]
        for o in gts:
            if rng.random() < c.miss_rate:
                continue
            box = np.array(o.visible_box, np.float64) + rng.normal(0, c.jitter, 4)
            for lo, hi, lim in ((0, 2, w), (1, 3, h)):  # keep at least 1 px inside the image
                c0 = float(np.clip((box[lo] + box[hi]) / 2, 0.5, lim - 0.5))
                half = max(0.5, (box[hi] - box[lo]) / 2)
                box[lo], box[hi] = max(0.0, c0 - half), min(float(lim), c0 + half)
            label = COARSE[o.category] if o.category in COARSE and rng.random() < c.vehicle_label_rate else o.category
            score = float(np.clip(_BASE_SCORE[o.category] + rng.normal(0, c.score_noise), 0.05, 0.99))
            out.append(Detection(box=tuple(float(v) for v in box), label=label, score=score))
        for _ in range(int(rng.poisson(c.fp_rate * max(1, len(gts))))):
            bw, bh = rng.uniform(5, 30), rng.uniform(5, 30)
            x, y = rng.uniform(0, w - bw), rng.uniform(0, h - bh)
            label = CATEGORIES[int(rng.integers(len(CATEGORIES)))]
            out.append(Detection(box=(x, y, x + bw, y + bh), label=label, score=float(rng.uniform(0.1, 0.5))))
        return out
