"""The smaller weak spots, each through the user's command: a JPEG whose header lies about its size, a list as
metadata.yaml, several / a directory as --params-file, a flood of detections that match no image, and the
node's parameter service refusing an integer query and naming an undeclared parameter."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from test_embedded_pair import make_clip
from test_ros_common import Client, domain_env, wait_until

from aerotrack_ros.bag import BagWriter, make_compressed_msg, make_detections_msg, open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.types import Detection
from aerotrack_ros.ros.node import AeroTrackNode

DT = 33_333_333


def lying_jpeg(data: np.ndarray, w: int, h: int) -> np.ndarray:
    """The same JPEG bytes with its SOF header declaring ``w`` x ``h``."""
    b = bytearray(data.tobytes())
    i = 2
    while b[i + 1] not in (0xC0, 0xC1, 0xC2):
        i += 2 + int.from_bytes(b[i + 2:i + 4], "big")
    b[i + 5:i + 9] = h.to_bytes(2, "big") + w.to_bytes(2, "big")
    return np.frombuffer(bytes(b), np.uint8)


def clip_bag(path: Path, n: int, *, lie_first: bool = False, junk_after: int | None = None,
             junk: int = 0) -> Path:
    frames, truth = make_clip()
    with BagWriter(path) as w:
        ts = w.typestore
        w.add_topic("/camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage")
        w.add_topic("/detections", "vision_msgs/msg/Detection2DArray")
        for i in range(n):
            stamp = 1_000_000_000 + i * DT
            msg = make_compressed_msg(ts, frames[i], stamp, "cam")
            if i == 0 and lie_first:
                msg.data = lying_jpeg(msg.data, 4000, 4000)  # 16 Mpx: under max_image_pixels
            w.write("/camera/image_raw/compressed", stamp, msg)
            dets = [Detection(tuple(float(v) for v in b), "car", 0.9) for b in truth[i]]
            w.write("/detections", stamp + 1, make_detections_msg(ts, dets, stamp))
            if i == junk_after:
                one = [Detection((1.0, 1.0, 9.0, 9.0), "car", 0.9)]
                for k in range(junk):  # stamps that match no image (ancient)
                    w.write("/detections", stamp + 2, make_detections_msg(ts, one, 1000 + k))
    return path


def diag_last(out: Path) -> dict[str, str]:
    with open_bag(out) as r:
        msgs = [m.msg for m in r.messages(["/diagnostics"])]
    return {kv.key: kv.value for kv in msgs[-1].status[0].values}


def replay(tmp: Path, bag: Path, *extra: str) -> int:
    return replay_main([str(bag), "-o", str(tmp / "o.mcap"), "--ytvis", str(tmp / "r.json"), "--no-progress",
                        "-p", "query:=car", *extra])


def test_a_jpeg_whose_header_lies_is_skipped_not_decoded(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bag = clip_bag(tmp_path / "in.mcap", 12, lie_first=True)
    code = replay(tmp_path, bag)
    err = capsys.readouterr().err
    assert code == 4 and "skipped.corrupt_compressed=1" in err and "header lies" in err, err
    d = diag_last(tmp_path / "o.mcap")  # the lie did not become the stream's size: the 11 real frames go on
    assert d["frames_out"] == "11" and "skipped.size_changed" not in d


def test_metadata_yaml_that_is_a_list_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    d = tmp_path / "bag"
    d.mkdir()
    (d / "metadata.yaml").write_text("- a\n- b\n")
    assert replay(tmp_path, d) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rosbag2_bagfile_information" in err and "list indices" not in err, err


def test_params_files_repeat_like_the_node_and_a_directory_is_named(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture) -> None:
    bag = clip_bag(tmp_path / "in.mcap", 6)
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("aerotrack:\n  ros__parameters:\n    keyframe_interval: 2\n    lia.gamma: 3.0\n")
    b.write_text("aerotrack:\n  ros__parameters:\n    keyframe_interval: 3\n")
    assert replay(tmp_path, bag, "--params-file", str(a), "--params-file", str(b)) == 0
    capsys.readouterr()
    d = diag_last(tmp_path / "o.mcap")
    assert d["keyframes"] == "2"  # 6 frames, keyframe_interval 3 from b.yaml (the later file wins)
    assert replay(tmp_path, bag, "--params-file", str(tmp_path)) == 2
    err = capsys.readouterr().err
    assert "is a directory" in err and "does not exist" not in err


def test_a_flood_of_detections_matching_no_image_keeps_the_real_ones(tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture) -> None:
    bag = clip_bag(tmp_path / "in.mcap", 30, junk_after=20, junk=2000)
    code = replay(tmp_path, bag, "-p", "keyframe_interval:=5", "-p", "recognizer.max_stamps:=512")
    capsys.readouterr()
    assert code == 0
    d = diag_last(tmp_path / "o.mcap")
    assert d["keyframes"] == "6" and d["keyframes_without_detections"] == "0", d


@pytest.fixture
def node_and_client():
    domain, _ = domain_env()
    client = Client(domain)
    node = AeroTrackNode({"query": "car", "auto_start": False}, context=client.context)
    ex = SingleThreadedExecutor(context=client.context)
    ex.add_node(node)
    stop = threading.Event()
    t = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)],
                         daemon=True)
    t.start()
    yield node, client
    stop.set()
    t.join(2)
    ex.shutdown()
    node.destroy_node()
    client.close()


def test_set_parameters_refuses_an_integer_query_and_names_an_undeclared_one(node_and_client) -> None:
    node, client = node_and_client
    srv = client.node.create_client(SetParameters, "/aerotrack/set_parameters")
    assert srv.wait_for_service(timeout_sec=20)

    def call(name: str, value: ParameterValue):
        fut = srv.call_async(SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)]))
        wait_until(fut.done, 20, "the parameter service")
        return fut.result().results[0]

    r = call("query", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=5))
    assert not r.successful and "query" in r.reason and "string" in r.reason, r.reason
    assert node.value("query") == "car"
    r = call("keyframe_intervl", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=5))
    assert not r.successful and "keyframe_intervl" in r.reason and "keyframe_interval" in r.reason, r.reason
