"""Data types that flow from the camera to the publisher (one type per stage of the paper's figure)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from aerotrack_ros.core.boxes import Box, check_box
from aerotrack_ros.core.errors import ImageTooLarge, InputError

__all__ = ["LABEL_IMAGE_MAX_ID", "MAX_IMAGE_PIXELS", "Box", "CropMask", "Detection", "FrameResult", "Instance",
           "TrackState", "TrackStatus", "as_crop_mask", "check_box", "check_image", "crop_iou", "label_value"]

MAX_IMAGE_PIXELS = 4096 * 4096
LABEL_IMAGE_MAX_ID = 65535  # mono16: ids wrap around to 1 after this (0 stays background)


class TrackState(str, Enum):
    """Lifecycle state of a global track in one frame (``FrameResult.tracks``; an ``Instance`` is NEW or ACTIVE).

    NEW: issued on this frame. ACTIVE: matched in the current segment. LOST: in LIA's bank but not
    matched in the current segment (still matchable). RECOVERED: matched again on this frame after
    frames reported LOST (once; ACTIVE afterwards). ENDED: dropped by LIA (expired, or the bank was
    cleared by a new stream) — reported once, on the first frame without it; the id is never reused.
    """

    NEW = "new"
    ACTIVE = "active"
    LOST = "lost"
    RECOVERED = "recovered"
    ENDED = "ended"


def check_image(image: object, max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """Raise ``ValueError`` unless ``image`` is an RGB uint8 H x W x 3 array within the size cap."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"image must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(f"image dtype must be uint8, got {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise InputError(f"image shape must be (H, W, 3), got {image.shape}")
    if image.shape[0] * image.shape[1] > max_pixels:
        raise ImageTooLarge(f"image of {image.shape[1]}x{image.shape[0]} exceeds the cap of {max_pixels} pixels")
    return image


@dataclass(frozen=True, eq=False)
class CropMask:
    """A binary mask of an H x W image kept as its tight crop: ``crop`` (bool h x w) at column ``x0``, row ``y0``.

    Masks travel like this from the Segmenter to every encoder (RLE, label image, overlay, outlines),
    so no full-frame array is made per object. An empty mask has a 0 x 0 crop. Build with
    :meth:`from_full` or :meth:`from_crop` (they clip to the image and tighten).
    """

    x0: int
    y0: int
    crop: np.ndarray
    image_size: tuple[int, int]  # H, W
    area: int

    @classmethod
    def empty(cls, image_size: tuple[int, int]) -> CropMask:
        return cls(0, 0, np.zeros((0, 0), bool), (int(image_size[0]), int(image_size[1])), 0)

    @classmethod
    def from_crop(cls, crop: np.ndarray, x0: int, y0: int, image_size: tuple[int, int]) -> CropMask:
        """The mask whose pixels ``crop`` (bool h x w) has at (x0, y0); parts outside the image are cut."""
        h, w = int(image_size[0]), int(image_size[1])
        c = np.asarray(crop, dtype=bool)
        if c.ndim != 2:
            raise ValueError(f"mask crop must be 2-D, got shape {c.shape}")
        x0, y0 = int(x0), int(y0)
        cx0, cy0 = max(0, -x0), max(0, -y0)
        cx1, cy1 = min(c.shape[1], w - x0), min(c.shape[0], h - y0)
        if cx1 <= cx0 or cy1 <= cy0:
            return cls.empty((h, w))
        c = c[cy0:cy1, cx0:cx1]
        rows = np.flatnonzero(c.any(axis=1))
        if rows.size == 0:
            return cls.empty((h, w))
        cols = np.flatnonzero(c.any(axis=0))
        c = c[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        return cls(x0 + cx0 + int(cols[0]), y0 + cy0 + int(rows[0]), c, (h, w), int(np.count_nonzero(c)))

    @classmethod
    def from_full(cls, mask: np.ndarray) -> CropMask:
        """From a full-frame H x W bool mask."""
        m = np.asarray(mask)
        if m.ndim != 2:
            raise ValueError(f"mask must be 2-D (H, W), got shape {m.shape}")
        return cls.from_crop(m, 0, 0, m.shape)

    @property
    def box(self) -> Box | None:
        """Tight box [min x, min y, max x + 1, max y + 1] of the set pixels, ``None`` when empty."""
        if self.area == 0:
            return None
        h, w = self.crop.shape
        return (float(self.x0), float(self.y0), float(self.x0 + w), float(self.y0 + h))

    def full(self) -> np.ndarray:
        """The H x W bool mask (for APIs and tests; the hot path never needs it)."""
        out = np.zeros(self.image_size, dtype=bool)
        self.paint(out, True)
        return out

    def paint(self, target: np.ndarray, value: object) -> None:
        """``target[mask] = value`` touching only the crop's region of ``target`` (H x W [x C])."""
        if self.area:
            h, w = self.crop.shape
            target[self.y0 : self.y0 + h, self.x0 : self.x0 + w][self.crop] = value


def crop_iou(a: np.ndarray, ax: int, ay: int, area_a: int, b: np.ndarray, bx: int, by: int, area_b: int) -> float:
    """IoU of two tight bool crops of one image (``a`` at column ``ax``, row ``ay``, ``area_a`` pixels set);
    0 when they do not overlap. Only the crops' common rectangle is read."""
    x0, y0 = max(ax, bx), max(ay, by)
    x1, y1 = min(ax + a.shape[1], bx + b.shape[1]), min(ay + a.shape[0], by + b.shape[0])
    if x1 <= x0 or y1 <= y0:
        return 0.0
    inter = int(np.count_nonzero(a[y0 - ay:y1 - ay, x0 - ax:x1 - ax] & b[y0 - by:y1 - by, x0 - bx:x1 - bx]))
    return inter / float(area_a + area_b - inter)


def as_crop_mask(mask: object, image_size: tuple[int, int]) -> CropMask:
    """A Segmenter output (CropMask or full-frame bool array) as a CropMask of an H x W image."""
    if isinstance(mask, CropMask):
        if mask.image_size != tuple(image_size):
            raise ValueError(f"mask is for a {mask.image_size} image, the stream is {tuple(image_size)}")
        return mask
    m = np.asarray(mask)
    if m.shape != tuple(image_size):
        raise ValueError(f"mask shape {m.shape} differs from the image size {tuple(image_size)}")
    return CropMask.from_full(m)


@dataclass(frozen=True)
class Detection:
    """One Recognizer output: a box prompt, the matched query phrase and its confidence."""

    box: Box
    label: str
    score: float
    scored: bool = True  # score is a Recognizer confidence; False: an object the segmenter found itself (SAM3's own)


@dataclass
class Instance:
    """One instance in one frame, with its global identity."""

    global_id: int
    local_id: int
    label: str
    score: float
    mask: CropMask
    box: Box  # ValidBBox of the mask
    state: TrackState = TrackState.ACTIVE  # NEW on the frame its id is issued
    frames_seen: int = 1
    scored: bool = True  # score is a Recognizer confidence (False: segmenter-found; track score = coverage)


@dataclass(frozen=True)
class TrackStatus:
    """One global track as of one frame: its lifecycle state and what is known of it."""

    global_id: int
    state: TrackState
    label: str  # query phrase of its last instance
    score: float  # recognizer confidence of its last instance
    box: Box  # last box: LIA's reference box (the last valid box; moved with the camera under lia.camera_motion)
    frames_seen: int  # frames with a valid mask so far
    segments_since_seen: int  # 0 = matched in the current segment; k = last matched k segments ago
    last_seen_frame: int  # frame_index of its last instance
    visible: bool  # has an instance in this frame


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
    active_tracks: int = 0
    lost_tracks: int = 0
    tracks: list[TrackStatus] = field(default_factory=list)  # the bank's tracks + those ended now, by id

    def label_image(self) -> np.ndarray:
        """uint16 image, pixel = global id of the instance covering it (0 = background).

        Overlap rule: where masks overlap, the instance with the highest score wins (ties: the lower
        global id). Global ids start at 1 (LIA never issues 0); above 65535 they wrap around to 1
        (value = (id - 1) mod 65535 + 1), so a pixel value names an id only together with the
        instance list of the same frame.
        """
        out = np.zeros(self.image_size, dtype=np.uint16)
        for inst in sorted(self.instances, key=lambda i: (i.score, -i.global_id)):
            inst.mask.paint(out, label_value(inst.global_id))
        return out


def label_value(global_id: int) -> int:
    """The mono16 label-image value of a global id (wraps around after 65535, never 0)."""
    return (int(global_id) - 1) % LABEL_IMAGE_MAX_ID + 1
