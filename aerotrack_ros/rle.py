"""COCO RLE for instance masks (pycocotools), the wire format of results and messages."""

from __future__ import annotations

import numpy as np
from pycocotools import mask as mask_utils

from aerotrack_ros.core.types import CropMask


def encode(mask: np.ndarray | CropMask, box: tuple[float, float, float, float] | None = None) -> dict:
    """Mask → ``{"size": [H, W], "counts": str}`` (COCO compressed RLE).

    ``mask``: a :class:`CropMask` (only its crop is scanned) or a bool/uint8 H x W array. For an array,
    ``box`` (x1, y1, x2, y2 covering every set pixel, e.g. the ValidBBox) restricts the scan to that
    region. The runs are found in the region and placed in the full frame's column-major order, then
    pycocotools compresses them: the same bytes as pycocotools' full-frame scan, ~20x faster for small
    objects (hand-written because pycocotools only encodes whole frames).
    """
    if isinstance(mask, CropMask):
        h, w = mask.image_size
        return _encode_region(mask.crop, mask.x0, mask.y0, h, w) if mask.area else _encode_region(
            np.zeros((0, 0), bool), 0, 0, h, w)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D (H, W), got shape {mask.shape}")
    h, w = mask.shape
    if box is None:
        rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8, copy=False)))
        return {"size": [h, w], "counts": rle["counts"].decode("ascii")}
    x0, y0 = max(0, int(box[0])), max(0, int(box[1]))
    x1, y1 = min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3])))
    return _encode_region(mask[y0:y1, x0:x1] if y1 > y0 and x1 > x0 else np.zeros((0, 0), bool), x0, y0, h, w)


def _encode_region(region: np.ndarray, x0: int, y0: int, h: int, w: int) -> dict:
    """RLE of an H x W frame that is empty except for ``region`` (bool rh x rw) at column x0, row y0."""
    rh = region.shape[0]
    x1 = x0 + region.shape[1]
    if rh == 0 or x1 <= x0:
        s_full = e_full = np.empty(0, np.int64)
    else:
        # one zero row below the box keeps runs of adjacent columns apart
        roi = np.zeros((x1 - x0, rh + 1), np.int8)
        roi[:, :rh] = region.T
        d = np.diff(np.concatenate(([0], roi.ravel(), [0])))
        starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)  # ends exclusive, in box order
        s_full = (x0 + starts // (rh + 1)) * h + y0 + starts % (rh + 1)
        e_full = (x0 + (ends - 1) // (rh + 1)) * h + y0 + (ends - 1) % (rh + 1) + 1
    if s_full.size > 1:  # runs touching across a column boundary (box spans the full height)
        join = s_full[1:] == e_full[:-1]
        if join.any():
            s_full = np.concatenate(([s_full[0]], s_full[1:][~join]))
            e_full = np.concatenate((e_full[:-1][~join], [e_full[-1]]))
    edges = np.empty(2 * s_full.size + 2, dtype=np.int64)
    edges[0], edges[-1] = 0, h * w
    edges[1:-1:2], edges[2:-1:2] = s_full, e_full
    counts = np.diff(edges).tolist()
    if len(counts) > 1 and counts[-1] == 0:  # pycocotools writes no trailing empty run
        counts.pop()
    rle = mask_utils.frPyObjects({"size": [h, w], "counts": counts}, h, w)
    return {"size": [h, w], "counts": rle["counts"].decode("ascii")}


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
