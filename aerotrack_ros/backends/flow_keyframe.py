"""Keyframe half of the flow segmenter: each box prompt → a mask (colour model, GrabCut refinement, or the
box / its inscribed ellipse) plus the object's motion and appearance state (:class:`KeyframeMasks`)."""

from __future__ import annotations

import logging
import math

import cv2
import numpy as np

from aerotrack_ros.backends.flow_state import (
    COLOR_TOL,
    COLOR_TOL_MAX,
    COLOR_TOL_MIN,
    MATCH_CORE,
    MIN_FILL,
    FlowSegmenterConfig,
    _ellipse,
    _largest_filled,
    _mask_iou,
    _Object,
    _tight,
    object_bins,
)

log = logging.getLogger("aerotrack_ros.backends.flow_segmenter")  # one logger: the end reasons are read from it

# Keyframe-mask candidates for A/B runs (benchmarks/bench_keyframe.py, bench_drift.py: ``kf.<name>:=true``);
# not node parameters. ``margin`` is off: it raised the keyframe IoU on every set but lowered the UAVDT
# renders' HOTA ratio (0.722 -> 0.720, results/drift_keyframe.json), so it failed the all-sets rule.
FIXES: dict[str, bool] = {"margin": False}
FIX_DEFAULTS = dict(FIXES)
MARGIN_PX = 1  # GrabCut may extend the mask this far past the box (detector boxes cut objects by ~1 px)


def _seed_grabcut() -> None:
    """GrabCut starts its colour mixtures with k-means++ on OpenCV's per-thread RNG, whose state carries
    over from call to call: reseed before each call, so a mask depends only on its own ROI (the same bytes
    whichever thread runs it and whatever ran before)."""
    cv2.setRNGSeed(0x5EED)


class KeyframeMasks:
    """Mixin of :class:`~aerotrack_ros.backends.flow_segmenter.FlowSegmenter`: the box → mask path."""

    config: FlowSegmenterConfig
    _shape: tuple[int, int] | None
    _prev: np.ndarray | None
    _padded: np.ndarray | None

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
            if mask is not None and np.count_nonzero(mask) < MIN_FILL * bw * bh:
                mask = None
        if mask is None:  # the box itself, or its inscribed ellipse
            mask = np.zeros(roi.shape[:2], bool)
            mask[by0 - ry0:by1 - ry0, bx0 - rx0:bx1 - rx0] = (
                np.ones((bh, bw), bool) if cfg.mask_method == "box" else _ellipse(bh, bw))
        base = mask  # the colour model's mask: the drift tolerance comes from it, refined or not
        if cfg.refine == "grabcut" and cfg.mask_method == "color" and min(bw, bh) >= cfg.tiny_px:
            refined = self._refine(roi, inbox, mask, (bx0 - rx0, by0 - ry0, bw, bh))
            if refined is not None and np.count_nonzero(refined) >= MIN_FILL * bw * bh:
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
        tol = float(np.clip(COLOR_TOL * contrast, COLOR_TOL_MIN, COLOR_TOL_MAX))
        rigid = area < cfg.rigid_area_px
        obj = _Object(local_id, x0, y0, m, area, np.array([bx0, by0, bx1, by1], float), color, tol,
                      np.zeros(2), np.zeros(2), rigid, np.array([x0, y0], float), m,
                      *self._anchor(m, x0, y0))
        if cfg.trim_bg:
            obj.fg_bins = object_bins(roi, mask, ring)
        return obj

    def _anchor(self, m: np.ndarray, x0: int, y0: int) -> tuple[np.ndarray, np.ndarray]:
        """Keyframe gray patch around the mask (1 px border, edge-replicated) and its match weights."""
        if self._padded is None:  # once per keyframe, not per object
            self._padded = cv2.copyMakeBorder(self._prev, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
        patch = self._padded[y0:y0 + m.shape[0] + 2, x0:x0 + m.shape[1] + 2].astype(np.float32)
        inner = np.pad(m, 1)
        if float(patch[inner].std()) >= 4.0:  # textured object: match the object's own pixels only ...
            k = int(MATCH_CORE * min(m.shape))  # ... its core: mask edges may hold background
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
        object, the rest of the box (with ``FIXES["margin"]``: and ``MARGIN_PX`` around it) probable
        background, the ring background (None: GrabCut failed). The margin: a detector's box edge is off
        by ~1 px (the bundled bags' emulated detector: 1 px std per edge), so a box-clipped mask loses
        the object's edge rows; letting GrabCut take them back raises the keyframe IoU on every set
        (results/keyframe_margin.json) but not the HOTA on the UAVDT renders (drift_keyframe.json): off.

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
        allowed = inbox
        if FIXES["margin"]:  # the detector's box may cut the object: GrabCut decides a pixel past it
            allowed = np.zeros_like(inbox)
            allowed[max(0, y - MARGIN_PX):y + bh + MARGIN_PX, max(0, x - MARGIN_PX):x + bw + MARGIN_PX] = True
        gc[allowed[sl]] = cv2.GC_PR_BGD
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
        return _largest_filled(out) & allowed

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
