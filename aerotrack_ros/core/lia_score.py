"""LIA's gates and score (paper Eq. 2–3), vectorised over (local box × reference box) pairs."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from aerotrack_ros.core.lia import LIAConfig

_EPS = 1e-9


def pair_scores(b: np.ndarray, r: np.ndarray, cfg: LIAConfig, scale: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(local row, reference row, S) of every pair that passes the released gates (``scale``: the motion
    model's wider centre gate per reference row); S = 0.45 IoU + 0.30 centre + 0.25 area similarity."""
    ui, ti = gated_pairs(b, r, cfg, scale)
    if ui.size == 0:
        return ui, ti, np.empty(0)
    bu, rt = b[ui], r[ti]
    area_b = (bu[:, 2] - bu[:, 0]) * (bu[:, 3] - bu[:, 1])
    area_r = (rt[:, 2] - rt[:, 0]) * (rt[:, 3] - rt[:, 1])
    amax = np.maximum(area_b, area_r)
    gate = np.maximum(1.0, cfg.gamma * np.sqrt(amax))
    if scale is not None:
        gate = gate * scale[ti]
    dist = 0.5 * np.hypot(bu[:, 0] + bu[:, 2] - rt[:, 0] - rt[:, 2], bu[:, 1] + bu[:, 3] - rt[:, 1] - rt[:, 3])
    iw = np.clip(np.minimum(bu[:, 2], rt[:, 2]) - np.maximum(bu[:, 0], rt[:, 0]), 0.0, None)
    ih = np.clip(np.minimum(bu[:, 3], rt[:, 3]) - np.maximum(bu[:, 1], rt[:, 1]), 0.0, None)
    inter = iw * ih
    score = (
        0.45 * inter / (area_b + area_r - inter)
        + 0.30 * np.maximum(0.0, 1.0 - dist / gate)
        + 0.25 * np.minimum(area_b, area_r) / amax
    )
    return ui, ti, score


def gated_pairs(b: np.ndarray, r: np.ndarray, cfg: LIAConfig, scale: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(local row, track row) pairs that pass the area-ratio and centre-distance gates.

    Locals are processed in chunks sorted by centre x; each chunk is only compared with the
    tracks whose centre x lies within the chunk's largest possible gate radius (the ratio gate
    bounds the track area by area(b) / rho_min), so the work stays near-linear for spread-out
    scenes instead of local × bank. ``scale`` (motion model) widens each track's centre gate.
    """
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    area_r = (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])
    cbx, cby = (b[:, 0] + b[:, 2]) * 0.5, (b[:, 1] + b[:, 3]) * 0.5
    crx, cry = (r[:, 0] + r[:, 2]) * 0.5, (r[:, 1] + r[:, 3]) * 0.5
    radius = np.maximum(1.0, cfg.gamma * np.sqrt(area_b * max(1.0, 1.0 / cfg.rho_min))) * (1 + _EPS)
    if scale is not None:
        radius = radius * float(scale.max())
    t_order = np.argsort(crx, kind="stable")
    crx_sorted = crx[t_order]
    l_order = np.argsort(cbx, kind="stable")
    out_u, out_t = [], []
    for c in range(0, len(l_order), 64):
        lc = l_order[c : c + 64]
        lo = np.searchsorted(crx_sorted, (cbx[lc] - radius[lc]).min(), "left")
        hi = np.searchsorted(crx_sorted, (cbx[lc] + radius[lc]).max(), "right")
        if hi <= lo:
            continue
        tc = t_order[lo:hi]
        ab, ar = area_b[lc][:, None], area_r[tc][None, :]
        # slightly loose here; the exact gates run on the survivors below
        ok = (ab >= (cfg.rho_min - _EPS) * ar) & (ab <= (cfg.rho_max + _EPS) * ar)
        d2 = (cbx[lc][:, None] - crx[tc][None, :]) ** 2 + (cby[lc][:, None] - cry[tc][None, :]) ** 2
        lim = np.maximum(1.0, cfg.gamma**2 * np.maximum(ab, ar)) * (1 + _EPS)
        ok &= d2 <= (lim if scale is None else lim * scale[tc][None, :] ** 2)
        iu, it = np.nonzero(ok)
        out_u.append(lc[iu])
        out_t.append(tc[it])
    if not out_u:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    ui, ti = np.concatenate(out_u), np.concatenate(out_t)
    # the released code's exact gates on the survivors
    ab, ar = area_b[ui], area_r[ti]
    ratio = ab / ar
    dist = np.hypot(cbx[ui] - crx[ti], cby[ui] - cry[ti])
    keep = (ratio >= cfg.rho_min) & (ratio <= cfg.rho_max)
    lim = np.maximum(1.0, cfg.gamma * np.sqrt(np.maximum(ab, ar)))
    keep &= dist <= (lim if scale is None else lim * scale[ti])
    return ui[keep], ti[keep]
