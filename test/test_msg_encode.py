"""The frame path's own CDR encoders (aerotrack_ros.msg_encode) write exactly the bytes rosbags writes for the
MessageFactory's messages: instances, detections, tracks, annotations, on crafted frames (empty, odd string
lengths, non-ASCII labels) and on every frame of a real replay."""

from __future__ import annotations

import numpy as np
import pytest

from aerotrack_ros.core.types import CropMask, FrameResult, Instance, TrackState, TrackStatus
from aerotrack_ros.messages import (
    IMAGE_ANNOTATIONS_TYPE,
    INSTANCES_TYPE,
    TRACKS_TYPE,
    VISION_DETECTIONS,
    MessageFactory,
    encode_instances,
)


def _frames() -> list[FrameResult]:
    rng = np.random.default_rng(3)
    out = [FrameResult(0, 0, "", (8, 8), True, 0)]  # nothing in it, empty frame_id
    labels = ["car", "red truck", "", "vélo", "a", "bus stop 12345"]
    for k in range(40):
        h, w = 30 + k % 7, 41 + k % 5
        insts, tracks = [], []
        for j in range(k % 9):
            crop = rng.random((int(rng.integers(1, 12)), int(rng.integers(1, 12)))) < 0.6
            m = CropMask.from_crop(crop, int(rng.integers(0, w - 12)), int(rng.integers(0, h - 12)), (h, w))
            if not m.area:
                continue
            gid = int(rng.integers(1, 100_000))
            insts.append(Instance(gid, j + 1, labels[(k + j) % len(labels)], float(rng.random()), m, m.box,
                                  list(TrackState)[j % 3], int(rng.integers(1, 500))))
            tracks.append(TrackStatus(gid, list(TrackState)[j % 5], labels[j % len(labels)], float(rng.random()),
                                      (1.5, 2.25, 3.0 + j, 4.0), j, j % 3, 7 * j, bool(j % 2)))
        out.append(FrameResult(k, 1_700_000_000_000_000_000 + k * 33_333_333, "cam" + "x" * (k % 4), (h, w),
                               k % 5 == 0, k // 5, insts, len(insts), 1, tracks))
    return out


def _same(f: MessageFactory, r: FrameResult) -> None:
    enc = encode_instances(r)
    assert f.instances_cdr(r, enc) == f.serialize(f.instances(r, enc), INSTANCES_TYPE)
    assert f.instances_cdr(r) == f.serialize(f.instances(r), INSTANCES_TYPE)
    assert f.detections_cdr(r) == f.serialize(f.detections(r), VISION_DETECTIONS)
    assert f.tracks_cdr(r) == f.serialize(f.tracks(r), TRACKS_TYPE)
    for eps in (0.0, 0.5, 2.0):
        assert f.annotations_cdr(r, eps) == f.serialize(f.annotations(r, eps), IMAGE_ANNOTATIONS_TYPE), eps


def test_encoders_write_rosbags_bytes_on_crafted_frames() -> None:
    f = MessageFactory()
    for r in _frames():
        _same(f, r)


@pytest.mark.parametrize("bag", ["dense.mcap"])
def test_encoders_write_rosbags_bytes_on_a_replay(bag: str) -> None:
    """Real engine output (flow Segmenter masks, ~60 objects) for 12 frames of a bundled bag."""
    from pathlib import Path

    from aerotrack_ros.bag import detections_from_msg, image_to_rgb, open_bag
    from aerotrack_ros.params import resolve
    from aerotrack_ros.pipeline import build_pipeline

    reader = open_bag(str(Path(__file__).resolve().parents[1] / "bags" / bag))
    pipe = build_pipeline(resolve({"query": "car, truck, bus, vehicle", "recognizer.wait_s": 0.0}), threaded=False)
    images = []
    for m in reader.messages(["/camera/image_raw/compressed", "/detections"]):
        if m.topic == "/detections":
            pipe.recognizer.add(*detections_from_msg(m.msg))  # type: ignore[attr-defined]
        elif len(images) < 12:
            images.append(m.msg)
    f = MessageFactory()
    for msg in images:
        r = pipe.engine.push(image_to_rgb(msg), msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, "camera")
        assert r.instances
        _same(f, r)
