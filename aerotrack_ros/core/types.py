"""Data types that flow from the camera to the publisher (one type per stage of the paper's figure)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

Box = tuple[float, float, float, float]  # x1, y1, x2, y2 in pixels, continuous coordinates
MAX_IMAGE_PIXELS = 4096 * 4096


class LifecycleState(str, Enum):
    """Lifecycle of a global track as published: first frame, seen, or carried while unobserved."""

    NEW = "new"
    ACTIVE = "active"
    LOST = "lost"


def check_box(box: Box, image_size: tuple[int, int] | None = None, name: str = "box") -> Box:
    """Return ``box`` as floats or raise ``ValueError`` naming the offending value.

    Rejects NaN/inf, inverted or zero-area boxes and, with ``image_size`` (H, W), boxes that lie
    entirely outside the image.
    """
    if len(box) != 4:
        raise ValueError(f"{name} must have 4 values (x1, y1, x2, y2), got {box!r}")
    x1, y1, x2, y2 = (float(v) for v in box)
    if not all(math.isfinite(v) for v in (x1, y1, x2, y2)):
        raise ValueError(f"{name} has a non-finite coordinate: {box!r}")
    if x2 <= x1 or y2 <= y1:
        raise ValueError(f"{name} is inverted or has zero area (need x2 > x1, y2 > y1): {box!r}")
    if image_size is not None:
        h, w = image_size
        if x2 <= 0 or y2 <= 0 or x1 >= w or y1 >= h:
            raise ValueError(f"{name} {box!r} lies outside the {w}x{h} image")
    return (x1, y1, x2, y2)


def check_image(image: object, max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """Raise ``ValueError`` unless ``image`` is an RGB uint8 H x W x 3 array within the size cap."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"image must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise ValueError(f"image dtype must be uint8, got {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"image shape must be (H, W, 3), got {image.shape}")
    if image.shape[0] * image.shape[1] > max_pixels:
        raise ValueError(f"image of {image.shape[1]}x{image.shape[0]} exceeds the cap of {max_pixels} pixels")
    return image


@dataclass(frozen=True)
class Detection:
    """One Recognizer output: a box prompt, the matched query phrase and its confidence."""

    box: Box
    label: str
    score: float


@dataclass
class Instance:
    """One instance in one frame, with its global identity."""

    global_id: int
    local_id: int
    label: str
    score: float
    mask: np.ndarray  # bool, H x W
    box: Box  # ValidBBox of the mask
    state: LifecycleState = LifecycleState.ACTIVE
    frames_seen: int = 1


@dataclass
class FrameResult:
    """Everything the engine knows about one input frame; every pushed frame yields one."""

    frame_index: int
    stamp: int  # nanoseconds, copied from the source image
    frame_id: str
    image_size: tuple[int, int]  # H, W
    keyframe: bool
    segment_index: int
    instances: list[Instance] = field(default_factory=list)
    lost_tracks: int = 0

    def label_image(self) -> np.ndarray:
        """uint16 image, pixel = global id of the instance covering it (0 = background).

        Global ids start at 1 (LIA never issues 0); later instances overwrite earlier ones where
        masks overlap; ids above 65535 saturate.
        """
        h, w = self.image_size
        out = np.zeros((h, w), dtype=np.uint16)
        for inst in self.instances:
            out[inst.mask] = min(inst.global_id, 65535)
        return out
