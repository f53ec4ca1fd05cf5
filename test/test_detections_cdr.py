"""``detections_from_cdr`` (replay's detections reader) gives what ``detections_from_msg`` gives for the
deserialised message: every detection message of the bundled bags, and crafted ones (several or no
hypotheses, non-ASCII labels, invalid boxes and scores, another message type, truncated bytes)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from aerotrack_ros.bag import detections_from_msg, make_detections_msg, open_bag
from aerotrack_ros.bag.convert import detections_from_cdr
from aerotrack_ros.bag.names import DETECTIONS_TYPE
from aerotrack_ros.core.types import Detection
from aerotrack_ros.messages import typestore

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("bag", ["dense.mcap", "light_pan.mcap", "occlusion"])
def test_bundled_detections_parse_as_deserialised(bag: str) -> None:
    store = typestore()
    n = 0
    with open_bag(ROOT / "bags" / bag) as r:
        for m in r.messages(["/detections"], decode=False):
            assert detections_from_cdr(m.data, m.msgtype, store) == detections_from_msg(
                store.deserialize_cdr(m.data, m.msgtype))
            n += 1
    assert n > 50


def test_crafted_detections_parse_as_deserialised(caplog: pytest.LogCaptureFixture) -> None:
    store = typestore()
    t = store.types
    rng = np.random.default_rng(5)
    labels = ["car", "", "vélo", "a b", "truck12"]
    for k in range(30):
        dets = [Detection((float(x), float(y), float(x + w), float(y + h)), labels[(k + j) % 5], float(s))
                for j, (x, y, w, h, s) in enumerate(rng.uniform(-5, 50, (k % 7, 5)))]
        if k % 4 == 1 and dets:  # zero-area, inverted and non-finite boxes, a NaN score
            d0 = dets[0]
            dets[0] = Detection((d0.box[0], d0.box[1], d0.box[0], d0.box[3]), d0.label, d0.score)
            dets.append(Detection((1.0, 2.0, 3.0, 4.0), "x", float("nan")))
            dets.append(Detection((1.0, 2.0, float("inf"), 4.0), "y", 0.5))
        msg = make_detections_msg(store, dets, 10**9 * k + 7, "cam" + "x" * (k % 3))
        if k % 5 == 2 and msg.detections:  # several hypotheses (the first counts) or none
            hyp = msg.detections[0].results[0]
            msg.detections[0].results.append(t["vision_msgs/msg/ObjectHypothesisWithPose"](
                hypothesis=t["vision_msgs/msg/ObjectHypothesis"](class_id="second", score=0.1), pose=hyp.pose))
            msg.detections[-1].results.clear()
        data = bytes(store.serialize_cdr(msg, DETECTIONS_TYPE))
        with caplog.at_level(logging.WARNING):
            caplog.clear()
            want = detections_from_msg(store.deserialize_cdr(data, DETECTIONS_TYPE))
            want_log = [r.getMessage() for r in caplog.records]
            caplog.clear()
            assert detections_from_cdr(data, DETECTIONS_TYPE, store) == want
            assert [r.getMessage() for r in caplog.records] == want_log
    other = t["aerotrack_msgs/msg/DetectionArray"]
    data = bytes(store.serialize_cdr(other(header=msg.header, detections=[]), "aerotrack_msgs/msg/DetectionArray"))
    assert detections_from_cdr(data, "aerotrack_msgs/msg/DetectionArray", store) == (msg.header.stamp.sec * 10**9 + 7, [])
    with pytest.raises(Exception):  # noqa: B017 - the typestore's own error for bytes that do not parse
        detections_from_cdr(bytes(store.serialize_cdr(msg, DETECTIONS_TYPE))[:40], DETECTIONS_TYPE, store)
