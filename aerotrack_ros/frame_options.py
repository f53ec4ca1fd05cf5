"""The frame path's settings (node parameters of the same names), apart from ``frames.py`` so that the
parameter table can build its entries from them without importing the frame path."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import MAX_IMAGE_PIXELS


@dataclass
class FrameOptions:
    """Frame-path settings (node parameters of the same names; rules: ``core/fields.py``)."""

    max_image_pixels: int = spec(MAX_IMAGE_PIXELS, lo=1, hi=2**30)
    publish_overlay: bool = spec(True)
    overlay_max_rate: float = spec(5.0, lo=0.0, hi=1000.0)  # Hz of stamp time; 0 = every frame
    stamp_jump_s: float = spec(1.0, lo=0.001, hi=1e9)

    overlay_jpeg_quality: int = spec(80, lo=1, hi=100)  # ~/overlay/compressed
    annotations_simplify_px: float = spec(0.5, lo=0.0, hi=100.0)  # ~/annotations outlines

    def __post_init__(self) -> None:
        check_fields(self)

    @classmethod
    def from_settings(cls, node: dict[str, Any]) -> FrameOptions:
        return cls(**{f.name: node[f.name] for f in dataclasses.fields(cls)})
