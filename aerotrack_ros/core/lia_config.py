"""LIA's parameters (``LIAConfig``, the ``lia.*`` node parameters) and ValidBBox, the box LIA sees of a mask.

Split from core/lia.py (the association itself); both names are re-exported there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aerotrack_ros.core.boxes import Box
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import CropMask

ASSOCIATORS = ("lia", "iou_first", "greedy_iou")  # lia.method: the paper's LIA or a baseline (core/baselines.py)


@dataclass
class LIAConfig:
    """``lia.*`` parameters; defaults are the values of the paper's tables (docs/paper_fidelity.md)."""

    enabled: bool = spec(True)
    tau_life: float = spec(0.10, lo=0.0, hi=1.0)
    gamma: float = spec(2.5, lo=0.0, lo_open=True)
    rho_min: float = spec(0.30, lo=0.0, lo_open=True)
    rho_max: float = spec(4.5, lo=0.0, lo_open=True)
    t_lost: int = spec(1, lo=0)
    max_mask_area_ratio: float = spec(0.4, lo=0.0, hi=1.0, lo_open=True)
    lost_decay: float = spec(0.03, lo=0.0)
    active_bonus: float = spec(0.02, lo=0.0)
    # Beyond the paper (all off = the paper's exact LIA): see core/motion.py and docs/lia_study.md.
    method: str = spec("lia", choices=ASSOCIATORS)  # lia | iou_first (Grounded-SAM-2 rule) | greedy_iou (ByteTrack)
    camera_motion: bool = spec(False)  # warp the bank by the frame-to-frame camera motion before gating
    motion_model: bool = spec(False)  # constant-velocity Kalman prediction of every track's reference box
    motion_process_noise: float = spec(0.5, lo=0.0)  # px/frame² acceleration std of the Kalman filter
    motion_measurement_noise: float = spec(2.0, lo=0.0, lo_open=True)  # px std of an observed box centre
    gate_growth: float = spec(0.5, lo=0.0)  # motion_model: lost tracks' centre gate × (1 + gate_growth · missed)

    def __post_init__(self) -> None:
        check_fields(self, "lia.")
        if self.rho_min > self.rho_max:
            raise ValueError(f"lia.rho_min ({self.rho_min}) must not exceed lia.rho_max ({self.rho_max})")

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
