"""Propagation half of the flow segmenter: every object moved to the next frame at once (:class:`Propagation`).

Per frame: the median flow under each mask, a template match around the prediction, the own-motion
update, the rigid placement (or flow warp of large masks), the area and colour checks, and the hiding
and re-anchoring of objects whose colour is gone (occluded) — batched over all objects (flow_kernels).
"""

from __future__ import annotations

import logging
import math

import cv2
import numpy as np

from aerotrack_ros.backends.flow_kernels import (
    masked_ncc_maps,
    segment_means,
    segment_medians,
    starts_of,
    subpixel_peaks,
)
from aerotrack_ros.backends.flow_state import (
    COLOR_HARD,
    COLOR_LOCKED,
    MATCH_MIN,
    MATCH_PRIOR,
    MAX_ACCEL_PX,
    MAX_GROWTH,
    MIN_INSIDE,
    REL_DECAY,
    REL_GAIN,
    SEARCH_PX,
    TEMPLATE_MIN,
    TEMPLATE_MIN_AREA,
    TEMPLATE_RATE,
    FlowSegmenterConfig,
    _Object,
    _tight,
    _with_pixels,
    color_bins,
)
from aerotrack_ros.core.types import CropMask

log = logging.getLogger("aerotrack_ros.backends.flow_segmenter")  # one logger: the end reasons are read from it


class Propagation:
    """Mixin of :class:`~aerotrack_ros.backends.flow_segmenter.FlowSegmenter`: mask propagation."""

    config: FlowSegmenterConfig
    _shape: tuple[int, int] | None
    _prior_map: np.ndarray | None
    counts: dict[str, int]

    def _propagate(self, objs: list[_Object], flow: np.ndarray, gray: np.ndarray,
                   image: np.ndarray) -> list[_Object]:
        """Move every object to the current frame; returns the objects that live on (updated in place)."""
        cfg = self.config
        h, w = self._shape
        med = self._median_flows(objs, flow)  # (n, 2) float32
        rel = np.array([o.rel for o in objs])
        d, locked = self._match(objs, gray, med + rel)
        step = np.clip(d - med - rel, -MAX_ACCEL_PX, MAX_ACCEL_PX)
        # own motion from a confident match, limited to a plausible acceleration; unverified: it fades
        hid = np.array([o.hidden > 0 for o in objs])  # hidden objects coast on their own motion (no fading)
        rel = np.where(locked[:, None], rel + REL_GAIN * step, np.where(hid[:, None], rel, rel * REL_DECAY))
        ext = np.array([o.ext for o in objs]) + d[:, [0, 1, 0, 1]]
        ext_area = (ext[:, 2] - ext[:, 0]) * (ext[:, 3] - ext[:, 1])
        inside = (np.maximum(0.0, np.minimum(ext[:, 2], w) - np.maximum(ext[:, 0], 0))
                  * np.maximum(0.0, np.minimum(ext[:, 3], h) - np.maximum(ext[:, 1], 0)))
        with np.errstate(divide="ignore", invalid="ignore"):
            leaving = (ext_area <= 0) | (inside / ext_area < MIN_INSIDE)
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
                if abs(o.scale - 1.0) > cfg.warp_min or abs(o.angle) > cfg.warp_min:
                    new = self._place_warped(o)
                else:
                    new = self._place(o, int(corner[i, 0]), int(corner[i, 1]))
            else:
                new = self._warp(o, flow, med[i], d[i])
            if new is None:
                log.debug("local id %d vanished", o.local_id)
                continue
            m, x0, y0, area, ys, xs = new
            if area < cfg.min_area_px or not 1.0 / MAX_GROWTH <= area / o.area <= MAX_GROWTH:
                log.debug("local id %d area %d -> %d: ends", o.local_id, o.area, area)
                continue
            moved.append((i, m, x0, y0, area, ys, xs))
        if not moved:
            return []
        idx = np.array([mv[0] for mv in moved])
        counts = np.array([mv[5].size for mv in moved])
        rows = np.concatenate([mv[5] + mv[3] for mv in moved])
        cols = np.concatenate([mv[6] + mv[2] for mv in moved])
        pix = image.reshape(-1, 3)[rows * w + cols]
        mean = segment_means(pix, counts)
        keep = self._object_pixels(objs, idx, counts, pix) if cfg.trim_bg else None
        color = np.array([objs[i].color for i in idx])
        diff = mean - color
        drift = np.sqrt(np.vecdot(diff, diff))  # == np.linalg.norm per row, bit for bit
        tol = np.array([objs[i].tol for i in idx]) * np.where(locked[idx], COLOR_LOCKED, 1.0)
        over = drift > tol  # a confident match vouches for the object (color_locked)
        live: list[_Object] = []
        over_l, drift_l, tol_l, locked_l = over.tolist(), drift.tolist(), tol.tolist(), locked.tolist()  # float64: exact
        for k, (i, m, x0, y0, area, ys, xs) in enumerate(moved):
            o = objs[i]
            o.strikes = o.strikes + 1 if over_l[k] else 0
            drifted = drift_l[k] > COLOR_HARD * tol_l[k] or o.strikes >= cfg.color_strikes
            if o.hidden:  # back where the colour under the coasting mask is the object's again
                o.hidden = 0 if drift_l[k] <= o.tol and locked_l[i] else o.hidden + 1
                self.counts["reappeared"] += int(not o.hidden)
                o.strikes = 0 if not o.hidden else o.strikes
                drifted = o.hidden > cfg.hide_frames
            elif drifted and cfg.hide_frames > 0:
                o.hidden, drifted = 1, False
                self.counts["hidden"] += 1
            if drifted:
                log.debug("local id %d colour drift %.1f > %.1f: ends", o.local_id, drift_l[k], tol_l[k])
                self.counts["ended_hidden"] += int(o.hidden > 0)
                continue
            o.mask, o.x0, o.y0, o.area, o.ys, o.xs = m, x0, y0, area, ys, xs
            o.shown = None if keep is None or keep[k] is None else self._trimmed(o, keep[k])
            if x0 > 0 and y0 > 0 and x0 + m.shape[1] < w and y0 + m.shape[0] < h:
                o.ext = np.array([x0, y0, x0 + m.shape[1], y0 + m.shape[0]], float)
            live.append(o)
        return live

    def _object_pixels(self, objs: list[_Object], idx: np.ndarray, counts: np.ndarray,
                       pix: np.ndarray) -> list[np.ndarray | None]:
        """Per moved object: which of its mask pixels have a colour its keyframe saw on the object (None:
        all of them, or the object has no colour bins)."""
        luts = [objs[i].fg_bins for i in idx]
        with_lut = np.array([lut is not None for lut in luts])
        out: list[np.ndarray | None] = [None] * len(idx)
        if not with_lut.any():
            return out
        table = np.stack([lut if lut is not None else np.ones(512, bool) for lut in luts])
        ok = table[np.repeat(np.arange(len(idx)), counts), color_bins(pix)]
        starts = np.concatenate(([0], np.cumsum(counts)))
        bad = np.add.reduceat(~ok, starts[:-1]) if ok.size else np.zeros(len(idx), int)
        for k in np.flatnonzero(bad > 0):
            out[k] = ok[starts[k]:starts[k + 1]]
        return out

    def _trimmed(self, o: _Object, keep: np.ndarray) -> CropMask:
        """The mask without its background-coloured pixels, holes filled (an object's dark glass or shade stays in)."""
        crop = np.zeros(o.mask.shape, np.uint8)
        crop[o.ys[keep], o.xs[keep]] = 1
        contours, _ = cv2.findContours(crop, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return CropMask.empty(self._shape)  # type: ignore[arg-type]
        cv2.drawContours(crop, contours, -1, 1, thickness=cv2.FILLED)
        x, y, bw, bh = cv2.boundingRect(np.concatenate(contours))  # the kept pixels' box (filled ⊆ it)
        filled = crop[y:y + bh, x:x + bw].view(bool) & o.mask[y:y + bh, x:x + bw]
        rows, cols = filled.any(axis=1), filled.any(axis=0)  # & mask can still empty a border row / column
        r0, r1 = int(rows.argmax()), bh - int(rows[::-1].argmax())
        c0, c1 = int(cols.argmax()), bw - int(cols[::-1].argmax())
        filled = filled[r0:r1, c0:c1]
        filled.flags.writeable = False
        return CropMask(o.x0 + x + c0, o.y0 + y + r0, filled, self._shape, int(np.count_nonzero(filled)))  # type: ignore[arg-type]

    def _median_flows(self, objs: list[_Object], flow: np.ndarray) -> np.ndarray:
        """Median forward displacement of the dense flow where each mask lands (2 fixed-point steps)."""
        h, w = self._shape
        counts = np.array([o.ys.size for o in objs])
        ys = np.concatenate([o.ys for o in objs]) + np.repeat([o.y0 for o in objs], counts)
        xs = np.concatenate([o.xs for o in objs]) + np.repeat([o.x0 for o in objs], counts)
        samples = flow.reshape(-1, 2)
        d = np.array([o.vel for o in objs])
        where = None
        for _ in range(2):
            at = np.repeat(d, counts, axis=0)
            sx = np.clip(np.rint(xs + at[:, 0]).astype(np.intp), 0, w - 1)
            sy = np.clip(np.rint(ys + at[:, 1]).astype(np.intp), 0, h - 1)
            flat = sy * w + sx
            if where is None:
                d = -segment_medians(samples[flat], counts)
            else:  # the second step re-reads only objects whose sample pixels moved: the others keep their median
                moved = np.add.reduceat(flat != where, starts_of(counts)) > 0
                if moved.any():
                    sel = np.repeat(moved, counts)
                    d = d.copy()
                    d[moved] = -segment_medians(samples[flat[sel]], counts[moved])
            where = flat
        return d

    def _match(self, objs: list[_Object], gray: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Refine the displacements by matching each object's keyframe patch around ``guess``.

        DIS flow is smooth at the 8 px patch scale, so a 6–40 px object moving against the background
        is dragged towards the background motion; normalised correlation on the ROI fixes that. The
        keyframe patch is the anchor, so errors do not accumulate over the segment. An object keeps
        ``guess`` (locked False) when its patch is flat, its window leaves the image, or the peak is
        weak or on the border of the search window (the true peak may lie outside it).
        """
        r = SEARCH_PX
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
        sel_l, x0s, y0s, hs, ws = sel.tolist(), sx0.tolist(), sy0.tolist(), size[:, 0].tolist(), size[:, 1].tolist()
        res = masked_ncc_maps(  # python ints: no numpy scalar arithmetic per object
            [gray[y0s[i]:y0s[i] + hs[i] + 2 * r, x0s[i]:x0s[i] + ws[i] + 2 * r] for i in sel_l],
            [(c[0], objs[i].weights) for c, i in zip(ncc, sel_l, strict=True)],  # type: ignore[index]
            np.array([c[1] for c in ncc]), np.array([c[2] for c in ncc]), 2 * r + 1)  # type: ignore[index]
        prior = self._prior(r) if MATCH_PRIOR > 0 else None  # far from the prediction: needs a clearly better match
        ix, iy, peak, sub = subpixel_peaks(res, prior)
        ok = (peak >= MATCH_MIN) & (ix > 0) & (ix < 2 * r) & (iy > 0) & (iy < 2 * r)
        a = TEMPLATE_RATE
        if a > 0:  # follow slow appearance change (turning, shading) of a confident match
            ix_l, iy_l = ix.tolist(), iy.tolist()
            for k in np.flatnonzero(ok & (peak >= TEMPLATE_MIN)).tolist():  # compared in float32, as before
                i = sel_l[k]
                o = objs[i]
                if o.area >= TEMPLATE_MIN_AREA:
                    y, x = y0s[i] + iy_l[k], x0s[i] + ix_l[k]
                    now = gray[y:y + hs[i], x:x + ws[i]].astype(np.float32)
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
            self._prior_map = MATCH_PRIOR * ((yy - c) ** 2 + (xx - c) ** 2) / float(r * r)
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

    def _place_warped(self, o: _Object) -> tuple | None:
        """The keyframe template scaled by ``o.scale`` and rotated by ``o.angle`` about its centroid, the
        centroid where the tracked origin ``o.pos`` puts it (sub-pixel), thresholded at 0.5 and clipped."""
        h, w = self._shape
        th, tw = o.template.shape
        ct = np.array([o.t_xs.mean(), o.t_ys.mean()])
        c = o.pos + ct
        ca, sa = o.scale * math.cos(o.angle), o.scale * math.sin(o.angle)
        rot = np.array([[ca, -sa], [sa, ca]])
        corners = (np.array([[-0.5, -0.5], [tw - 0.5, -0.5], [-0.5, th - 0.5], [tw - 0.5, th - 0.5]]) - ct) @ rot.T
        x0, y0 = (math.floor(v) - 1 for v in c + corners.min(axis=0))
        x1, y1 = (math.ceil(v) + 2 for v in c + corners.max(axis=0))
        m = np.empty((2, 3))
        m[:, :2] = rot
        m[:, 2] = c - (x0, y0) - rot @ ct
        warped = cv2.warpAffine(o.template.astype(np.float32), m, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0.0) > 0.5
        cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if cx1 <= cx0 or cy1 <= cy0:
            return None
        return _with_pixels(_tight(warped[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0], cx0, cy0))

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


def camera_similarity(flow: np.ndarray, step: int = 16) -> tuple[float, float]:
    """Scale change and rotation (rad) of the image from the previous frame to this one: a similarity
    fitted by least squares to the backward ``flow`` on a ``step`` px grid, refitted once without the
    points it explains worst (moving objects); (1, 0) when the fit is degenerate."""
    h, w = flow.shape[:2]
    ys, xs = np.mgrid[step // 2:h:step, step // 2:w:step]
    p = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
    q = p + flow[ys.ravel(), xs.ravel()]
    keep = np.ones(len(p), bool)
    a = b = 0.0
    for _ in range(2):
        if keep.sum() < 8:
            return 1.0, 0.0
        pc, qc = p[keep] - p[keep].mean(axis=0), q[keep] - q[keep].mean(axis=0)
        den = float((pc * pc).sum())
        if den <= 0:
            return 1.0, 0.0
        a = float((pc * qc).sum()) / den
        b = float((pc[:, 0] * qc[:, 1] - pc[:, 1] * qc[:, 0]).sum()) / den
        pm, qm = p[keep].mean(axis=0), q[keep].mean(axis=0)
        pred = (p - pm) @ np.array([[a, b], [-b, a]]) + qm  # row vectors: x' = a x - b y, y' = b x + a y
        res = np.hypot(*(q - pred).T)
        keep = res <= max(0.5, 3.0 * float(np.median(res)))
    s = math.hypot(a, b)
    if not 0.5 < s < 2.0:
        return 1.0, 0.0
    return 1.0 / s, -math.atan2(b, a)  # the fit maps this frame to the previous one: invert it
