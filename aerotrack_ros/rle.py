"""COCO RLE for instance masks (pycocotools), the wire format of results and messages."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pycocotools import mask as mask_utils

from aerotrack_ros.core.types import CropMask


def encode(mask: np.ndarray | CropMask) -> dict:
    """Mask → ``{"size": [H, W], "counts": str}`` (COCO compressed RLE).

    ``mask``: a :class:`CropMask` (only its crop is scanned: the runs are found in the crop and placed in
    the full frame's column-major order, then pycocotools compresses them — the same bytes as pycocotools'
    full-frame scan, ~20x faster for small objects; hand-written because pycocotools only encodes whole
    frames) or a bool/uint8 H x W array (pycocotools' full-frame scan).
    """
    if isinstance(mask, CropMask):
        return encode_many([mask])[0]
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D (H, W), got shape {mask.shape}")
    h, w = mask.shape
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8, copy=False)))
    return {"size": [h, w], "counts": rle["counts"].decode("ascii")}


def encode_many(masks: Sequence[CropMask]) -> list[dict]:
    """``[encode(m) for m in masks]`` for the crop masks of one frame, in a few whole-array passes.

    Every crop is laid out column-major with one zero row below it, all crops end to end, so one
    ``diff`` finds every run of every object; the runs are mapped to their frame positions at once and
    pycocotools compresses all objects in one call. Same bytes as :func:`encode` (test); per object only
    the transposed copy of its crop and the final split remain in Python. The masks must share one
    image size (one frame's masks).
    """
    if not masks:
        return []
    h, w = (int(v) for v in masks[0].image_size)
    if any(tuple(m.image_size) != (h, w) for m in masks):
        raise ValueError("encode_many needs masks of one image size")
    live = [k for k, m in enumerate(masks) if m.area and m.crop.size]
    n_runs = np.zeros(len(masks), np.int64)
    s_full = e_full = np.empty(0, np.int64)
    if live:
        crops = [c if (c := masks[k].crop).dtype == bool else c != 0 for k in live]
        rh1 = np.array([c.shape[0] + 1 for c in crops], np.int64)
        size = np.array([c.shape[1] for c in crops], np.int64) * rh1
        off = np.cumsum(size) - size  # block start of each crop in the stacked column-major layout
        flat = np.zeros(int(size.sum()) + 2, np.int8)  # + a leading and a trailing zero
        for c, o, r1 in zip(crops, off.tolist(), rh1.tolist(), strict=True):
            flat[1 + o:1 + o + c.size + c.shape[1]].reshape(c.shape[1], r1)[:, :-1] = c.T
        d = np.diff(flat)
        starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1  # ends: last pixel of each run
        obj = np.searchsorted(off, starts, "right") - 1  # a run never crosses a block (zero row below)
        x0 = np.array([masks[k].x0 for k in live], np.int64)[obj]
        y0 = np.array([masks[k].y0 for k in live], np.int64)[obj]
        r1, o = rh1[obj], off[obj]
        s_full = (x0 + (starts - o) // r1) * h + y0 + (starts - o) % r1
        e_full = (x0 + (ends - o) // r1) * h + y0 + (ends - o) % r1 + 1
        if s_full.size > 1:  # runs of one object touching across a column boundary (crop of full height)
            join = (s_full[1:] == e_full[:-1]) & (obj[1:] == obj[:-1])
            if join.any():
                keep_s = np.concatenate(([True], ~join))
                keep_e = np.concatenate((~join, [True]))
                s_full, e_full, obj = s_full[keep_s], e_full[keep_e], obj[keep_s]
        n_runs[live] = np.bincount(obj, minlength=len(live))
    # edges of object k: 0, s1, e1, s2, e2, ..., h*w; its counts are their differences
    n_edges = 2 * n_runs + 2
    first = np.cumsum(n_edges) - n_edges
    edges = np.empty(int(n_edges.sum()), np.int64)
    edges[first] = 0
    edges[first + n_edges - 1] = h * w
    inner = np.ones(edges.size, bool)
    inner[first] = inner[first + n_edges - 1] = False
    pairs = np.empty(2 * s_full.size, np.int64)
    pairs[0::2], pairs[1::2] = s_full, e_full
    edges[inner] = pairs
    diffs = np.diff(edges).tolist()
    objs = []
    for f, n in zip(first.tolist(), n_edges.tolist(), strict=True):
        counts = diffs[f:f + n - 1]  # the diff at f + n - 1 spans two objects
        if len(counts) > 1 and counts[-1] == 0:  # pycocotools writes no trailing empty run
            counts.pop()
        objs.append({"size": [h, w], "counts": counts})
    return [{"size": [h, w], "counts": r["counts"].decode("ascii")} for r in mask_utils.frPyObjects(objs, h, w)]


def decode(rle: dict) -> np.ndarray:
    """COCO RLE (compressed str/bytes counts, or uncompressed list counts) → bool H x W mask."""
    size = rle.get("size") if isinstance(rle, dict) else None
    if not (isinstance(size, (list, tuple)) and len(size) == 2):
        raise ValueError(f"RLE needs 'size': [H, W], got {rle!r:.80}")
    counts = rle.get("counts")
    h, w = int(size[0]), int(size[1])
    if isinstance(counts, list):
        obj = mask_utils.frPyObjects({"size": [h, w], "counts": counts}, h, w)
    elif isinstance(counts, (str, bytes)):
        obj = {"size": [h, w], "counts": counts.encode("ascii") if isinstance(counts, str) else counts}
    else:
        raise ValueError("RLE 'counts' must be a string or a list of run lengths")
    return mask_utils.decode(obj).astype(bool)


def area(rle: dict) -> int:
    """Pixel count of an RLE mask without decoding it."""
    counts = rle["counts"]
    obj = {"size": list(rle["size"]), "counts": counts.encode("ascii") if isinstance(counts, str) else counts}
    return int(mask_utils.area(obj))
