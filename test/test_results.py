"""YouTube-VIS results: spilled per track, written track by track, equal to json.dumps of the entries."""

from __future__ import annotations

import io
import json

import numpy as np

from aerotrack_ros import rle
from aerotrack_ros.core.types import CropMask, FrameResult, Instance
from aerotrack_ros.results import YtvisResults


def frame(i: int, gids: list[int]) -> FrameResult:
    insts = []
    for g in gids:
        m = CropMask.from_crop(np.ones((3 + g, 4), bool), 2 * g + i % 5, 3, (40, 60))
        insts.append(Instance(g, g, "car" if g % 2 else "truck", 0.5 + 0.01 * g + 0.001 * i, m, m.box))  # type: ignore[arg-type]
    return FrameResult(i, 1000 + i, "cam", (40, 60), i % 5 == 0, i // 5, insts)


def test_streamed_json_equals_the_entries_and_the_sparse_store() -> None:
    res = YtvisResults(["car", "truck"])
    expect: dict[tuple[int, str], dict[int, dict]] = {}
    for i in range(40):
        if i == 7:
            res.add(i, None)  # a skipped frame
            continue
        gids = [g for g in (1, 2, 3, 4) if (i + g) % 3]
        r = frame(i, gids)
        res.add(i, r)
        if i == 11:
            res.add(i, frame(i + 1, gids))  # a repeated slot keeps its first record (one entry per frame)
        for inst in r.instances:
            expect.setdefault((inst.global_id, inst.label), {})[i] = rle.encode(inst.mask.full())
    buf = io.StringIO()
    assert res.write(buf) == len(expect) == res.tracks
    entries = res.to_json()
    assert buf.getvalue() == json.dumps(entries)
    for e in entries:
        segs = expect[(e["track_id"], e["label"])]
        assert len(e["segmentations"]) == 40 and e["segmentations"][7] is None
        assert {k: v for k, v in enumerate(e["segmentations"]) if v is not None} == segs
        assert e["category_id"] == (1 if e["label"] == "car" else 2) and 0 < e["score"] <= 1
    assert res.track_lengths() == sorted(len(v) for v in expect.values())
