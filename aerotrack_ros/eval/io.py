"""Loading and validation of YouTube-VIS ground truth and results (nothing is silently dropped)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from aerotrack_ros.eval.rle_check import normalize_rle


@dataclass
class Video:
    """One YouTube-VIS video: ``length`` frames of ``height`` x ``width`` pixels."""

    id: int
    length: int
    width: int
    height: int


@dataclass
class Track:
    """A GT annotation or a predicted track; ``segs[t]`` is a pycocotools RLE (bytes counts) or None."""

    key: int  # annotation id (GT) or entry index in the results list (predictions)
    category_id: int
    segs: list[dict | None]
    score: float = 1.0
    iscrowd: bool = False


@dataclass
class EvalData:
    """Validated GT + results, grouped per video; predictions sorted by descending score (stable)."""

    videos: dict[int, Video]
    categories: dict[int, str]
    gt: dict[int, list[Track]] = field(default_factory=dict)
    preds: dict[int, list[Track]] = field(default_factory=dict)


def load_json(path: str | Path, what: str) -> object:
    """Read a JSON file; ValueError naming the file on a missing file or malformed JSON."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ValueError(f"{what} {path}: not UTF-8 text") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{what} {path}: malformed JSON at line {exc.lineno} column {exc.colno}: "
                         f"{exc.msg}") from None


def _int(value: object, where: str, positive: bool = False) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{where}: expected an integer, got {value!r:.40}")
    if positive and value <= 0:
        raise ValueError(f"{where}: expected a positive integer, got {value}")
    return value


def _list(obj: dict, key: str, where: str) -> list:
    if key not in obj:
        raise ValueError(f"{where}: missing field '{key}'")
    if not isinstance(obj[key], list):
        raise ValueError(f"{where}.{key}: expected a list, got {type(obj[key]).__name__}")
    return obj[key]


def _dict(entry: object, where: str, keys: tuple[str, ...]) -> dict:
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: expected an object, got {type(entry).__name__}")
    for key in keys:
        if key not in entry:
            raise ValueError(f"{where}: missing field '{key}'")
    return entry


def _segs(raw: object, video: Video, where: str) -> list[dict | None]:
    if not isinstance(raw, list):
        raise ValueError(f"{where}.segmentations: expected a list, got {type(raw).__name__}")
    if len(raw) != video.length:
        raise ValueError(f"{where}.segmentations: {len(raw)} frames but video {video.id} has "
                         f"{video.length} frames (frame-count mismatch)")
    return [None if s is None else normalize_rle(s, video.height, video.width, f"{where}.segmentations[{t}]")
            for t, s in enumerate(raw)]


def parse_gt(obj: object, source: str = "GT") -> EvalData:
    """Validate a YouTube-VIS GT dict; ValueError naming ``source``, entry index and field."""
    if not isinstance(obj, dict):
        raise ValueError(f"{source}: expected a JSON object with videos/categories/annotations")
    videos: dict[int, Video] = {}
    for i, v in enumerate(_list(obj, "videos", source)):
        where = f"{source}: videos[{i}]"
        v = _dict(v, where, ("id", "length", "width", "height"))
        vid = _int(v["id"], f"{where}.id")
        if vid in videos:
            raise ValueError(f"{where}.id: duplicate video id {vid}")
        videos[vid] = Video(vid, _int(v["length"], f"{where}.length", True),
                            _int(v["width"], f"{where}.width", True), _int(v["height"], f"{where}.height", True))
    categories: dict[int, str] = {}
    for i, c in enumerate(_list(obj, "categories", source)):
        where = f"{source}: categories[{i}]"
        c = _dict(c, where, ("id", "name"))
        cid = _int(c["id"], f"{where}.id")
        if cid in categories:
            raise ValueError(f"{where}.id: duplicate category id {cid}")
        if not isinstance(c["name"], str) or not c["name"]:
            raise ValueError(f"{where}.name: expected a non-empty string")
        categories[cid] = c["name"]
    data = EvalData(videos, categories, {v: [] for v in videos}, {v: [] for v in videos})
    seen: set[int] = set()
    for i, a in enumerate(_list(obj, "annotations", source)):
        where = f"{source}: annotations[{i}]"
        a = _dict(a, where, ("id", "video_id", "category_id", "segmentations"))
        aid = _int(a["id"], f"{where}.id")
        if aid in seen:
            raise ValueError(f"{where}.id: duplicate annotation id {aid}")
        seen.add(aid)
        vid = _int(a["video_id"], f"{where}.video_id")
        if vid not in videos:
            raise ValueError(f"{where}.video_id: unknown video id {vid}")
        cid = _int(a["category_id"], f"{where}.category_id")
        if cid not in categories:
            raise ValueError(f"{where}.category_id: unknown category id {cid}")
        crowd = a.get("iscrowd", 0)
        if crowd not in (0, 1) or isinstance(crowd, float):
            raise ValueError(f"{where}.iscrowd: expected 0 or 1, got {crowd!r:.20}")
        data.gt[vid].append(Track(aid, cid, _segs(a["segmentations"], videos[vid], where), 1.0, bool(crowd)))
    return data


def parse_results(obj: object, data: EvalData, source: str = "results") -> EvalData:
    """Validate a YouTube-VIS results list against the GT in ``data`` and add it (sorted by score)."""
    if not isinstance(obj, list):
        raise ValueError(f"{source}: expected a JSON list of results, got {type(obj).__name__}")
    preds: dict[int, list[Track]] = {v: [] for v in data.videos}
    for i, r in enumerate(obj):
        where = f"{source}: [{i}]"
        r = _dict(r, where, ("video_id", "category_id", "score", "segmentations"))
        vid = _int(r["video_id"], f"{where}.video_id")
        if vid not in data.videos:
            raise ValueError(f"{where}.video_id: unknown video id {vid} (not in GT)")
        cid = _int(r["category_id"], f"{where}.category_id")
        if cid not in data.categories:
            raise ValueError(f"{where}.category_id: unknown category id {cid} (not in GT)")
        score = r["score"]
        if isinstance(score, bool) or not isinstance(score, (int, float)):
            raise ValueError(f"{where}.score: expected a number, got {score!r:.40}")
        if not math.isfinite(score) or not 0.0 <= score <= 1.0:
            raise ValueError(f"{where}.score: {score} is outside [0, 1] or not finite")
        preds[vid].append(Track(i, cid, _segs(r["segmentations"], data.videos[vid], where), float(score)))
    for vid, tracks in preds.items():
        tracks.sort(key=lambda tr: -tr.score)  # stable: ties keep file order, like np.argsort(mergesort)
    data.preds = preds
    return data


def load(gt_path: str | Path, results_path: str | Path) -> EvalData:
    """Load and validate GT and results files."""
    data = parse_gt(load_json(gt_path, "GT"), f"GT {gt_path}")
    return parse_results(load_json(results_path, "results"), data, f"results {results_path}")
