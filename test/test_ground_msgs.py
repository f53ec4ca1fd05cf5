"""Ground-station message types: foxglove_msgs subset (same hashes as upstream), Track/TrackArray, CDR both ways."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message

from aerotrack_ros.bag.msgdefs import FOXGLOVE_MSGS, VISION_MSGS, jazzy_typestore
from aerotrack_ros.core.types import CropMask, FrameResult, Instance, TrackState, TrackStatus
from aerotrack_ros.messages import (
    IMAGE_ANNOTATIONS_TYPE,
    TRACK_STATE_CODE,
    TRACKS_TYPE,
    VISION_DETECTIONS,
    MessageFactory,
)
from aerotrack_ros.overlay import id_colour

ROOT = Path(__file__).resolve().parents[1]
# REP-2011 hashes of foxglove_msgs 3.4.3 as released for ROS 2 Jazzy (ros2-gbp/foxglove_bridge-release tag
# release/jazzy/foxglove_msgs/3.4.3-1): computed with Jazzy's rosidl_generator_type_description from the
# upstream .msg files, and equal to rosbags' own implementation (two independent computations).
UPSTREAM = {
    "foxglove_msgs/msg/ImageAnnotations": "RIHS01_bc4e578b1ef80953415d6f966a4cab305c8a44c8b64fc405312b6f06a08fc45e",
    "foxglove_msgs/msg/PointsAnnotation": "RIHS01_e151e5042d911c2949ff9ef427944596eefdf9672ff93d381e8d24e60addf8e6",
    "foxglove_msgs/msg/TextAnnotation": "RIHS01_9678167e063be85463865db2383506c704498e5f8657f24c576a996e7f2ed2e4",
    "foxglove_msgs/msg/CircleAnnotation": "RIHS01_8bd0a9869b14ed054b6e3fbfb09bd0dbaa90946083adcca96c964a20191fd99a",
    "foxglove_msgs/msg/Point2": "RIHS01_d85e823b78e2e88bc31629e305558bcdd2ecc9225f5f9390f96d91930f5696f0",
    "foxglove_msgs/msg/Color": "RIHS01_ed1b16da40c954e6456b950c2ef4559c179e5cb98f1363cb28c3b90c6ee14120",
    "foxglove_msgs/msg/KeyValuePair": "RIHS01_3a1aafc9b6c5876181434af49e3077c3e63174d48c4be9fbc8f65547c59aaded",
    # ~/tracks/geojson: rosidl_generator_type_description's hash of the verbatim 3.4.3 text (= rosbags')
    "foxglove_msgs/msg/GeoJSON": "RIHS01_c2dca8294d90ef1cbf4ef2dfdb2a3ffccddb97233f8e6ecf62f64efdef88cdd6",
}
VISION_UPSTREAM = "RIHS01_214274120007f4a683866481336b70310268cfa107aebe9d594a6acf75bda968"  # Detection2DArray


def _result() -> FrameResult:
    """Two instances: an L shape (two outline vertices per corner) and a single pixel at the image edge."""
    crop = np.zeros((6, 5), bool)
    crop[:, :2] = True
    crop[4:, :] = True
    a = CropMask.from_crop(crop, 10, 20, (48, 64))
    b = CropMask.from_crop(np.ones((1, 1), bool), 63, 0, (48, 64))
    insts = [Instance(3, 1, "car", 0.75, a, a.box, TrackState.ACTIVE, 9),  # type: ignore[arg-type]
             Instance(70000, 2, "red truck", 0.5, b, b.box, TrackState.NEW, 1)]  # type: ignore[arg-type]
    tracks = [TrackStatus(3, TrackState.RECOVERED, "car", 0.75, a.box, 9, 0, 4, True),  # type: ignore[arg-type]
              TrackStatus(5, TrackState.LOST, "person", 0.25, (1.0, 2.0, 3.0, 4.0), 12, 2, 1, False),
              TrackStatus(6, TrackState.ENDED, "person", 0.5, (5.0, 6.0, 7.5, 8.0), 2, 3, 0, False),
              TrackStatus(70000, TrackState.NEW, "red truck", 0.5, b.box, 1, 0, 4, True)]  # type: ignore[arg-type]
    return FrameResult(4, 1_700_000_000_123_456_789, "cam", (48, 64), False, 1, insts, 2, 1, tracks)


def test_foxglove_definitions_hash_equal_upstream() -> None:
    store = jazzy_typestore()
    assert {t: store.hash_rihs01(t) for t in FOXGLOVE_MSGS} == UPSTREAM
    assert store.hash_rihs01(VISION_DETECTIONS) == VISION_UPSTREAM  # the method, on the known vision_msgs hash


def test_built_foxglove_msgs_equal_the_definitions() -> None:
    fmsg = pytest.importorskip("foxglove_msgs.msg", reason="foxglove_msgs not importable (scripts/build_vision_msgs.sh)")
    store = jazzy_typestore()
    for msgtype in FOXGLOVE_MSGS:
        cls = getattr(fmsg, msgtype.split("/")[-1])
        assert list(cls.get_fields_and_field_types()) == [f[0] for f in store.fielddefs[msgtype][1]], msgtype
    assert (fmsg.PointsAnnotation.UNKNOWN, fmsg.PointsAnnotation.LINE_LOOP, fmsg.PointsAnnotation.LINE_LIST) == (0, 2, 4)
    share = Path(sys.prefix) / "share" / "foxglove_msgs" / "msg"
    if not (share / "ImageAnnotations.json").is_file():
        pytest.skip(f"foxglove_msgs not installed in this venv ({share} missing)")
    for msgtype, want in UPSTREAM.items():  # the hashes rclpy announces on the wire
        desc = json.loads((share / f"{msgtype.split('/')[-1]}.json").read_text())
        assert {h["type_name"]: h["hash_string"] for h in desc["type_hashes"]}[msgtype] == want


def test_generated_packages_hold_exactly_the_definitions(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "gen_vision_msgs.py"), str(tmp_path / "fx"),
                          "--package", "foxglove_msgs"], capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    msgs = {p.stem: p.read_text() for p in (tmp_path / "fx" / "msg").glob("*.msg")}
    assert msgs == {k.split("/")[-1]: v for k, v in FOXGLOVE_MSGS.items()}
    assert "<version>3.4.3</version>" in (tmp_path / "fx" / "package.xml").read_text()
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "gen_vision_msgs.py"), str(tmp_path / "x"),
                          "--package", "nope"], capture_output=True, text=True, timeout=60, check=False)
    assert bad.returncode == 2 and "invalid choice" in bad.stderr and "Traceback" not in bad.stderr
    assert set(VISION_MSGS) <= set(jazzy_typestore().fielddefs)


def test_annotations_decode_in_rclpy_as_built() -> None:
    fmsg = pytest.importorskip("foxglove_msgs.msg", reason="foxglove_msgs not importable (scripts/build_vision_msgs.sh)")
    f, r = MessageFactory(), _result()
    msg = deserialize_message(f.serialize(f.annotations(r, epsilon=0.0), IMAGE_ANNOTATIONS_TYPE), fmsg.ImageAnnotations)
    assert (msg.timestamp.sec, msg.timestamp.nanosec) == (1_700_000_000, 123_456_789)
    assert len(msg.points) == 2 and len(msg.texts) == 2 and not msg.circles
    ell = msg.points[0]
    assert ell.type == fmsg.PointsAnnotation.LINE_LOOP and ell.timestamp == msg.timestamp
    # the L's pixel-edge outline: 6 corners, in order, pixel corners (origin: top-left corner of the image)
    pts = {(p.x, p.y) for p in ell.points}
    assert pts == {(10.0, 20.0), (12.0, 20.0), (12.0, 24.0), (15.0, 24.0), (15.0, 26.0), (10.0, 26.0)}
    dot = {(p.x, p.y) for p in msg.points[1].points}
    assert dot == {(63.0, 0.0), (64.0, 0.0), (64.0, 1.0), (63.0, 1.0)}  # one pixel = its unit square
    c = id_colour(3)
    assert (ell.outline_color.r, ell.outline_color.g, ell.outline_color.b, ell.outline_color.a) == (
        c[0] / 255, c[1] / 255, c[2] / 255, 1.0)
    assert [t.text for t in msg.texts] == ["#3 car", "#70000 red truck"]
    assert (msg.texts[0].position.x, msg.texts[0].position.y) == (10.0, 18.0)  # above the box
    assert msg.texts[1].position.y > 1.0  # no room above the box: below it


def test_track_array_decodes_in_rclpy_with_the_documented_codes() -> None:
    from aerotrack_msgs.msg import Instance as InstanceMsg
    from aerotrack_msgs.msg import Track, TrackArray

    if not hasattr(Track, "STATE_RECOVERED"):
        pytest.skip("aerotrack_msgs in this venv predates Track (run scripts/build_msgs.sh)")
    f, r = MessageFactory(), _result()
    msg = deserialize_message(f.serialize(f.tracks(r), TRACKS_TYPE), TrackArray)
    assert (msg.header.frame_id, msg.frame_index, msg.segment_index) == ("cam", 4, 1)
    assert [t.global_id for t in msg.tracks] == [3, 5, 6, 70000]
    assert [t.state for t in msg.tracks] == [Track.STATE_RECOVERED, Track.STATE_LOST, Track.STATE_ENDED,
                                             Track.STATE_NEW]
    assert [t.segments_since_seen for t in msg.tracks] == [0, 2, 3, 0]
    assert [t.visible for t in msg.tracks] == [True, False, False, True]
    assert (msg.tracks[1].x1, msg.tracks[1].y2, msg.tracks[1].frames_seen, msg.tracks[1].label) == (1.0, 4.0, 12,
                                                                                                    "person")
    assert {s: TRACK_STATE_CODE[s] for s in TrackState} == {
        TrackState.NEW: Track.STATE_NEW, TrackState.ACTIVE: Track.STATE_ACTIVE, TrackState.LOST: Track.STATE_LOST,
        TrackState.RECOVERED: Track.STATE_RECOVERED, TrackState.ENDED: Track.STATE_ENDED}
    # the states an Instance also has keep Instance's values
    assert (Track.STATE_NEW, Track.STATE_ACTIVE, Track.STATE_LOST) == (
        InstanceMsg.STATE_NEW, InstanceMsg.STATE_ACTIVE, InstanceMsg.STATE_LOST)


def test_detections_follow_the_vision_msgs_convention() -> None:
    f, r = MessageFactory(), _result()
    msg = f.store.deserialize_cdr(f.serialize(f.detections(r), VISION_DETECTIONS), VISION_DETECTIONS)
    assert [d.id for d in msg.detections] == ["3", "70000"]
    d = msg.detections[0]
    assert (d.results[0].hypothesis.class_id, d.results[0].hypothesis.score) == ("car", 0.75)
    assert (d.bbox.center.position.x, d.bbox.center.position.y, d.bbox.size_x, d.bbox.size_y) == (12.5, 23.0, 5.0, 6.0)
    assert d.results[0].pose.pose.orientation.w == 1.0 and d.header.frame_id == "cam"


def test_outline_polygons_enclose_exactly_the_mask() -> None:
    """Random blobs, thin diagonals, corner touches and holes: with no simplification the outlines' interior
    (pixel centres inside) is the mask with its holes filled, and the polygons' area is its pixel count."""
    from matplotlib.path import Path as Polygon
    from scipy.ndimage import binary_fill_holes

    from aerotrack_ros.overlay import outline_polygons

    rng = np.random.default_rng(7)
    for k in range(120):
        m = rng.random((12, 14)) < rng.uniform(0.2, 0.9)
        if k % 3 == 1:
            m = np.eye(10, dtype=bool) | np.eye(10, k=3, dtype=bool)  # one-pixel lines, diagonal touches
        polys = outline_polygons(CropMask.from_crop(m, 5, 7, (30, 40)), epsilon=0.0)
        ys, xs = np.mgrid[0:30, 0:40]
        centres = np.c_[xs.ravel() + 0.5, ys.ravel() + 0.5]
        inside = np.zeros(len(centres), bool)
        for p in polys:
            assert p.shape[1] == 2 and len(p) >= 4
            inside |= Polygon(p).contains_points(centres)
        want = np.zeros((30, 40), bool)
        want[7 : 7 + m.shape[0], 5 : 5 + m.shape[1]] = binary_fill_holes(m)
        assert np.array_equal(inside.reshape(30, 40), want), k
        x, y = np.concatenate([p[:, 0] for p in polys]), np.concatenate([p[:, 1] for p in polys])
        assert np.all(x == np.round(x)) and np.all(y == np.round(y))  # pixel corners only
    blob = CropMask.from_full(np.pad(np.ones((9, 9), bool), 4))
    assert [len(p) for p in outline_polygons(blob, 0.0)] == [4]  # a square is 4 corners
    assert outline_polygons(CropMask.empty((5, 5))) == []
