"""Readers for box-level UAV/MOT ground truth: MOTChallenge, UAVDT and VisDrone-MOT text files."""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

LOG = logging.getLogger(__name__)

AEROVIS_CATEGORIES = ("person", "car", "truck", "bus", "bicycle", "motorcycle", "tricycle", "boat", "vehicle")


@dataclass(frozen=True)
class MotFormat:
    """Column layout of one format: index of the class column, an optional 'keep' flag column
    (rows where it is 0 are ignore-regions), the minimum column count and the default class map."""

    class_col: int
    keep_col: int | None
    min_cols: int
    default_map: dict[int, str]


FORMATS: dict[str, MotFormat] = {
    # frame, id, x, y, w, h, conf (0 = ignore), class, visibility
    "mot": MotFormat(7, 6, 8, {1: "person", 2: "person", 3: "car", 4: "bicycle", 5: "motorcycle", 7: "person"}),
    # frame, id, x, y, w, h, out_of_view, occlusion, category (1 car, 2 truck, 3 bus)
    "uavdt": MotFormat(8, None, 9, {1: "car", 2: "truck", 3: "bus"}),
    # frame, id, x, y, w, h, score (0 = ignored region), category, truncation, occlusion
    "visdrone": MotFormat(7, 6, 8, {1: "person", 2: "person", 3: "bicycle", 4: "car", 5: "car", 6: "truck",
                                    7: "tricycle", 8: "tricycle", 9: "bus", 10: "motorcycle"}),
}
DEFAULT_SIZE = {"uavdt": (540, 1024)}  # (height, width)


@dataclass
class BoxTrack:
    """One target: AeroVIS category name and its boxes (x, y, w, h) keyed by 0-based frame index."""

    target_id: int
    category: str
    boxes: dict[int, tuple[float, float, float, float]] = field(default_factory=dict)


@dataclass
class Sequence:
    """Tracks of one sequence file, the last frame seen and what was skipped (by source class)."""

    name: str
    tracks: list[BoxTrack]
    max_frame: int
    skipped: dict[str, int] = field(default_factory=dict)


def parse_category_map(text: str) -> dict[int, str]:
    """``"1=car,2=truck,3=bus"`` → {1: "car", ...}; ValueError naming the bad item."""
    out: dict[int, str] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, name = item.partition("=")
        try:
            cls = int(key)
        except ValueError:
            raise ValueError(f"--category-map item {item!r}: source class must be an integer") from None
        if not sep or not name.strip():
            raise ValueError(f"--category-map item {item!r}: expected CLASS=NAME")
        out[cls] = name.strip()
    if not out:
        raise ValueError(f"--category-map {text!r} is empty")
    return out


def read_sequence(path: str | Path, fmt: str, category_map: dict[int, str] | None = None) -> Sequence:
    """Read one GT text file; ValueError naming file:line for malformed rows or duplicate (frame, id)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r} (choose from {', '.join(FORMATS)})")
    spec = FORMATS[fmt]
    cmap = spec.default_map if category_map is None else category_map
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read ({exc})") from None
    rows: dict[int, list[tuple[int, int, tuple[float, float, float, float], int]]] = {}
    skipped: Counter[str] = Counter()
    seen: set[tuple[int, int]] = set()
    max_frame = 0
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        cols = [c.strip() for c in line.replace(" ", ",").split(",") if c.strip()]
        where = f"{path}:{n}"
        if len(cols) < spec.min_cols:
            raise ValueError(f"{where}: expected at least {spec.min_cols} columns for {fmt}, got {len(cols)}")
        try:
            vals = [float(c) for c in cols]
        except ValueError:
            raise ValueError(f"{where}: non-numeric value in {line.strip()!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"{where}: non-finite value in {line.strip()!r}")
        frame, tid, cls = int(vals[0]), int(vals[1]), int(vals[spec.class_col])
        if frame < 1:
            raise ValueError(f"{where}: frame {frame} < 1 (frames are 1-based)")
        if vals[4] < 0 or vals[5] < 0:
            raise ValueError(f"{where}: negative box size {vals[4]} x {vals[5]}")
        if (frame, tid) in seen:
            raise ValueError(f"{where}: duplicate box for target {tid} in frame {frame}")
        seen.add((frame, tid))
        max_frame = max(max_frame, frame)
        if spec.keep_col is not None and vals[spec.keep_col] == 0:
            skipped["ignore-flag"] += 1
            continue
        if cls not in cmap:
            skipped[f"class {cls}"] += 1
            continue
        rows.setdefault(tid, []).append((frame - 1, cls, (vals[2], vals[3], vals[4], vals[5]), n))
    tracks = []
    for tid, items in sorted(rows.items()):
        names = Counter(cmap[c] for _, c, _, _ in items)
        name = names.most_common(1)[0][0]
        if len(names) > 1:
            LOG.warning("%s: target %d has boxes of several categories %s; using %s", path, tid, dict(names), name)
        tracks.append(BoxTrack(tid, name, {f: box for f, _, box, _ in items}))
    if skipped:
        LOG.info("%s: skipped %s", path, dict(skipped))
    return Sequence(sequence_name(path), tracks, max_frame, dict(skipped))


def sequence_name(path: Path) -> str:
    """``M0101_gt_whole.txt`` → ``M0101``; MOTChallenge ``MOT17-02/gt/gt.txt`` → ``MOT17-02``."""
    stem = path.name.split(".")[0]
    if stem == "gt" and path.parent.name == "gt" and path.parent.parent.name:
        return path.parent.parent.name
    for suffix in ("_gt_whole", "_gt"):
        if stem.endswith(suffix) and len(stem) > len(suffix):
            return stem[: -len(suffix)]
    return stem
