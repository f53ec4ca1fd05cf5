"""The aerotrack_msgs interface package built by scripts/build_msgs.sh: types, CDR round trip."""

import numpy as np
from aerotrack_msgs.msg import Detection, DetectionArray, Instance, InstanceArray
from aerotrack_msgs.srv import SetQuery
from rclpy.serialization import deserialize_message, serialize_message

from aerotrack_ros import rle


def _instance(gid: int, label: str, mask: np.ndarray, state: int) -> Instance:
    ys, xs = np.nonzero(mask)
    enc = rle.encode(mask)
    return Instance(
        global_id=gid, label=label, score=0.25 + 0.25 * gid,  # exact in float32, so == holds after CDR
        x1=float(xs.min()), y1=float(ys.min()), x2=float(xs.max() + 1), y2=float(ys.max() + 1),
        state=state, frames_seen=3 * gid,
        mask_height=enc["size"][0], mask_width=enc["size"][1], mask_counts=enc["counts"],
    )


def test_instance_array_cdr_round_trip() -> None:
    h, w = 48, 64
    m1 = np.zeros((h, w), bool)
    m1[5:20, 10:30] = True
    m2 = np.zeros((h, w), bool)
    m2[30:47, 40:63] = True
    m2[33, 50] = False
    msg = InstanceArray(image_height=h, image_width=w, segment_index=7, keyframe=True, frame_index=175)
    msg.header.stamp.sec = 1_700_000_000
    msg.header.stamp.nanosec = 123_456_789
    msg.header.frame_id = "camera_optical"
    msg.instances = [_instance(1, "car", m1, Instance.STATE_NEW), _instance(2, "red truck", m2, Instance.STATE_LOST)]

    data = serialize_message(msg)
    assert isinstance(data, bytes) and len(data) > 60
    back = deserialize_message(data, InstanceArray)

    assert back == msg
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
    assert back.header.frame_id == "camera_optical"
    assert (back.image_height, back.image_width, back.segment_index, back.keyframe, back.frame_index) == (
        h, w, 7, True, 175)
    assert [i.global_id for i in back.instances] == [1, 2]
    assert [i.label for i in back.instances] == ["car", "red truck"]
    assert [i.state for i in back.instances] == [0, 2]
    assert [i.frames_seen for i in back.instances] == [3, 6]
    assert [i.score for i in back.instances] == [0.5, 0.75]
    assert (back.instances[1].x1, back.instances[1].y1, back.instances[1].x2, back.instances[1].y2) == (
        40.0, 30.0, 63.0, 47.0)
    for inst, mask in zip(back.instances, (m1, m2)):
        decoded = rle.decode({"size": [inst.mask_height, inst.mask_width], "counts": inst.mask_counts})
        np.testing.assert_array_equal(decoded, mask)


def test_state_constants() -> None:
    assert (Instance.STATE_NEW, Instance.STATE_ACTIVE, Instance.STATE_LOST) == (0, 1, 2)


def test_detection_array_round_trip() -> None:
    msg = DetectionArray(detections=[Detection(x1=1.5, y1=2.0, x2=30.25, y2=40.0, label="person", score=0.75)])
    msg.header.stamp.sec = 12
    back = deserialize_message(serialize_message(msg), DetectionArray)
    assert back == msg
    d = back.detections[0]
    assert (d.x1, d.y1, d.x2, d.y2, d.label, d.score) == (1.5, 2.0, 30.25, 40.0, "person", 0.75)


def test_set_query_service_types() -> None:
    assert SetQuery.Request.__name__ == "SetQuery_Request"
    req = SetQuery.Request(query="car, red truck")
    resp = SetQuery.Response(success=True, message="ok", phrases=["car", "red truck"])
    assert deserialize_message(serialize_message(req), SetQuery.Request).query == "car, red truck"
    back = deserialize_message(serialize_message(resp), SetQuery.Response)
    assert (back.success, back.message, list(back.phrases)) == (True, "ok", ["car", "red truck"])
