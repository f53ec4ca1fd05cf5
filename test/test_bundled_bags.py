"""Replay of every bundled bag: one result per input frame, and identities kept across segments."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pycocotools import mask as mask_utils

from aerotrack_ros.bag import open_bag
from aerotrack_ros.cli.replay import main

BAGS = Path(__file__).resolve().parents[1] / "bags"
DELTA = 25


def _rle(seg: dict) -> dict:
    return {"size": seg["size"], "counts": seg["counts"].encode()}


def ids_per_segment(gt: dict, results: list[dict]) -> dict[int, list[int | None]]:
    """GT track id → per segment, the predicted global id covering it in most frames (IoU > 0.3)."""
    n = gt["videos"][0]["length"]
    votes: dict[int, dict[int, list]] = {a["id"]: {} for a in gt["annotations"]}
    for i in range(n):
        g = [(a["id"], a["segmentations"][i]) for a in gt["annotations"] if a["segmentations"][i]]
        p = [(r["track_id"], r["segmentations"][i]) for r in results if r["segmentations"][i]]
        if not g:
            continue
        iou = (mask_utils.iou([_rle(s) for _, s in p], [_rle(s) for _, s in g], [0] * len(g))
               if p else np.zeros((0, len(g))))
        for k, (gid, _) in enumerate(g):
            best = int(np.argmax(iou[:, k])) if len(p) else -1
            hit = p[best][0] if best >= 0 and iou[best, k] > 0.3 else None
            votes[gid].setdefault(i // DELTA, []).append(hit)
    return {gid: [max(set(v), key=v.count) for _, v in sorted(segs.items())] for gid, segs in votes.items()}


@pytest.mark.parametrize("name", ["light_pan.mcap", "occlusion", "dense.mcap", "raw_short.mcap"])
def test_bundled_bag_replay(tmp_path: Path, name: str) -> None:
    bag = BAGS / name
    gt = json.loads((BAGS / (name.removesuffix(".mcap") + ".gt.json")).read_text())
    n = gt["videos"][0]["length"]
    assert main([str(bag), "--output", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"),
                 "--no-progress", "-p", "publish_overlay:=false"]) == 0
    with open_bag(tmp_path / "o.mcap") as r:
        assert r.message_count("/aerotrack/instances") == n == r.message_count("/aerotrack/label_image")
    results = json.loads((tmp_path / "r.json").read_text())
    assert results and all(len(t["segmentations"]) == n for t in results)
    if n < 3 * DELTA:
        return
    segments = -(-n // DELTA)
    kept = []
    for gid, per_seg in ids_per_segment(gt, results).items():
        tracked = [x for x in per_seg if x is not None]
        if len(per_seg) == segments and len(tracked) >= max(3, 2 * segments // 3):
            kept.append((gid, len(set(tracked)) == 1))
    # vehicles followed through most segments exist, and at least one keeps a single global id
    assert kept and any(ok for _, ok in kept), kept
