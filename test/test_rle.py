"""RLE: the crop-mask encoder gives the same bytes as pycocotools' full scan."""

from __future__ import annotations

import numpy as np
import pytest

from aerotrack_ros import rle
from aerotrack_ros.core.lia import valid_bbox
from aerotrack_ros.core.types import CropMask


@pytest.mark.parametrize("seed", range(30))
def test_full_frame_encode_round_trips(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 60)), int(rng.integers(1, 60))
    m = np.zeros((h, w), bool)
    y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
    y1, x1 = int(rng.integers(y0, h + 1)), int(rng.integers(x0, w + 1))
    m[y0:y1, x0:x1] = rng.random((y1 - y0, x1 - x0)) < rng.uniform(0.2, 1.0)
    if seed % 5 == 0:
        m[:, x0:x1] = True  # full-height columns: runs join across column boundaries
    full = rle.encode(m)
    assert rle.encode(CropMask.from_full(m)) == full
    assert (rle.decode(full) == m).all()
    assert rle.area(full) == int(m.sum())


def test_empty_and_full_masks() -> None:
    z = np.zeros((7, 5), bool)
    assert rle.encode(CropMask.empty((7, 5))) == rle.encode(CropMask.from_full(z)) == rle.encode(z)
    o = np.ones((7, 5), bool)
    assert rle.encode(CropMask.from_full(o)) == rle.encode(o)
    with pytest.raises(ValueError, match="2-D"):
        rle.encode(np.zeros((2, 2, 2), bool))


@pytest.mark.parametrize("seed", range(20))
def test_crop_mask_encoder_equals_full_scan(seed: int) -> None:
    """Masks travel as (box, crop): the RLE from the crop is pycocotools' full-frame RLE, byte for byte."""
    rng = np.random.default_rng(100 + seed)
    h, w = int(rng.integers(1, 80)), int(rng.integers(1, 80))
    ch, cw = int(rng.integers(1, 30)), int(rng.integers(1, 30))
    crop = rng.random((ch, cw)) < rng.uniform(0.1, 1.0)
    x0, y0 = int(rng.integers(-10, w)), int(rng.integers(-10, h))  # may stick out of the image: cut
    cm = CropMask.from_crop(crop, x0, y0, (h, w))
    full = np.zeros((h, w), bool)
    ys, xs = np.nonzero(crop)
    keep = (ys + y0 >= 0) & (ys + y0 < h) & (xs + x0 >= 0) & (xs + x0 < w)
    full[ys[keep] + y0, xs[keep] + x0] = True
    assert (cm.full() == full).all() and cm.area == int(full.sum())
    assert rle.encode(cm) == rle.encode(full)
    assert cm.box == valid_bbox(full, 1.0)
    assert valid_bbox(cm, 1.0) == valid_bbox(full, 1.0)
    assert valid_bbox(cm, 0.01) == valid_bbox(full, 0.01)
    assert CropMask.from_full(full).box == cm.box


@pytest.mark.parametrize("seed", range(20))
def test_batched_encoder_equals_full_scan(seed: int) -> None:
    """One frame's masks encoded in one batch: per mask the bytes of pycocotools' full-frame scan,
    with empty masks, full-height crops (runs joining across columns) and touching objects among them."""
    from pycocotools import mask as mask_utils

    from aerotrack_ros.core.types import CropMask

    rng = np.random.default_rng(200 + seed)
    h, w = int(rng.integers(1, 60)), int(rng.integers(1, 60))
    masks = [CropMask.empty((h, w))]
    for _ in range(int(rng.integers(1, 9))):
        ch = h if rng.random() < 0.3 else int(rng.integers(1, h + 1))
        cw = int(rng.integers(1, w + 1))
        crop = rng.random((ch, cw)) < rng.choice([0.3, 0.9, 1.0])
        masks.append(CropMask.from_crop(crop, int(rng.integers(0, w)), int(rng.integers(0, h - ch + 1)), (h, w)))
    rng.shuffle(masks)
    got = rle.encode_many(masks)
    assert got == [rle.encode(m) for m in masks]
    for m, r in zip(masks, got, strict=True):
        full = np.asfortranarray(m.full().astype(np.uint8))
        assert r["counts"] == mask_utils.encode(full)["counts"].decode("ascii")
    assert rle.encode_many([]) == []
    with pytest.raises(ValueError, match="one image size"):
        rle.encode_many([CropMask.empty((h, w)), CropMask.empty((h + 1, w))])
