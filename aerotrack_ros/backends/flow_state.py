"""State of the flow segmenter: its parameters, one live object, and the small mask helpers both halves use."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from aerotrack_ros.backends.flow_kernels import ncc_template
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import crop_iou

_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}
_MASK_METHODS = ("grabcut", "color", "box")
_REFINE = ("grabcut", "none")

# Fixed tracking constants: once config fields (segmenter.<name>) that no preset, test or recipe set; the
# former parameters stay accepted (ignored, a WARN) for one release: FlowSegmenter.removed_fields.
MIN_FILL = 0.3  # model mask must cover at least this fraction of the box, else ellipse
MAX_GROWTH = 2.0  # area changing by more than this factor in one frame → the object ends
MIN_INSIDE = 0.5  # fraction of the (unclipped) object box inside the image, else it ends
SEARCH_PX = 4  # template-match search radius around the flow prediction
MATCH_MIN = 0.5  # template-match peak (normalised correlation) below this → median flow
MATCH_CORE = 0.1  # match weights: the mask eroded by this fraction of its smaller side
MATCH_PRIOR = 0.25  # NCC penalty at SEARCH_PX from the prediction (quadratic)
MAX_ACCEL_PX = 1.0  # own-motion change accepted from one match (px/frame²)
REL_DECAY = 0.95  # own-motion factor per frame without a confident match
REL_GAIN = 0.5  # own-motion smoothing: share of a confident match's correction taken
TEMPLATE_RATE = 0.2  # confident match: blend the appearance patch this far to the new one
TEMPLATE_MIN = 0.7  # ... when its peak is at least this
TEMPLATE_MIN_AREA = 0  # ... and the object has at least this many pixels
COLOR_TOL = 0.5  # max colour drift as a fraction of the keyframe object/background contrast
COLOR_TOL_MIN = 12.0  # colour drift bounds (RGB L2, 0..255 units)
COLOR_TOL_MAX = 45.0
COLOR_LOCKED = 1.3  # drift tolerance factor while the appearance match is confident
COLOR_HARD = 1.5  # one frame over this many times the tolerance ends the object
REMOVED_FIELDS: dict[str, object] = {
    "min_fill": MIN_FILL, "max_growth": MAX_GROWTH, "min_inside": MIN_INSIDE, "search_px": SEARCH_PX,
    "match_min": MATCH_MIN, "match_core": MATCH_CORE, "match_prior": MATCH_PRIOR, "max_accel_px": MAX_ACCEL_PX,
    "rel_decay": REL_DECAY, "rel_gain": REL_GAIN, "template_rate": TEMPLATE_RATE, "template_min": TEMPLATE_MIN,
    "template_min_area": TEMPLATE_MIN_AREA, "color_tol": COLOR_TOL, "color_tol_min": COLOR_TOL_MIN,
    "color_tol_max": COLOR_TOL_MAX, "color_locked": COLOR_LOCKED, "color_hard": COLOR_HARD,
}


@dataclass
class FlowSegmenterConfig:
    """Parameters (ROS params ``segmenter.<name>``; rules: ``core/fields.py``)."""

    flow_preset: str = spec("ultrafast", choices=tuple(_PRESETS))  # DIS preset: ultrafast | fast | medium
    flow_scale: float = spec(1.0, lo=0.0, hi=1.0, lo_open=True)  # flow computed on the image resized by this factor
    mask_method: str = spec("color", choices=_MASK_METHODS)  # keyframe box → mask (color: best on the bundled bags)
    color_ratio: float = spec(3.0, lo=0.0, lo_open=True)  # colour mask: in-box / ring colour frequency for foreground
    grabcut_iters: int = spec(2, lo=0)  # GrabCut iterations (on the padded ROI only)
    refine: str = spec("grabcut", choices=_REFINE)  # colour mask → GrabCut seeded by it (grabcut) or kept (none)
    refine_pad: float = spec(0.25, lo=0.0)  # GrabCut refinement ROI: the box padded by this fraction of its size
    roi_pad: float = spec(0.5, lo=0.0)  # keyframe ROI padding around the box, fraction of the box size
    tiny_px: int = spec(10, lo=0)  # boxes with a side below this get the inscribed ellipse, no colour model
    mask_nms_iou: float = spec(1.0, lo=0.0, hi=1.0)  # greedy mask-NMS by prompt score on the keyframe (1.0 = off)
    min_area_px: int = spec(4, lo=0)  # mask area below this → the object ends
    rigid_area_px: int = spec(1600, lo=0)  # masks smaller than this move rigidly (shape kept), larger are warped
    color_strikes: int = spec(2, lo=1)  # consecutive frames over the colour tolerance that end the object
    camera_warp: bool = spec(False)  # rigid masks follow the image's rotation and scale (similarity fitted to the flow)
    warp_min: float = spec(0.02, lo=0.0)  # ... once the accumulated scale change or rotation (rad) exceeds this
    hide_frames: int = spec(12, lo=0)  # colour over the tolerance: the mask is withheld (hidden, coasting on the
    # object's own motion) and comes back where the colour matches again; ends after this many hidden frames
    # (0: ends by strikes)
    trim_bg: bool = spec(True)  # published masks drop the pixels whose colour the keyframe saw on the background, not
    # on the object (occluder over it, mask slipped onto the road); the tracked template is kept whole

    def __post_init__(self) -> None:
        check_fields(self, "segmenter.")


@dataclass(eq=False)
class _Object:
    """One live object: tight ROI mask at integer origin (x0, y0) plus its motion/appearance state."""

    local_id: int
    x0: int
    y0: int
    mask: np.ndarray  # bool, tight crop, read-only (handed out in CropMasks)
    area: int
    ext: np.ndarray  # float [x1, y1, x2, y2]: unclipped box estimate (may leave the image)
    color: np.ndarray  # keyframe mean RGB under the mask
    tol: float  # allowed colour drift
    vel: np.ndarray  # last displacement (dx, dy)
    rel: np.ndarray  # last displacement relative to the median flow under the object (own motion)
    rigid: bool
    pos: np.ndarray  # float origin of the rigid template (rigid objects)
    template: np.ndarray  # bool, keyframe mask (rigid objects)
    patch: np.ndarray  # float32 gray keyframe patch: template box + 1 px (appearance anchor)
    weights: np.ndarray  # float32 {0, 1}: template mask (dilated by 1 px for flat objects: outline)
    strikes: int = 0  # consecutive frames with the colour over the tolerance
    hidden: int = 0  # consecutive frames withheld (the colour under the mask is no longer the object's)
    scale: float = 1.0  # image scale change since the keyframe (camera similarity, rigid objects)
    angle: float = 0.0  # image rotation since the keyframe, radians
    fg_bins: np.ndarray | None = None  # bool (512,): colour bins (8 per channel) seen on the object, not the
    # background, at the keyframe (None: the colours do not tell them apart; no trimming)
    shown: object = None  # the published CropMask when trimming changed it this frame (None: ``mask`` itself)
    # caches: pixel rows/cols of `mask` and of `template`, the matching template of `patch`
    ys: np.ndarray = field(init=False, repr=False)
    xs: np.ndarray = field(init=False, repr=False)
    t_ys: np.ndarray = field(init=False, repr=False)
    t_xs: np.ndarray = field(init=False, repr=False)
    ncc: tuple[np.ndarray, float, float] | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.mask.flags.writeable = False
        self.t_ys, self.t_xs = np.nonzero(self.template)
        self.ys, self.xs = self.t_ys, self.t_xs
        self.ncc = ncc_template(self.patch, self.weights)

    def set_patch(self, patch: np.ndarray) -> None:
        self.patch = patch
        self.ncc = ncc_template(patch, self.weights)


def color_bins(rgb: np.ndarray) -> np.ndarray:
    """Colour bin (0..511, 8 levels per channel) of each uint8 RGB pixel of ``rgb`` (..., 3)."""
    q = (rgb >> 5).astype(np.int32)
    return (q[..., 0] << 6) | (q[..., 1] << 3) | q[..., 2]


def object_bins(roi: np.ndarray, mask: np.ndarray, ring: np.ndarray, min_own: float = 0.9) -> np.ndarray | None:
    """Bins that are the object's at the keyframe: seen under ``mask`` (or next to such a bin, so that a
    shade across a bin edge stays the object's) at least as often, by share, as in the background ``ring``.
    None when they would keep under ``min_own`` of the mask's own pixels (colours shared with the road)."""
    if not ring.any() or not mask.any():
        return None
    bins = color_bins(roi)
    b_in = bins[mask]
    h_in = np.bincount(b_in, minlength=512).reshape(8, 8, 8) / float(b_in.size)
    h_out = np.bincount(bins[ring], minlength=512).reshape(8, 8, 8) / float(np.count_nonzero(ring))
    near = np.pad(h_in, 1)  # max over the 3 x 3 x 3 bin neighbourhood, one axis at a time
    near = np.maximum(np.maximum(near[:-2], near[1:-1]), near[2:])
    near = np.maximum(np.maximum(near[:, :-2], near[:, 1:-1]), near[:, 2:])
    near = np.maximum(np.maximum(near[:, :, :-2], near[:, :, 1:-1]), near[:, :, 2:])
    lut = ((near > 0) & (near >= h_out)).reshape(512)
    if np.count_nonzero(lut[b_in]) < min_own * b_in.size:
        return None
    return lut


def _ellipse(h: int, w: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    cy, cx = (h - 1) / 2.0, (w - 1) / 2.0
    ry, rx = max(h / 2.0, 0.5), max(w / 2.0, 0.5)
    return ((yy - cy) / ry) ** 2 + ((xx - cx) / rx) ** 2 <= 1.0


def _largest_filled(fg: np.ndarray) -> np.ndarray:
    """Largest external contour of ``fg``, filled (drops specks, fills holes)."""
    contours, _ = cv2.findContours(fg.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = np.zeros(fg.shape, np.uint8)
    if contours:
        best = max(contours, key=cv2.contourArea)
        cv2.drawContours(out, [best], -1, 1, thickness=cv2.FILLED)
    return out.astype(bool)


def _tight(mask: np.ndarray, x0: int, y0: int) -> tuple[np.ndarray, int, int] | None:
    """Crop ``mask`` to its bounding box; None when empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    return mask[r0:r1, c0:c1], x0 + int(c0), y0 + int(r0)


def _mask_iou(a: _Object, b: _Object) -> float:
    return crop_iou(a.mask, a.x0, a.y0, a.area, b.mask, b.x0, b.y0, b.area)


def _with_pixels(tight: tuple[np.ndarray, int, int] | None) -> tuple | None:
    """(mask, x0, y0) → (own read-only mask, x0, y0, area, rows, cols); None stays None."""
    if tight is None:
        return None
    m, x0, y0 = tight
    m = m.copy()
    m.flags.writeable = False
    ys, xs = np.nonzero(m)
    return m, x0, y0, int(ys.size), ys, xs
