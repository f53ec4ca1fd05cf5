"""A YouTube-VIS dataset on disk: GT JSON(s) and, per video, its frames (a bag or an image folder).

Several GT files are merged into one (videos renumbered 1..n in order, categories matched by name).
A video's frames are looked up under a root folder (default: the GT file's folder) by the video's
name (``name``, else the folder of ``file_names[0]``, else the GT file's stem without ``.gt``):
``ROOT/NAME.mcap``, a rosbag2 directory ``ROOT/NAME/`` (``metadata.yaml``), or an image folder
(``ROOT/NAME/`` with images, or the files ``file_names`` list relative to ROOT). This covers
``aerotrack-build-dataset`` output (``--images 'imgs/{seq}/*.jpg'`` → ``--frames imgs``) and the
bundled ``bags/NAME.mcap`` + ``bags/NAME.gt.json``.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field
from pathlib import Path

from aerotrack_ros.bag.names import stem_of_gt
from aerotrack_ros.eval.io import load_json, parse_gt

LOG = logging.getLogger(__name__)
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


@dataclass
class VideoFrames:
    """Where one video's frames are: ``kind`` "bag" (``path``) or "images" (``images`` in order)."""

    kind: str
    path: Path
    images: list[Path] = field(default_factory=list)


@dataclass
class DatasetVideo:
    id: int  # id in the merged GT
    name: str
    length: int
    width: int
    height: int
    source: Path  # the GT file it came from
    source_id: int  # its id there
    frames: VideoFrames | None = None


@dataclass
class Dataset:
    gt: dict  # merged YouTube-VIS GT
    videos: list[DatasetVideo]

    @property
    def categories(self) -> list[tuple[int, str]]:
        return [(int(c["id"]), str(c["name"])) for c in self.gt["categories"]]

    def video_categories(self, vid: int) -> list[int]:
        """Category ids with a non-crowd GT track in video ``vid`` (the paper queries these), sorted."""
        return sorted({a["category_id"] for a in self.gt["annotations"]
                       if a["video_id"] == vid and not a.get("iscrowd", 0)})


def is_bag(path: Path) -> bool:
    """A bare .mcap file or a rosbag2 directory (metadata.yaml)."""
    return (path.is_file() and path.suffix == ".mcap") or (path.is_dir() and (path / "metadata.yaml").is_file())


def _video_name(v: dict, gt_path: Path, n_videos: int) -> str:
    if isinstance(v.get("name"), str) and v["name"]:
        return v["name"]
    names = v.get("file_names") or []
    if names and isinstance(names[0], str) and Path(names[0]).parent.name:
        return Path(names[0]).parent.name
    stem = stem_of_gt(gt_path)
    return stem if n_videos == 1 else f"{stem}_{v['id']}"


def _images_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def find_frames(v: dict, name: str, root: Path, gt_path: Path, n_videos: int) -> VideoFrames | None:
    """The frames of one GT video under ``root`` (see the module docstring), or None."""
    stem = stem_of_gt(gt_path)
    names = [name] + ([stem] if n_videos == 1 and stem != name else [])
    for n in names:
        for cand in (root / f"{n}.mcap", root / n):
            if is_bag(cand):
                return VideoFrames("bag", cand)
    files = v.get("file_names") or []
    listed = [root / f for f in files if isinstance(f, str)]
    if files and len(listed) == len(files) and all(p.is_file() for p in listed):
        return VideoFrames("images", listed[0].parent, listed)
    for n in names:
        folder = root / n
        if folder.is_dir():
            if files and all(isinstance(f, str) and (folder / Path(f).name).is_file() for f in files):
                return VideoFrames("images", folder, [folder / Path(f).name for f in files])
            images = _images_in(folder)
            if images:
                return VideoFrames("images", folder, images)
            sub = sorted(p for p in folder.glob("*.mcap"))
            if len(sub) == 1:
                return VideoFrames("bag", sub[0])
    return None


def load_dataset(gt_paths: list[str | Path], frames_root: str | Path | None = None,
                 need_frames: bool = True) -> Dataset:
    """Load and merge GT files, resolve every video's frames; ValueError (one line) on any problem."""
    if not gt_paths:
        raise ValueError("no dataset given")
    merged: dict = {"videos": [], "categories": [], "annotations": []}
    cat_by_name: dict[str, int] = {}
    videos: list[DatasetVideo] = []
    seen_names: dict[str, Path] = {}
    for raw in gt_paths:
        path = Path(raw)
        doc = load_json(path, "GT")
        parse_gt(doc, f"GT {path}")  # full validation, errors name the file and entry
        assert isinstance(doc, dict)
        cat_map: dict[int, int] = {}
        for c in doc["categories"]:
            key = c["name"].strip().lower()
            if key not in cat_by_name:  # a new name keeps its id unless another name holds it
                used = set(cat_by_name.values())
                cat_by_name[key] = c["id"] if c["id"] not in used else max(used) + 1
                merged["categories"].append({"id": cat_by_name[key], "name": c["name"]})
            cat_map[c["id"]] = cat_by_name[key]
        vid_map: dict[int, int] = {}
        root = Path(frames_root) if frames_root is not None else path.parent
        for v in doc["videos"]:
            new_id = len(merged["videos"]) + 1
            vid_map[v["id"]] = new_id
            name = _video_name(v, path, len(doc["videos"]))
            if name in seen_names:
                raise ValueError(f"GT {path}: video name {name!r} appears twice in the dataset "
                                 f"(also in {seen_names[name]}); give the videos distinct 'name' fields")
            seen_names[name] = path
            nv = {**copy.deepcopy(v), "id": new_id, "name": name}
            merged["videos"].append(nv)
            dv = DatasetVideo(new_id, name, v["length"], v["width"], v["height"], path, v["id"])
            if need_frames:
                dv.frames = find_frames(v, name, root, path, len(doc["videos"]))
                if dv.frames is None:
                    raise ValueError(f"GT {path}: no frames for video {v['id']} ({name!r}) under {root}: expected "
                                     f"{root / name}.mcap, a rosbag2 folder or an image folder {root / name}/ "
                                     "(set --frames DIR)")
            videos.append(dv)
        for a in doc["annotations"]:
            merged["annotations"].append({**a, "id": len(merged["annotations"]) + 1,
                                          "video_id": vid_map[a["video_id"]],
                                          "category_id": cat_map[a["category_id"]]})
    merged["categories"].sort(key=lambda c: c["id"])
    return Dataset(merged, videos)


def subset(gt: dict, video_ids: set[int]) -> dict:
    """GT restricted to the videos ``video_ids`` (ids unchanged)."""
    return {**gt, "videos": [v for v in gt["videos"] if v["id"] in video_ids],
            "annotations": [a for a in gt["annotations"] if a["video_id"] in video_ids]}


def truncate(gt: dict, max_frames: int) -> dict:
    """GT cut to the first ``max_frames`` frames of every video (annotations left empty dropped)."""
    out = copy.deepcopy(gt)
    for v in out["videos"]:
        v["length"] = min(v["length"], max_frames)
        if isinstance(v.get("file_names"), list):
            v["file_names"] = v["file_names"][:max_frames]
    lengths = {v["id"]: v["length"] for v in out["videos"]}
    kept = []
    for a in out["annotations"]:
        n = lengths[a["video_id"]]
        a["segmentations"] = a["segmentations"][:n]
        for key in ("areas", "bboxes"):
            if isinstance(a.get(key), list):
                a[key] = a[key][:n]
        if any(s is not None for s in a["segmentations"]):
            kept.append(a)
    out["annotations"] = kept
    return out
