"""Embedded CPU promptable video segmenter: box → mask on the keyframe, DIS optical flow propagation.

The keyframe turns each box prompt into a mask with a colour model or GrabCut on a padded ROI
(tiny boxes become the inscribed ellipse). Every later frame computes ONE dense DIS flow field
(current → previous, grayscale, optionally downscaled) and moves each object's mask with it:
small objects move rigidly by their median flow (so their shape never erodes), larger ones are
warped with ``cv2.remap`` on their ROI. An object ends when its mask vanishes or explodes, when it
leaves the image, or when the colour under its mask no longer matches its keyframe colour
(occluded / gone). State is the previous grayscale frame plus the current ROI masks only.

Propagation is batched: the median flow, the appearance match's normalisation and peak search,
the motion update and the colour check run once per frame over all objects (flow_kernels.py),
with the same results as object by object. Masks are returned as :class:`CropMask` (tight crop +
origin, read-only arrays the segmenter never changes), so no full-frame array is made per object.
The segmenter may be driven from any one thread at a time (a lock serialises its methods).
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from aerotrack_ros.backends.flow_kernels import (
    masked_ncc_maps,
    ncc_template,
    segment_means,
    segment_medians,
    subpixel_peaks,
)
from aerotrack_ros.core.types import CropMask, Detection, check_box, check_image

log = logging.getLogger(__name__)

_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}
_MASK_METHODS = ("grabcut", "color", "box")
_REFINE = ("grabcut", "none")


def _seed_grabcut() -> None:
    """GrabCut starts its colour mixtures with k-means++ on OpenCV's per-thread RNG, whose state carries
    over from call to call: reseed before each call, so a mask depends only on its own ROI (the same bytes
    whichever thread runs it and whatever ran before)."""
    cv2.setRNGSeed(0x5EED)


@dataclass
class FlowSegmenterConfig:
    """Parameters (ROS params ``segmenter.<name>``)."""

    flow_preset: str = "ultrafast"  # DIS preset: ultrafast | fast | medium
    flow_scale: float = 1.0  # flow computed on the image resized by this factor (0 < s <= 1)
    mask_method: str = "color"  # keyframe box → mask: color | grabcut | box (color: best on the bundled bags)
    color_ratio: float = 3.0  # colour mask: in-box / ring colour frequency needed for foreground
    grabcut_iters: int = 2  # GrabCut iterations (on the padded ROI only)
    refine: str = "grabcut"  # colour mask → GrabCut seeded by it (grabcut) or kept as it is (none)
    refine_pad: float = 0.25  # GrabCut refinement ROI: the box padded by this fraction of its size (>= 3 px)
    roi_pad: float = 0.5  # keyframe ROI padding around the box, fraction of the box size
    tiny_px: int = 10  # boxes with a side below this get the inscribed ellipse, no colour model
    min_fill: float = 0.3  # model mask must cover at least this fraction of the box, else ellipse
    mask_nms_iou: float = 1.0  # greedy mask-NMS by prompt score on the keyframe (1.0 = off)
    min_area_px: int = 4  # mask area below this → the object ends
    max_growth: float = 2.0  # area changing by more than this factor in one frame → the object ends
    min_inside: float = 0.5  # fraction of the (unclipped) object box inside the image, else it ends
    rigid_area_px: int = 1600  # masks smaller than this move rigidly (shape kept), larger are warped
    search_px: int = 4  # template-match search radius around the flow prediction (0 = flow only)
    match_min: float = 0.5  # template-match peak (normalised correlation) below this → median flow
    match_core: float = 0.1  # match weights: the mask eroded by this fraction of its smaller side
    match_prior: float = 0.25  # NCC penalty at search_px from the prediction (quadratic; 0 = none)
    max_accel_px: float = 1.0  # own-motion change accepted from one match (px/frame²)
    rel_decay: float = 0.95  # own-motion factor per frame without a confident match
    rel_gain: float = 0.5  # own-motion smoothing: share of a confident match's correction taken
    template_rate: float = 0.2  # confident match: blend the appearance patch this far to the new one
    template_min: float = 0.7  # ... when its peak is at least this
    template_min_area: int = 0  # ... and the object has at least this many pixels
    color_tol: float = 0.5  # max colour drift as a fraction of the keyframe object/background contrast
    color_tol_min: float = 12.0  # colour drift bounds (RGB L2, 0..255 units)
    color_tol_max: float = 45.0
    color_locked: float = 1.3  # drift tolerance factor while the appearance match is confident
    color_strikes: int = 2  # consecutive frames over the tolerance that end the object ...
    color_hard: float = 1.5  # ... or one frame over this many times the tolerance

    def __post_init__(self) -> None:
        if self.flow_preset not in _PRESETS:
            raise ValueError(f"flow_preset {self.flow_preset!r} not in {sorted(_PRESETS)}")
        if self.mask_method not in _MASK_METHODS:
            raise ValueError(f"mask_method {self.mask_method!r} not in {list(_MASK_METHODS)}")
        if self.refine not in _REFINE:
            raise ValueError(f"refine {self.refine!r} not in {list(_REFINE)}")
        if not 0.0 < self.flow_scale <= 1.0:
            raise ValueError(f"flow_scale must be in (0, 1], got {self.flow_scale!r}")
        if self.color_ratio <= 0:
            raise ValueError(f"color_ratio must be > 0, got {self.color_ratio!r}")
        if self.max_growth <= 1.0:
            raise ValueError(f"max_growth must be > 1, got {self.max_growth!r}")
        for name in ("grabcut_iters", "refine_pad", "roi_pad", "tiny_px", "min_area_px", "rigid_area_px",
                     "search_px", "max_accel_px", "match_prior", "template_min_area"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("min_fill", "min_inside", "mask_nms_iou", "rel_decay", "match_core", "rel_gain", "template_rate",
                     "template_min"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        if self.color_strikes < 1 or self.color_locked < 1.0 or self.color_hard < 1.0:
            raise ValueError(f"need color_strikes >= 1, color_locked >= 1, color_hard >= 1, got "
                             f"{self.color_strikes!r}, {self.color_locked!r}, {self.color_hard!r}")
        if not 0.0 <= self.color_tol_min <= self.color_tol_max:
            raise ValueError(f"need 0 <= color_tol_min <= color_tol_max, got "
                             f"{self.color_tol_min!r}, {self.color_tol_max!r}")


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
    x0, y0 = max(a.x0, b.x0), max(a.y0, b.y0)
    x1 = min(a.x0 + a.mask.shape[1], b.x0 + b.mask.shape[1])
    y1 = min(a.y0 + a.mask.shape[0], b.y0 + b.mask.shape[0])
    if x1 <= x0 or y1 <= y0:
        return 0.0
    ia = a.mask[y0 - a.y0:y1 - a.y0, x0 - a.x0:x1 - a.x0]
    ib = b.mask[y0 - b.y0:y1 - b.y0, x0 - b.x0:x1 - b.x0]
    inter = int(np.count_nonzero(ia & ib))
    return inter / float(a.area + b.area - inter)


class FlowSegmenter:
    """Segmenter protocol on the CPU: keyframe colour/GrabCut masks, DIS-flow propagation."""

    Config = FlowSegmenterConfig  # the registry builds FlowSegmenter(Config(**segmenter.* params))

    def __init__(self, config: FlowSegmenterConfig | None = None) -> None:
        self.config = config or FlowSegmenterConfig()
        self._dis = cv2.DISOpticalFlow_create(_PRESETS[self.config.flow_preset])
        self._lock = threading.Lock()  # one caller at a time, from whichever thread
        self._prev: np.ndarray | None = None  # previous grayscale frame (full size) ...
        self._prev_small: np.ndarray | None = None  # ... and the same frame at flow scale
        self._shape: tuple[int, int] | None = None
        self._objects: list[_Object] = []
        self._prior_map: np.ndarray | None = None  # cached match-map penalty (depends on search_px only)
        self._padded: np.ndarray | None = None  # keyframe gray with a 1 px replicated border (start only)
        self.timings: dict[str, float] = {}  # last frame: flow_ms, warp_ms (for benchmarks)

    # ------------------------------------------------------------------ protocol
    @property
    def state_frames(self) -> int:
        return 0 if self._prev is None else 1

    def reset(self) -> None:
        with self._lock:
            self._clear()

    def _clear(self) -> None:
        self._prev = None
        self._prev_small = None
        self._shape = None
        self._objects = []

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, CropMask]:
        with self._lock:
            return self._start(image, prompts)

    def track(self, image: np.ndarray) -> dict[int, CropMask]:
        with self._lock:
            return self._track(image)

    def _start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, CropMask]:
        self._check_image(image, keyframe=True)
        self._clear()
        h, w = image.shape[:2]
        self._shape = (h, w)
        self._prev = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        self._prev_small = self._small(self._prev)
        self._padded = None
        scored: list[tuple[float, _Object]] = []
        for j, det in enumerate(prompts):
            try:
                box = check_box(det.box, (h, w), name=f"prompt {j} box")
                score = float(det.score)
            except (ValueError, TypeError, AttributeError) as exc:
                log.debug("skipping prompt %d: %s", j, exc)
                continue
            obj = self._init_object(image, j + 1, box)
            if obj is None:
                log.debug("skipping prompt %d: box %r gives no mask", j, box)
                continue
            scored.append((score, obj))
        self._padded = None
        self._objects = self._mask_nms(scored)
        return self._crop_masks()

    def _track(self, image: np.ndarray) -> dict[int, CropMask]:
        if self._prev is None:
            return {}
        self._check_image(image, keyframe=False)
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        small = self._small(gray)
        prev_small = self._prev_small
        self._prev, self._prev_small = gray, small
        if not self._objects:
            self.timings = {"flow_ms": 0.0, "warp_ms": 0.0}
            return {}
        t0 = cv2.getTickCount()
        flow = self._dis.calc(small, prev_small, None)  # current → previous (backward)
        if self.config.flow_scale < 1.0:
            h, w = self._shape
            flow = cv2.resize(flow, (w, h), interpolation=cv2.INTER_LINEAR) / self.config.flow_scale
        t1 = cv2.getTickCount()
        self._objects = self._propagate(self._objects, np.ascontiguousarray(flow), gray, image)
        t2 = cv2.getTickCount()
        f = 1000.0 / cv2.getTickFrequency()
        self.timings = {"flow_ms": (t1 - t0) * f, "warp_ms": (t2 - t1) * f}
        return self._crop_masks()

    # ------------------------------------------------------------------ helpers
    def _check_image(self, image: np.ndarray, keyframe: bool) -> None:
        check_image(image)
        if not keyframe and image.shape[:2] != self._shape:
            raise ValueError(f"image shape {image.shape[:2]} differs from the keyframe's {self._shape}")

    def _small(self, gray: np.ndarray) -> np.ndarray:
        s = self.config.flow_scale
        return gray if s >= 1.0 else cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)

    def _crop_masks(self) -> dict[int, CropMask]:
        """The live masks as CropMasks (already tight and inside the image: no scan, no copy)."""
        size = self._shape
        return {o.local_id: CropMask(o.x0, o.y0, o.mask, size, o.area) for o in self._objects}  # type: ignore[arg-type]

    def _mask_nms(self, scored: list[tuple[float, _Object]]) -> list[_Object]:
        thr = self.config.mask_nms_iou
        if thr >= 1.0:
            return [o for _, o in scored]
        kept: list[_Object] = []
        for _, obj in sorted(scored, key=lambda so: -so[0]):  # stable: ties keep prompt order
            if all(_mask_iou(obj, k) <= thr for k in kept):
                kept.append(obj)
            else:
                log.debug("mask-NMS drops local id %d", obj.local_id)
        return sorted(kept, key=lambda o: o.local_id)

    # ------------------------------------------------------------------ keyframe: box → mask
    def _init_object(self, image: np.ndarray, local_id: int, box: tuple) -> _Object | None:
        cfg = self.config
        h, w = self._shape
        bx0, by0 = max(0, math.floor(box[0])), max(0, math.floor(box[1]))
        bx1, by1 = min(w, math.ceil(box[2])), min(h, math.ceil(box[3]))
        bw, bh = bx1 - bx0, by1 - by0
        if bw < 1 or bh < 1:
            return None
        pad_x, pad_y = max(3, int(cfg.roi_pad * bw)), max(3, int(cfg.roi_pad * bh))
        rx0, ry0 = max(0, bx0 - pad_x), max(0, by0 - pad_y)
        rx1, ry1 = min(w, bx1 + pad_x), min(h, by1 + pad_y)
        roi = image[ry0:ry1, rx0:rx1]
        inbox = np.zeros(roi.shape[:2], bool)
        inbox[by0 - ry0:by1 - ry0, bx0 - rx0:bx1 - rx0] = True
        mask = None
        if cfg.mask_method != "box" and min(bw, bh) >= cfg.tiny_px and (~inbox).any():
            try:
                mask = (self._grabcut(roi, inbox) if cfg.mask_method == "grabcut"
                        else self._color_model(roi, inbox))
            except cv2.error as exc:  # degenerate ROI for GrabCut: use the fallback
                log.debug("local id %d: %s failed (%s), using ellipse", local_id, cfg.mask_method, exc)
            if mask is not None and np.count_nonzero(mask) < cfg.min_fill * bw * bh:
                mask = None
        if mask is None:  # the box itself, or its inscribed ellipse
            mask = np.zeros(roi.shape[:2], bool)
            mask[by0 - ry0:by1 - ry0, bx0 - rx0:bx1 - rx0] = (
                np.ones((bh, bw), bool) if cfg.mask_method == "box" else _ellipse(bh, bw))
        base = mask  # the colour model's mask: the drift tolerance comes from it, refined or not
        if cfg.refine == "grabcut" and cfg.mask_method == "color" and min(bw, bh) >= cfg.tiny_px:
            refined = self._refine(roi, inbox, mask, (bx0 - rx0, by0 - ry0, bw, bh))
            if refined is not None and np.count_nonzero(refined) >= cfg.min_fill * bw * bh:
                mask = refined
        tight = _tight(mask, rx0, ry0)
        if tight is None:
            return None
        m, x0, y0 = tight
        m = m.copy()  # own its memory: the ROI mask it is cut from is dropped
        area = int(np.count_nonzero(m))
        color = image[y0:y0 + m.shape[0], x0:x0 + m.shape[1]][m].mean(axis=0)
        ring = ~inbox
        # a tighter (refined) mask must not tighten the drift check: its tolerance is the colour mask's
        ref = color if base is mask else roi[base].mean(axis=0)
        contrast = float(np.linalg.norm(ref - roi[ring].mean(axis=0))) if ring.any() else 0.0
        tol = float(np.clip(cfg.color_tol * contrast, cfg.color_tol_min, cfg.color_tol_max))
        rigid = area < cfg.rigid_area_px
        return _Object(local_id, x0, y0, m, area, np.array([bx0, by0, bx1, by1], float), color, tol,
                       np.zeros(2), np.zeros(2), rigid, np.array([x0, y0], float), m,
                       *self._anchor(m, x0, y0))

    def _anchor(self, m: np.ndarray, x0: int, y0: int) -> tuple[np.ndarray, np.ndarray]:
        """Keyframe gray patch around the mask (1 px border, edge-replicated) and its match weights."""
        if self._padded is None:  # once per keyframe, not per object
            self._padded = cv2.copyMakeBorder(self._prev, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
        patch = self._padded[y0:y0 + m.shape[0] + 2, x0:x0 + m.shape[1] + 2].astype(np.float32)
        inner = np.pad(m, 1)
        if float(patch[inner].std()) >= 4.0:  # textured object: match the object's own pixels only ...
            k = int(self.config.match_core * min(m.shape))  # ... its core: mask edges may hold background
            core = cv2.erode(inner.astype(np.uint8), np.ones((2 * k + 1, 2 * k + 1), np.uint8)) if k else inner
            return patch, (core if np.count_nonzero(core) >= 16 else inner).astype(np.float32)
        ring = cv2.dilate(inner.astype(np.uint8), np.ones((3, 3), np.uint8))  # flat blob: its outline
        return patch, ring.astype(np.float32)

    def _color_model(self, roi: np.ndarray, inbox: np.ndarray) -> np.ndarray:
        """Foreground = colours ``color_ratio`` times more frequent inside the box than in the ring (8³ bins)."""
        q = (roi >> 5).astype(np.int32)
        idx = (q[..., 0] << 6) | (q[..., 1] << 3) | q[..., 2]
        h_in = np.bincount(idx[inbox], minlength=512) / max(1, np.count_nonzero(inbox))
        h_out = np.bincount(idx[~inbox], minlength=512) / max(1, np.count_nonzero(~inbox))
        fg = (h_in[idx] > self.config.color_ratio * h_out[idx]) & inbox
        fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        return _largest_filled(fg.astype(bool)) & inbox

    def _refine(self, roi: np.ndarray, inbox: np.ndarray, fg: np.ndarray,
                box: tuple[int, int, int, int]) -> np.ndarray | None:
        """GrabCut seeded by the colour mask ``fg``: its 3 x 3 erosion is sure object, the mask probable
        object, the rest of the box probable background, the ring background (None: GrabCut failed).

        The colour model takes in the cast shadow and the background in the box corners of turned
        vehicles (masks too large rather than too small); GrabCut's colour mixtures plus its edge term
        trim them. Plain GrabCut from the box (mask_method grabcut) starts from far less and is worse.
        GrabCut's cost grows with its ROI's pixels, so it runs on the box padded by ``refine_pad`` only.
        """
        if np.count_nonzero(fg) < 16:
            return None
        x, y, bw, bh = box
        px, py = max(3, int(self.config.refine_pad * bw)), max(3, int(self.config.refine_pad * bh))
        sl = np.s_[max(0, y - py):y + bh + py, max(0, x - px):x + bw + px]
        sub_in, sub_fg = inbox[sl], fg[sl]
        gc = np.full(sub_in.shape, cv2.GC_BGD, np.uint8)
        gc[sub_in] = cv2.GC_PR_BGD
        gc[sub_fg] = cv2.GC_PR_FGD
        gc[cv2.erode(sub_fg.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)] = cv2.GC_FGD
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        try:
            _seed_grabcut()
            cv2.grabCut(np.ascontiguousarray(roi[sl]), gc, None, bgd, fgd, self.config.grabcut_iters,
                        cv2.GC_INIT_WITH_MASK)
        except cv2.error as exc:  # degenerate ROI (e.g. one colour everywhere): keep the colour mask
            log.debug("GrabCut refinement failed (%s), keeping the colour mask", exc)
            return None
        out = np.zeros(inbox.shape, bool)
        out[sl] = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
        return _largest_filled(out) & inbox

    def _grabcut(self, roi: np.ndarray, inbox: np.ndarray) -> np.ndarray:
        ys, xs = np.nonzero(inbox)
        rect = (int(xs[0]), int(ys[0]), int(xs[-1] - xs[0] + 1), int(ys[-1] - ys[0] + 1))
        gc = np.zeros(roi.shape[:2], np.uint8)
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        _seed_grabcut()
        cv2.grabCut(np.ascontiguousarray(roi), gc, rect, bgd, fgd, self.config.grabcut_iters,
                    cv2.GC_INIT_WITH_RECT)
        fg = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
        return _largest_filled(fg) & inbox

    # ------------------------------------------------------------------ propagation (all objects at once)
    def _propagate(self, objs: list[_Object], flow: np.ndarray, gray: np.ndarray,
                   image: np.ndarray) -> list[_Object]:
        """Move every object to the current frame; returns the objects that live on (updated in place)."""
        cfg = self.config
        h, w = self._shape
        med = self._median_flows(objs, flow)  # (n, 2) float32
        rel = np.array([o.rel for o in objs])
        d, locked = self._match(objs, gray, med + rel)
        step = np.clip(d - med - rel, -cfg.max_accel_px, cfg.max_accel_px)
        # own motion from a confident match, limited to a plausible acceleration; unverified: it fades
        rel = np.where(locked[:, None], rel + cfg.rel_gain * step, rel * cfg.rel_decay)
        ext = np.array([o.ext for o in objs]) + d[:, [0, 1, 0, 1]]
        ext_area = (ext[:, 2] - ext[:, 0]) * (ext[:, 3] - ext[:, 1])
        inside = (np.maximum(0.0, np.minimum(ext[:, 2], w) - np.maximum(ext[:, 0], 0))
                  * np.maximum(0.0, np.minimum(ext[:, 3], h) - np.maximum(ext[:, 1], 0)))
        with np.errstate(divide="ignore", invalid="ignore"):
            leaving = (ext_area <= 0) | (inside / ext_area < cfg.min_inside)
        pos = np.array([o.pos for o in objs]) + d
        corner = np.rint(pos).astype(np.int64)  # round half to even, as round() per object
        moved: list[tuple[int, np.ndarray, int, int, int, np.ndarray, np.ndarray]] = []
        for i, o in enumerate(objs):
            o.rel, o.vel, o.ext = rel[i], d[i], ext[i]
            if leaving[i]:
                log.debug("local id %d leaves the image", o.local_id)
                continue
            if o.rigid:
                o.pos = pos[i]
                new = self._place(o, int(corner[i, 0]), int(corner[i, 1]))
            else:
                new = self._warp(o, flow, med[i], d[i])
            if new is None:
                log.debug("local id %d vanished", o.local_id)
                continue
            m, x0, y0, area, ys, xs = new
            if area < cfg.min_area_px or not 1.0 / cfg.max_growth <= area / o.area <= cfg.max_growth:
                log.debug("local id %d area %d -> %d: ends", o.local_id, o.area, area)
                continue
            moved.append((i, m, x0, y0, area, ys, xs))
        if not moved:
            return []
        idx = np.array([mv[0] for mv in moved])
        counts = np.array([mv[5].size for mv in moved])
        rows = np.concatenate([mv[5] + mv[3] for mv in moved])
        cols = np.concatenate([mv[6] + mv[2] for mv in moved])
        mean = segment_means(image.reshape(-1, 3)[rows * w + cols], counts)
        color = np.array([objs[i].color for i in idx])
        diff = mean - color
        drift = np.sqrt(np.vecdot(diff, diff))  # == np.linalg.norm per row, bit for bit
        tol = np.array([objs[i].tol for i in idx]) * np.where(locked[idx], cfg.color_locked, 1.0)
        over = drift > tol  # a confident match vouches for the object (color_locked)
        live: list[_Object] = []
        for k, (i, m, x0, y0, area, ys, xs) in enumerate(moved):
            o = objs[i]
            o.strikes = o.strikes + 1 if over[k] else 0
            if drift[k] > cfg.color_hard * tol[k] or o.strikes >= cfg.color_strikes:
                log.debug("local id %d colour drift %.1f > %.1f: ends", o.local_id, drift[k], tol[k])
                continue
            o.mask, o.x0, o.y0, o.area, o.ys, o.xs = m, x0, y0, area, ys, xs
            if x0 > 0 and y0 > 0 and x0 + m.shape[1] < w and y0 + m.shape[0] < h:
                o.ext = np.array([x0, y0, x0 + m.shape[1], y0 + m.shape[0]], float)
            live.append(o)
        return live

    def _median_flows(self, objs: list[_Object], flow: np.ndarray) -> np.ndarray:
        """Median forward displacement of the dense flow where each mask lands (2 fixed-point steps)."""
        h, w = self._shape
        counts = np.array([o.ys.size for o in objs])
        ys = np.concatenate([o.ys for o in objs]) + np.repeat([o.y0 for o in objs], counts)
        xs = np.concatenate([o.xs for o in objs]) + np.repeat([o.x0 for o in objs], counts)
        samples = flow.reshape(-1, 2)
        d = np.array([o.vel for o in objs])
        for _ in range(2):
            at = np.repeat(d, counts, axis=0)
            sx = np.clip(np.rint(xs + at[:, 0]).astype(np.intp), 0, w - 1)
            sy = np.clip(np.rint(ys + at[:, 1]).astype(np.intp), 0, h - 1)
            d = -segment_medians(samples[sy * w + sx], counts)
        return d

    def _match(self, objs: list[_Object], gray: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Refine the displacements by matching each object's keyframe patch around ``guess``.

        DIS flow is smooth at the 8 px patch scale, so a 6–40 px object moving against the background
        is dragged towards the background motion; normalised correlation on the ROI fixes that. The
        keyframe patch is the anchor, so errors do not accumulate over the segment. An object keeps
        ``guess`` (locked False) when its patch is flat, its window leaves the image, or the peak is
        weak or on the border of the search window (the true peak may lie outside it).
        """
        cfg = self.config
        r = cfg.search_px
        d, locked = guess.copy(), np.zeros(len(objs), bool)
        if r <= 0:
            return d, locked
        h, w = self._shape
        cur = np.array([o.pos if o.rigid else (o.x0, o.y0) for o in objs], float)  # where each anchor sits
        g = np.rint(cur + guess).astype(np.int64) - 1  # patch origin (the patch has +1 px)
        size = np.array([o.patch.shape for o in objs])  # (ph, pw)
        sx0, sy0 = g[:, 0] - r, g[:, 1] - r
        fits = ((sx0 >= 0) & (sy0 >= 0) & (g[:, 0] + size[:, 1] + r <= w) & (g[:, 1] + size[:, 0] + r <= h)
                & (size.min(axis=1) >= 5) & np.array([o.ncc is not None for o in objs]))
        sel = np.flatnonzero(fits)
        if not sel.size:
            return d, locked
        ncc = [objs[i].ncc for i in sel]
        res = masked_ncc_maps(
            [gray[sy0[i]:sy0[i] + size[i, 0] + 2 * r, sx0[i]:sx0[i] + size[i, 1] + 2 * r] for i in sel],
            [(c[0], objs[i].weights) for c, i in zip(ncc, sel, strict=True)],  # type: ignore[index]
            np.array([c[1] for c in ncc]), np.array([c[2] for c in ncc]), 2 * r + 1)  # type: ignore[index]
        prior = self._prior(r) if cfg.match_prior > 0 else None  # far from the prediction: needs a clearly better match
        ix, iy, peak, sub = subpixel_peaks(res, prior)
        ok = (peak >= cfg.match_min) & (ix > 0) & (ix < 2 * r) & (iy > 0) & (iy < 2 * r)
        a = cfg.template_rate
        for k in np.flatnonzero(ok):  # follow slow appearance change (turning, shading) of a confident match
            i = sel[k]
            o = objs[i]
            if a > 0 and peak[k] >= cfg.template_min and o.area >= cfg.template_min_area:
                y, x = sy0[i] + iy[k], sx0[i] + ix[k]
                now = gray[y:y + size[i, 0], x:x + size[i, 1]].astype(np.float32)
                o.set_patch(cv2.addWeighted(o.patch, 1.0 - a, now, a, 0.0))
        if log.isEnabledFor(logging.DEBUG):
            for k in np.flatnonzero(~ok):
                log.debug("local id %d: weak or border match %.2f, using flow", objs[sel[k]].local_id, peak[k])
        hit = sel[ok]
        d[hit] = np.stack([sx0[hit] + ix[ok] + sub[ok, 0] + 1, sy0[hit] + iy[ok] + sub[ok, 1] + 1], axis=1) - cur[hit]
        locked[hit] = True
        return d, locked

    def _prior(self, r: int) -> np.ndarray:
        """Quadratic penalty on the match map: ``match_prior`` at distance ``r`` from the prediction."""
        n = 2 * r + 1
        if self._prior_map is None or self._prior_map.shape != (n, n):
            yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
            c = (n - 1) / 2.0
            self._prior_map = self.config.match_prior * ((yy - c) ** 2 + (xx - c) ** 2) / float(r * r)
        return self._prior_map

    def _place(self, o: _Object, x0: int, y0: int) -> tuple | None:
        """The template placed at (x0, y0), clipped to the image: (mask, x0, y0, area, rows, cols) or None."""
        h, w = self._shape
        template = o.template
        th, tw = template.shape
        if x0 >= 0 and y0 >= 0 and x0 + tw <= w and y0 + th <= h:  # inside: the template itself
            return template, x0, y0, int(o.t_ys.size), o.t_ys, o.t_xs
        cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(w, x0 + tw), min(h, y0 + th)
        if cx1 <= cx0 or cy1 <= cy0:
            return None
        return _with_pixels(_tight(template[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0], cx0, cy0))

    def _warp(self, o: _Object, flow: np.ndarray, med: np.ndarray, d: np.ndarray) -> tuple | None:
        """Backward-warp the ROI mask with ``cv2.remap``: the flow's deformation, re-centred on ``d``."""
        h, w = self._shape
        mh, mw = o.mask.shape
        pad = 2 + int(0.15 * max(mh, mw))
        x0 = max(0, math.floor(o.x0 + d[0]) - pad)
        y0 = max(0, math.floor(o.y0 + d[1]) - pad)
        x1 = min(w, math.ceil(o.x0 + d[0]) + mw + pad)
        y1 = min(h, math.ceil(o.y0 + d[1]) + mh + pad)
        if x1 <= x0 or y1 <= y0:
            return None
        f = flow[y0:y1, x0:x1]
        shift = (med - d).astype(np.float32)  # flow = -med where the object is; move it to -d
        map_x = f[..., 0] + (np.arange(x0 - o.x0, x1 - o.x0, dtype=np.float32) + shift[0])[None, :]
        map_y = f[..., 1] + (np.arange(y0 - o.y0, y1 - o.y0, dtype=np.float32) + shift[1])[:, None]
        warped = cv2.remap(o.mask.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        return _with_pixels(_tight(warped > 0.5, x0, y0))


def _with_pixels(tight: tuple[np.ndarray, int, int] | None) -> tuple | None:
    """(mask, x0, y0) → (own read-only mask, x0, y0, area, rows, cols); None stays None."""
    if tight is None:
        return None
    m, x0, y0 = tight
    m = m.copy()
    m.flags.writeable = False
    ys, xs = np.nonzero(m)
    return m, x0, y0, int(ys.size), ys, xs


def box_prompt_segmenter(
    config: FlowSegmenterConfig | None = None,
) -> Callable[[np.ndarray, Sequence], list[np.ndarray]]:
    """``segment(image_rgb, boxes) -> list[mask]`` for ``aerotrack-build-dataset --segmenter``.

    Masks come from the keyframe path (box → mask) prompted with the GT boxes; a box the
    segmenter rejects (degenerate, outside the image) gets its clipped rectangle.
    """
    seg = FlowSegmenter(config or FlowSegmenterConfig())

    def segment(image: np.ndarray, boxes: Sequence) -> list[np.ndarray]:
        masks = seg.start(image, [Detection(tuple(float(v) for v in b), "", 1.0) for b in boxes])
        seg.reset()
        h, w = image.shape[:2]
        out = []
        for j, b in enumerate(boxes):
            crop = masks.get(j + 1)
            if crop is not None:
                m = crop.full()
            else:
                m = np.zeros((h, w), bool)
                x1, y1 = max(0, math.floor(b[0])), max(0, math.floor(b[1]))
                m[y1 : max(y1, min(h, math.ceil(b[3]))), x1 : max(x1, min(w, math.ceil(b[2])))] = True
            out.append(m)
        return out

    return segment
