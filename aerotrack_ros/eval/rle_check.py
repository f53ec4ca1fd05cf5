"""Validation of COCO RLE masks against the video size, without decoding them to pixels.

Hand-written run-length parser (vectorised numpy) because pycocotools accepts malformed
compressed strings silently and would return wrong IoUs instead of an error.
"""

from __future__ import annotations

import numpy as np
from pycocotools import mask as mask_utils


def _compressed_run_sum(counts: bytes) -> int | None:
    """Sum of the runs of a COCO compressed RLE string, or None when the string is malformed."""
    if not counts:
        return None
    b = np.frombuffer(counts, dtype=np.uint8).astype(np.int64) - 48
    if b.min() < 0 or b.max() > 63:
        return None
    ends = (b & 0x20) == 0
    if not ends[-1]:
        return None
    last = np.flatnonzero(ends)
    starts = np.empty_like(last)
    starts[0], starts[1:] = 0, last[:-1] + 1
    k = np.arange(b.size) - np.repeat(starts, last - starts + 1)
    if k.max() > 10:  # more than 55 bits: not a valid run length
        return None
    vals = np.add.reduceat((b & 0x1F) << (5 * k), starts)
    neg = (b[last] & 0x10) != 0
    vals[neg] -= np.left_shift(np.int64(1), 5 * (k[last[neg]] + 1))
    runs = vals.copy()
    runs[3::2] = np.cumsum(vals[1::2])[1:]  # delta coding of rleFrString: x[m] += x[m-2] for m > 2
    runs[4::2] = np.cumsum(vals[2::2])[1:]
    if (runs < 0).any():
        return None
    return int(runs.sum())


def normalize_rle(seg: object, height: int, width: int, where: str) -> dict:
    """Check one RLE against (height, width) and return the pycocotools form {"size", "counts": bytes}.

    Raises ValueError naming ``where`` for any malformed or wrongly sized mask.
    """
    if not isinstance(seg, dict):
        raise ValueError(f"{where}: expected an RLE dict or null, got {type(seg).__name__}")
    size = seg.get("size")
    if not (isinstance(size, (list, tuple)) and len(size) == 2 and all(isinstance(v, int) for v in size)):
        raise ValueError(f"{where}: RLE 'size' must be [H, W] integers, got {size!r:.60}")
    if [int(size[0]), int(size[1])] != [height, width]:
        raise ValueError(f"{where}: RLE size {list(size)} does not match the video size [{height}, {width}]")
    counts = seg.get("counts")
    if isinstance(counts, list):
        if not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in counts):
            raise ValueError(f"{where}: uncompressed RLE 'counts' must be non-negative integers")
        if sum(counts) != height * width:
            raise ValueError(f"{where}: RLE runs sum to {sum(counts)}, expected H*W = {height * width}")
        obj = mask_utils.frPyObjects({"size": [height, width], "counts": counts}, height, width)
        return {"size": [height, width], "counts": obj["counts"]}
    if isinstance(counts, str):
        try:
            raw = counts.encode("ascii")
        except UnicodeEncodeError:
            raise ValueError(f"{where}: RLE 'counts' string is not ASCII") from None
    elif isinstance(counts, bytes):
        raw = counts
    else:
        raise ValueError(f"{where}: RLE 'counts' must be a string or a list, got {type(counts).__name__}")
    total = _compressed_run_sum(raw)
    if total is None:
        raise ValueError(f"{where}: RLE 'counts' string is malformed")
    if total != height * width:
        raise ValueError(f"{where}: RLE runs sum to {total}, expected H*W = {height * width} "
                         f"(mask of the wrong size)")
    return {"size": [height, width], "counts": raw}
