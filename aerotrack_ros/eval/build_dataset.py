"""``aerotrack-build-dataset``: AeroVIS-style YouTube-VIS GT from box-level MOT ground truth.

Without images the masks are the GT boxes (rectangles clipped to the image; ``info.mask_source``
= "box"). With images and a segmenter, masks come from ``segment(image_rgb, boxes)`` prompted by
the GT boxes (x1, y1, x2, y2), like the paper's AeroVIS construction.
"""

from __future__ import annotations

import argparse
import glob
import importlib
import json
import logging
import sys
from collections.abc import Callable
from collections.abc import Sequence as Seq
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aerotrack_ros import rle
from aerotrack_ros.eval.boxmask import box_rle, clip_box
from aerotrack_ros.eval.mot_formats import (
    AEROVIS_CATEGORIES,
    DEFAULT_SIZE,
    FORMATS,
    Sequence,
    parse_category_map,
    read_sequence,
)
from aerotrack_ros.outputs import check_outputs, describe, write_text

LOG = logging.getLogger(__name__)
MAX_PIXELS = 2**31 - 1  # a COCO RLE's run lengths are 32-bit: a larger frame overflows pycocotools
SegmentFn = Callable[[np.ndarray, list[tuple[float, float, float, float]]], list[np.ndarray]]


@dataclass
class BuildConfig:
    """How to turn box GT into YouTube-VIS GT."""

    fmt: str
    height: int | None = None
    width: int | None = None
    category_map: dict[int, str] | None = None  # source class → category name
    categories: tuple[str, ...] = AEROVIS_CATEGORIES  # output categories, ids 1..n in this order
    images: str | None = None  # glob, may contain {seq}; sorted files = frames 1..n


def _frames(pattern: str, seq: str) -> list[str]:
    files = sorted(glob.glob(pattern.replace("{seq}", seq)))
    if not files:
        raise ValueError(f"no images match {pattern.replace('{seq}', seq)!r} for sequence {seq}")
    return files


def _glob_root(pattern: str) -> Path:
    """The folder an image glob reads from (its leading parts without a wildcard or {seq})."""
    parts = []
    for part in Path(pattern).parts:
        if glob.has_magic(part) or "{seq}" in part:
            break
        parts.append(part)
    return Path(*parts) if parts else Path(".")


def _read_rgb(path: str) -> np.ndarray:
    import cv2

    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"cannot read image {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _segment_frame(segment: SegmentFn, image: np.ndarray, boxes: list, where: str) -> list[dict | None]:
    masks = segment(image, boxes)
    if len(masks) != len(boxes):
        raise ValueError(f"{where}: segmenter returned {len(masks)} masks for {len(boxes)} boxes")
    out = []
    for k, m in enumerate(masks):
        m = np.asarray(m)
        if m.shape != image.shape[:2]:
            raise ValueError(f"{where}: segmenter mask {k} has shape {m.shape}, image is {image.shape[:2]}")
        out.append(rle.encode(m > 0) if (m > 0).any() else None)
    return out


def build_video(seq: Sequence, vid: int, cfg: BuildConfig, ann_start: int,
                segment: SegmentFn | None = None) -> tuple[dict, list[dict], dict]:
    """One sequence → (YouTube-VIS video, annotations, stats)."""
    files = _frames(cfg.images, seq.name) if cfg.images else None
    h, w = cfg.height, cfg.width
    if files:
        h, w = _read_rgb(files[0]).shape[:2]
    if h is None or w is None:
        h, w = DEFAULT_SIZE.get(cfg.fmt, (None, None))
    if h is None or w is None:
        raise ValueError(f"sequence {seq.name}: image size unknown; pass --width/--height or --images")
    if h * w > MAX_PIXELS:
        raise ValueError(f"sequence {seq.name}: image size {w}x{h} is above {MAX_PIXELS} pixels "
                         "(COCO RLE counts are 32-bit; pass the real --width/--height)")
    length = len(files) if files else seq.max_frame
    if length < seq.max_frame:
        raise ValueError(f"sequence {seq.name}: GT reaches frame {seq.max_frame} but only {length} images")
    cat_ids = {name: i + 1 for i, name in enumerate(cfg.categories)}
    segs = {t.target_id: [None] * length for t in seq.tracks}
    empty = 0
    for t in seq.tracks:
        for f, box in t.boxes.items():
            segs[t.target_id][f] = box_rle(*box, h, w)
            empty += segs[t.target_id][f] is None
    if segment is not None and files:
        for f, path in enumerate(files):
            tracks = [t for t in seq.tracks if f in t.boxes and segs[t.target_id][f] is not None]
            if not tracks:
                continue
            boxes = []
            for t in tracks:
                x0, x1, y0, y1 = clip_box(*t.boxes[f], h, w)
                boxes.append((float(x0), float(y0), float(x1), float(y1)))
            masks = _segment_frame(segment, _read_rgb(path), boxes, f"{seq.name} frame {f + 1}")
            for t, m in zip(tracks, masks):
                segs[t.target_id][f] = m
                empty += m is None
    anns = []
    for k, t in enumerate(seq.tracks):
        s = segs[t.target_id]
        if all(x is None for x in s):
            LOG.warning("%s: target %d has no mask inside the image; not written", seq.name, t.target_id)
            continue
        areas = [None if x is None else rle.area(x) for x in s]
        anns.append({"id": ann_start + k, "video_id": vid, "category_id": cat_ids[t.category], "iscrowd": 0,
                     "height": h, "width": w, "segmentations": s, "areas": areas,
                     "source_target_id": t.target_id})
    names = [Path(p).name for p in files] if files else [f"{seq.name}/{i + 1:06d}.jpg" for i in range(length)]
    video = {"id": vid, "name": seq.name, "length": length, "width": w, "height": h, "file_names": names}
    return video, anns, {"empty_masks": empty, "skipped_boxes": seq.skipped}


def build(paths: Seq[str | Path], cfg: BuildConfig, segment: SegmentFn | None = None) -> dict:
    """Box GT files (one per sequence) → YouTube-VIS GT dict."""
    if cfg.fmt not in FORMATS:
        raise ValueError(f"unknown format {cfg.fmt!r} (choose from {', '.join(FORMATS)})")
    cmap = cfg.category_map if cfg.category_map is not None else FORMATS[cfg.fmt].default_map
    unknown = sorted({n for n in cmap.values() if n not in cfg.categories})
    if unknown:
        raise ValueError(f"category map names {unknown} are not output categories {list(cfg.categories)}")
    if segment is not None and not cfg.images:
        raise ValueError("a segmenter needs the images (--images)")
    gt: dict = {"info": {"mask_source": "segmenter" if segment is not None else "box", "source_format": cfg.fmt},
                "videos": [], "annotations": [],
                "categories": [{"id": i + 1, "name": n} for i, n in enumerate(cfg.categories)]}
    stats = {}
    next_id = 1
    for vid, path in enumerate(paths, 1):
        seq = read_sequence(path, cfg.fmt, cmap)
        video, anns, st = build_video(seq, vid, cfg, next_id, segment)
        next_id += len(seq.tracks)
        gt["videos"].append(video)
        gt["annotations"].extend(anns)
        stats[seq.name] = {**st, "tracks": len(anns)}
    gt["info"]["sequences"] = stats
    return gt


def _load_segmenter(spec: str) -> SegmentFn:
    mod, _, attr = spec.partition(":")
    try:
        factory = getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"--segmenter {spec!r}: cannot load ({exc})") from None
    return factory()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="aerotrack-build-dataset", description=__doc__.splitlines()[0])
    p.add_argument("inputs", nargs="+", help="GT text files, one per sequence (directories: all *.txt)")
    p.add_argument("--format", required=True, choices=sorted(FORMATS), dest="fmt")
    p.add_argument("--output", "-o", required=True, help="YouTube-VIS GT JSON to write")
    p.add_argument("--width", type=int)
    p.add_argument("--height", type=int)
    p.add_argument("--category-map", help="source class → category name, e.g. 1=car,2=truck,3=bus")
    p.add_argument("--categories", help="output categories in id order (default: the 9 AeroVIS categories)")
    p.add_argument("--images", help="image glob per sequence, may contain {seq}, e.g. 'imgs/{seq}/*.jpg'")
    p.add_argument("--segmenter", help="MODULE:FACTORY returning segment(image_rgb, boxes) -> list[mask]")
    args = p.parse_args(argv)
    try:
        if (args.width is None) != (args.height is None) or any(v is not None and v <= 0
                                                                 for v in (args.width, args.height)):
            raise ValueError("--width and --height must be given together as positive integers")
        paths: list[Path] = []
        for item in args.inputs:
            q = Path(item)
            paths.extend(sorted(q.glob("*.txt")) if q.is_dir() else [q])
        image_dirs = [_glob_root(args.images)] if args.images else []
        check_outputs([*args.inputs, *paths, *image_dirs], {"--output": args.output})
        cats = tuple(c.strip() for c in args.categories.split(",") if c.strip()) if args.categories \
            else AEROVIS_CATEGORIES
        cfg = BuildConfig(args.fmt, args.height, args.width,
                          parse_category_map(args.category_map) if args.category_map else None, cats, args.images)
        segment = _load_segmenter(args.segmenter) if args.segmenter else None
        gt = build(paths, cfg, segment)
        write_text(args.output, json.dumps(gt))  # whole or not at all: an earlier file stays on failure
    except OSError as exc:
        print(f"aerotrack-build-dataset: error: {describe(exc)}", file=sys.stderr)
        return 1
    except ValueError as exc:
        print(f"aerotrack-build-dataset: error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.output}: {len(gt['videos'])} videos, {len(gt['annotations'])} tracks, "
          f"masks from {gt['info']['mask_source']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
