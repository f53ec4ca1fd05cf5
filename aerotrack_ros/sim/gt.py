"""YouTube-VIS ground truth of a generated clip (per-frame COCO RLE of each track's visible pixels)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import rle
from .config import CATEGORIES, QUERY, ScenarioConfig
from .generator import SimFrame


class YtvisGT:
    """Accumulates frames; ``to_dict()`` gives videos / categories / annotations (ids in QUERY order)."""

    def __init__(self, cfg: ScenarioConfig, video_name: str | None = None, info: dict | None = None) -> None:
        self.cfg = cfg
        self.extra_info = dict(info or {})
        self.name = video_name or cfg.name
        self.n = 0
        self.stamps: list[int] = []
        self.tracks: dict[int, dict] = {}

    def add(self, frame: SimFrame, ground: dict[int, list[float]] | None = None) -> None:
        """One frame; ``ground``: track id → [lat, lon] of its ground position (geo scenes)."""
        h, w = frame.instance_ids.shape
        for o in frame.objects:
            tr = self.tracks.setdefault(o.track_id, {"category": o.category, "seg": {}, "box": {}, "area": {}, "geo": {}})
            if ground and o.track_id in ground:
                tr["geo"][self.n] = ground[o.track_id]
            x1, y1, x2, y2 = o.visible_box
            m = np.zeros((h, w), bool)
            m[y1:y2, x1:x2] = frame.instance_ids[y1:y2, x1:x2] == o.track_id
            tr["seg"][self.n], tr["area"][self.n] = rle.encode(m), o.visible_px
            tr["box"][self.n] = [x1, y1, x2 - x1, y2 - y1]
        self.stamps.append(frame.stamp_ns)
        self.n += 1

    def to_dict(self) -> dict:
        cfg, n = self.cfg, self.n
        cat_id = {c: i + 1 for i, c in enumerate(CATEGORIES)}
        anns = []
        for tid in sorted(self.tracks):
            tr = self.tracks[tid]
            anns.append({"id": tid, "video_id": 1, "category_id": cat_id[tr["category"]], "iscrowd": 0,
                         "segmentations": [tr["seg"].get(k) for k in range(n)],
                         "areas": [tr["area"].get(k) for k in range(n)],
                         "bboxes": [tr["box"].get(k) for k in range(n)]})
            if tr["geo"]:
                anns[-1]["ground_positions"] = [tr["geo"].get(k) for k in range(n)]
        return {
            "info": {"description": f"aerotrack_ros synthetic UAV clip {self.name!r}", "query": QUERY,
                     "scenario": cfg.name, "seed": cfg.seed, "fps": cfg.fps, "stamps_ns": self.stamps,
                     "note": "category ids = 1-based position in query; boxes xywh of visible pixels",
                     **self.extra_info},
            "videos": [{"id": 1, "length": n, "width": cfg.width, "height": cfg.height,
                        "file_names": [f"{self.name}/{k:05d}.jpg" for k in range(n)]}],
            "categories": [{"id": i, "name": c} for c, i in cat_id.items()],
            "annotations": anns,
        }

    def write(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), separators=(",", ":")))
