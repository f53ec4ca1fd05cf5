"""LIA's parameters (``LIAConfig``, the ``lia.*`` node parameters) and ValidBBox, the box LIA sees of a mask.

Split from core/lia.py (the association itself); both names are re-exported there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aerotrack_ros.core.boxes import Box
from aerotrack_ros.core.types import CropMask

ASSOCIATORS = ("lia", "iou_first", "greedy_iou")  # lia.method: the paper's LIA or a baseline (core/baselines.py)


@dataclass
class LIAConfig:
    """``lia.*`` parameters; defaults are the values of the paper's tables (docs/paper_fidelity.md)."""

    enabled: bool = True
    tau_life: float = 0.10
    gamma: float = 2.5
    rho_min: float = 0.30
    rho_max: float = 4.5
    t_lost: int = 1
    max_mask_area_ratio: float = 0.4
    lost_decay: float = 0.03
    active_bonus: float = 0.02
    # Beyond the paper (all off = the paper's exact LIA): see core/motion.py and docs/lia_study.md.
    method: str = "lia"  # lia | iou_first (Grounded-SAM-2 continuous-id rule) | greedy_iou (ByteTrack-style)
    camera_motion: bool = False  # warp the bank by the frame-to-frame camera motion before gating
    motion_model: bool = False  # constant-velocity Kalman prediction of every track's reference box
    motion_process_noise: float = 0.5  # px/frame² acceleration std of the Kalman filter
    motion_measurement_noise: float = 2.0  # px std of an observed box centre
    gate_growth: float = 0.5  # motion_model: lost tracks' centre gate × (1 + gate_growth · missed)

    def __post_init__(self) -> None:
        for name in ("enabled", "camera_motion", "motion_model"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"lia.{name} must be true or false, got {getattr(self, name)!r}")

        def finite(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"lia.{name} must be a finite number, got {v!r}")
            return float(v)

        if not 0.0 <= finite("tau_life") <= 1.0:
            raise ValueError(f"lia.tau_life must be in [0, 1], got {self.tau_life!r}")
        if finite("gamma") <= 0:
            raise ValueError(f"lia.gamma must be > 0, got {self.gamma!r}")
        if finite("rho_min") <= 0 or finite("rho_max") <= 0:
            raise ValueError(f"lia.rho_min and lia.rho_max must be > 0, got {self.rho_min!r}, {self.rho_max!r}")
        if self.rho_min > self.rho_max:
            raise ValueError(f"lia.rho_min ({self.rho_min}) must not exceed lia.rho_max ({self.rho_max})")
        if isinstance(self.t_lost, bool) or not isinstance(self.t_lost, int) or self.t_lost < 0:
            raise ValueError(f"lia.t_lost must be an integer >= 0, got {self.t_lost!r}")
        if not 0.0 < finite("max_mask_area_ratio") <= 1.0:
            raise ValueError(f"lia.max_mask_area_ratio must be in (0, 1], got {self.max_mask_area_ratio!r}")
        if finite("lost_decay") < 0 or finite("active_bonus") < 0:
            raise ValueError("lia.lost_decay and lia.active_bonus must be >= 0")
        if self.method not in ASSOCIATORS:
            raise ValueError(f"lia.method must be one of {', '.join(ASSOCIATORS)}, got {self.method!r}")
        if finite("motion_process_noise") < 0 or finite("motion_measurement_noise") <= 0 or finite("gate_growth") < 0:
            raise ValueError("lia.motion_process_noise and lia.gate_growth must be >= 0, "
                             "lia.motion_measurement_noise > 0")

    @classmethod
    def code_defaults(cls, **overrides: object) -> LIAConfig:
        """The released code's own defaults (tau 0.45, rho 0.35–2.8, T_lost 2, area cap 0.5)."""
        values: dict = {
            "tau_life": 0.45, "gamma": 2.5, "rho_min": 0.35, "rho_max": 2.8, "t_lost": 2, "max_mask_area_ratio": 0.5,
        }
        values.update(overrides)
        return cls(**values)


def valid_bbox(mask: np.ndarray | CropMask, max_mask_area_ratio: float) -> Box | None:
    """ValidBBox: box of a mask, or ``None`` for an empty or over-large mask (pixel or box area).

    ``mask``: a :class:`CropMask` (the engine's form: no pixel scan) or a full-frame H x W bool array.
    """
    if isinstance(mask, CropMask):
        h, w = mask.image_size
        box = mask.box
        if box is None or max((box[2] - box[0]) * (box[3] - box[1]), mask.area) > max_mask_area_ratio * h * w:
            return None
        return box
    h, w = mask.shape
    cap = max_mask_area_ratio * h * w
    cols = np.flatnonzero(mask.any(axis=0))
    if cols.size == 0:
        return None
    rows = np.flatnonzero(mask[:, cols[0] : cols[-1] + 1].any(axis=1))
    box = (float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))
    if (box[2] - box[0]) * (box[3] - box[1]) > cap or np.count_nonzero(mask) > cap:
        return None
    return box
