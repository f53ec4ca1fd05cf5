"""Box geometry shared by the Recognizer post-processing, LIA and the baselines (x1, y1, x2, y2, continuous).

One IoU, one validity rule: a box is valid when its four coordinates are finite and x2 > x1, y2 > y1.
"""

from __future__ import annotations

import numpy as np

Box = tuple[float, float, float, float]  # x1, y1, x2, y2 in pixels, continuous coordinates


def as_boxes(boxes: object) -> np.ndarray:
    """(n, 4) float64 array of boxes; ``ValueError`` when the values are not numbers in rows of four."""
    try:
        arr = np.asarray(boxes, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"boxes must be numbers (x1, y1, x2, y2), got {boxes!r:.80}") from None
    if arr.size == 0:
        return arr.reshape(0, 4)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"boxes must have 4 values each (x1, y1, x2, y2), got shape {arr.shape}")
    return arr


def valid_rows(boxes: np.ndarray) -> np.ndarray:
    """Bool per row of an (n, 4) array: finite coordinates and x2 > x1, y2 > y1 (the one validity rule)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(boxes).all(axis=1) & (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])


def areas(boxes: np.ndarray) -> np.ndarray:
    return (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])


def box_iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU between every box of ``a`` (n, 4) and ``b`` (m, 4); 0 where the union is empty."""
    a, b = np.asarray(a, dtype=np.float64).reshape(-1, 4), np.asarray(b, dtype=np.float64).reshape(-1, 4)
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    union = areas(a)[:, None] + areas(b)[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def clip_to_image(boxes: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """Boxes clipped to an H x W image (a box entirely outside becomes invalid: zero width or height)."""
    h, w = image_size
    out = boxes.copy()
    out[:, [0, 2]] = np.clip(out[:, [0, 2]], 0.0, float(w))
    out[:, [1, 3]] = np.clip(out[:, [1, 3]], 0.0, float(h))
    return out


def check_box(box: object, image_size: tuple[int, int] | None = None, name: str = "box") -> Box:
    """Return ``box`` as floats or raise ``ValueError`` naming the offending value.

    Rejects non-numbers, NaN/inf, inverted or zero-area boxes and, with ``image_size`` (H, W), boxes
    that lie entirely outside the image.
    """
    try:
        values = tuple(float(v) for v in box)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 4 numbers (x1, y1, x2, y2), got {box!r}") from None
    if len(values) != 4:
        raise ValueError(f"{name} must have 4 values (x1, y1, x2, y2), got {box!r}")
    arr = np.asarray([values])
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} has a non-finite coordinate: {box!r}")
    if not valid_rows(arr)[0]:
        raise ValueError(f"{name} is inverted or has zero area (need x2 > x1, y2 > y1): {box!r}")
    if image_size is not None and not valid_rows(clip_to_image(arr, image_size))[0]:
        raise ValueError(f"{name} {box!r} lies outside the {image_size[1]}x{image_size[0]} image")
    return values  # type: ignore[return-value]
