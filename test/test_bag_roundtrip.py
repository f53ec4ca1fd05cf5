"""Bag round trips: raw/compressed images, bare MCAP and rosbag2 directory, detections, custom types."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from aerotrack_ros.bag import (
    BagError,
    BagWriter,
    detections_from_msg,
    image_to_rgb,
    jazzy_typestore,
    make_image_msg,
    open_bag,
    stamp_to_ns,
)
from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.core.errors import InputError
from aerotrack_ros.sim import QUERY, generate, scenario_presets
from aerotrack_ros.sim.detections import DetectorConfig, DetectorEmulator
from aerotrack_ros.sim.export import BagOptions, write_scenario_bag

CFG = scenario_presets["light_pan"].with_(frames=6, width=160, height=128)
DET = DetectorConfig(miss_rate=0.2, jitter=1.0, fp_rate=0.1, seed=5)


@pytest.mark.parametrize(("fmt", "compressed"), [("mcap", None), ("mcap", "jpeg"), ("rosbag2", "png"),
                                                  ("rosbag2", None)])
def test_scenario_bag_round_trip(tmp_path: Path, fmt: str, compressed: str | None) -> None:
    out = tmp_path / ("clip.mcap" if fmt == "mcap" else "clip")
    bag, gt = write_scenario_bag(CFG, out, BagOptions(fmt=fmt, compressed=compressed), DET)
    assert gt == gt_beside(out) and gt.exists()
    if fmt == "rosbag2":
        assert (out / "metadata.yaml").is_file()
    frames = list(generate(CFG))
    emu = DetectorEmulator(DET)
    expected_dets = [emu(f) for f in frames]
    image_topic = "/camera/image_raw/compressed" if compressed else "/camera/image_raw"
    r = open_bag(bag)
    assert r.list_topics() == {"/aerotrack/query": "std_msgs/msg/String",
                               image_topic: "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image",
                               "/detections": "vision_msgs/msg/Detection2DArray"}
    assert r.message_count() == 1 + 2 * CFG.frames
    msgs = list(r.messages())
    assert msgs[0].topic == "/aerotrack/query" and msgs[0].msg.data == QUERY
    images = [m for m in msgs if m.topic == image_topic]
    dets = [m for m in msgs if m.topic == "/detections"]
    assert len(images) == len(dets) == CFG.frames
    for k, (im, dm, f) in enumerate(zip(images, dets, frames, strict=True)):
        stamp = CFG.start_ns + round(k * 1e9 / CFG.fps)
        assert im.log_time_ns == stamp == stamp_to_ns(im.msg.header.stamp) == f.stamp_ns
        assert im.msg.header.frame_id == "camera" and dm.msg.header.frame_id == "camera"
        rgb = image_to_rgb(im.msg)
        assert rgb.shape == f.image_rgb.shape and rgb.dtype == np.uint8
        err = np.abs(rgb.astype(int) - f.image_rgb.astype(int)).mean()
        assert err < 4.0 if compressed == "jpeg" else err == 0
        st, got = detections_from_msg(dm.msg)
        assert st == stamp
        exp = expected_dets[k]
        assert [d.label for d in got] == [d.label for d in exp]
        np.testing.assert_allclose([d.box for d in got], [d.box for d in exp], atol=1e-9)
        np.testing.assert_allclose([d.score for d in got], [d.score for d in exp], atol=1e-12)
    assert sum(len(e) for e in expected_dets) > 10


def test_bare_mcap_is_readable_by_mcap_ros2_and_rosbag2_by_anyreader(tmp_path: Path) -> None:
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    bag, _ = write_scenario_bag(CFG.with_(frames=3), tmp_path / "a.mcap", BagOptions(compressed="jpeg"), DET)
    dets = [m.ros_msg for m in read_ros2_messages(str(bag)) if m.channel.topic == "/detections"]
    assert len(dets) == 3
    d0 = dets[0].detections[0]
    assert d0.results[0].hypothesis.class_id and d0.bbox.size_x > 0
    bag2, _ = write_scenario_bag(CFG.with_(frames=3), tmp_path / "b", BagOptions(fmt="rosbag2"), DET)
    with AnyReader([bag2]) as ar:
        assert ar.message_count == 7
        assert {c.topic for c in ar.connections} == {"/aerotrack/query", "/camera/image_raw", "/detections"}


@pytest.mark.parametrize("fmt", ["mcap", "rosbag2"])
def test_custom_types_from_text_and_raw_cdr(tmp_path: Path, fmt: str) -> None:
    defs = {"aerotrack_test/msg/Blob": "std_msgs/Header header\naerotrack_test/Item[] items\nuint8[] data\n",
            "aerotrack_test/msg/Item": "string name\nfloat32 score\nint32[] ids\n"}
    out = tmp_path / ("c.mcap" if fmt == "mcap" else "c")
    with BagWriter(out, fmt) as w:
        w.add_topic("/blob", "aerotrack_test/msg/Blob", defs)
        w.add_topic("/blob_raw", "aerotrack_test/msg/Blob")
        Blob, Item = w.msg_class("aerotrack_test/msg/Blob"), w.msg_class("aerotrack_test/msg/Item")
        ts = w.typestore
        hdr = ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=3, nanosec=7),
                                              frame_id="camera")
        msg = Blob(header=hdr, items=[Item(name="car", score=0.5, ids=np.array([1, 2], np.int32))],
                   data=np.arange(10, dtype=np.uint8))
        w.write("/blob", 3_000_000_007, msg)
        w.write("/blob_raw", 3_000_000_008, ts.serialize_cdr(msg, "aerotrack_test/msg/Blob"))
    got = list(open_bag(out).messages())  # decoded from the bag's own schema, nothing registered
    assert [m.topic for m in got] == ["/blob", "/blob_raw"]
    for m in got:
        assert m.msg.items[0].name == "car" and list(m.msg.items[0].ids) == [1, 2]
        assert bytes(m.msg.data) == bytes(range(10)) and stamp_to_ns(m.msg.header.stamp) == 3_000_000_007
    assert got[0].data == got[1].data  # identical CDR


def test_writer_rejects_bad_use(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="format"):
        BagWriter(tmp_path / "x.mcap", fmt="db3")
    with BagWriter(tmp_path / "y.mcap") as w:
        with pytest.raises(BagError, match="unknown"):
            w.add_topic("/t", "nope_msgs/msg/Thing")
        with pytest.raises(BagError, match="not added"):
            w.write("/t", 0, b"")
        with pytest.raises(BagError, match="does not parse"):
            w.add_topic("/u", "bad_msgs/msg/X", "this is not a field ###\n{")
    with pytest.raises(BagError, match="exists"):
        BagWriter(tmp_path / "y.mcap")


def _img(ts, enc: str, arr: np.ndarray, step: int | None = None):
    h, w = arr.shape[:2]
    c = 1 if arr.ndim == 2 else arr.shape[2]
    step = step or w * c
    buf = np.zeros((h, step), np.uint8)
    buf[:, : w * c] = arr.reshape(h, w * c)
    return SimpleNamespace(encoding=enc, height=h, width=w, step=step, data=buf.reshape(-1), is_bigendian=0)


def test_image_to_rgb_encodings_and_checks() -> None:
    ts = jazzy_typestore()
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (7, 9, 3), dtype=np.uint8)
    assert np.array_equal(image_to_rgb(make_image_msg(ts, rgb, 5)), rgb)
    assert np.array_equal(image_to_rgb(_img(ts, "rgb8", rgb, step=40)), rgb)  # row padding
    assert np.array_equal(image_to_rgb(_img(ts, "bgr8", rgb[:, :, ::-1])), rgb)
    rgba = np.dstack([rgb, np.full((7, 9), 9, np.uint8)])
    assert np.array_equal(image_to_rgb(_img(ts, "rgba8", rgba)), rgb)
    assert np.array_equal(image_to_rgb(_img(ts, "bgra8", rgba[:, :, [2, 1, 0, 3]])), rgb)
    mono = rgb[:, :, 0]
    assert np.array_equal(image_to_rgb(_img(ts, "mono8", mono)), np.dstack([mono] * 3))
    for msg, cause, text in [
        (_img(ts, "yuv422", mono), "unsupported_encoding", "encoding 'yuv422'"),
        (SimpleNamespace(**{**vars(_img(ts, "rgb8", rgb)), "step": 20}), "size_mismatch", "step 20"),
        (SimpleNamespace(format="tiff", data=b"\x00" * 10), "unsupported_encoding", "format 'tiff'"),
        (SimpleNamespace(format="jpeg", data=b"\x00" * 10), "corrupt_compressed", "does not decode"),
        (SimpleNamespace(format="jpeg", data=b""), "empty_data", "0 bytes"),
    ]:
        with pytest.raises(InputError, match=text) as e:
            image_to_rgb(msg)
        assert e.value.cause == cause
    short = _img(ts, "rgb8", rgb)
    short.data = short.data[:50]
    with pytest.raises(InputError, match="50 bytes"):
        image_to_rgb(short)


def test_declared_size_is_checked_before_decoding() -> None:
    """A small PNG declaring 30000 x 30000 is refused from its header: nothing is decoded or allocated."""
    import resource
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    rows = zlib.compress(b"\x00" * 64)  # far too little pixel data: a decoder would still allocate 2.7 GB
    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 30000, 30000, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", rows) + chunk(b"IEND", b""))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(InputError, match="30000x30000") as e:
        image_to_rgb(SimpleNamespace(format="png", data=png), max_pixels=4096 * 4096)
    assert e.value.cause == "too_large"
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 50_000  # KiB: nothing was decoded
    _, jpg = cv2.imencode(".jpg", np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(InputError, match="80x60"):
        image_to_rgb(SimpleNamespace(format="jpeg", data=jpg.tobytes()), max_pixels=80 * 60 - 1)
    assert image_to_rgb(SimpleNamespace(format="jpeg", data=jpg.tobytes()), max_pixels=80 * 60).shape == (60, 80, 3)
    big = SimpleNamespace(encoding="rgb8", height=30000, width=30000, step=90000, data=b"\x00" * 10)
    with pytest.raises(InputError, match="exceeds") as e:
        image_to_rgb(big)
    assert e.value.cause == "too_large"


def test_detections_from_project_message_shape() -> None:
    stamp = SimpleNamespace(sec=2, nanosec=5)
    d = SimpleNamespace(x1=1.0, y1=2.0, x2=5.0, y2=9.0, label="bus", score=0.7)
    degenerate = SimpleNamespace(x1=3.0, y1=2.0, x2=3.0, y2=9.0, label="car", score=0.9)
    msg = SimpleNamespace(header=SimpleNamespace(stamp=stamp, frame_id="camera"), detections=[d, degenerate])
    st, dets = detections_from_msg(msg)
    assert st == 2_000_000_005
    assert [(x.box, x.label, x.score) for x in dets] == [((1.0, 2.0, 5.0, 9.0), "bus", 0.7)]
    with pytest.raises(BagError, match="not a detection array"):
        detections_from_msg(SimpleNamespace(data="x"))
