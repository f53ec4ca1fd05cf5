"""Rectangle masks as COCO RLE, built directly from run lengths.

Hand-written because rasterising a full H x W frame per box (or pycocotools' polygon path for
bboxes, which can be off by a pixel) is slow or inexact; a column-major rectangle is three runs.
"""

from __future__ import annotations

import math

from pycocotools import mask as mask_utils


def clip_box(x: float, y: float, w: float, h: float, height: int, width: int) -> tuple[int, int, int, int]:
    """Pixel rectangle [x0, x1) x [y0, y1) covered by a box, clipped to the image (may be empty)."""
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        raise ValueError(f"box ({x}, {y}, {w}, {h}) is not finite")
    x0 = min(max(round(float(x)), 0), width)
    y0 = min(max(round(float(y)), 0), height)
    x1 = min(max(round(float(x + w)), 0), width)
    y1 = min(max(round(float(y + h)), 0), height)
    return x0, max(x1, x0), y0, max(y1, y0)


def box_rle(x: float, y: float, w: float, h: float, height: int, width: int) -> dict | None:
    """COCO compressed RLE ``{"size", "counts": str}`` of a box clipped to the image; None if empty."""
    x0, x1, y0, y1 = clip_box(x, y, w, h, height, width)
    bw, bh = x1 - x0, y1 - y0
    if bw == 0 or bh == 0:
        return None
    start = x0 * height + y0
    counts = [start]
    for _ in range(bw - 1):
        counts += [bh, height - bh]
    counts += [bh, height * width - start - bw * height + (height - bh)]
    rle = mask_utils.frPyObjects({"size": [height, width], "counts": counts}, height, width)
    return {"size": [height, width], "counts": rle["counts"].decode("ascii")}
