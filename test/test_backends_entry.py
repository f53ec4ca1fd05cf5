"""Every model back-end by name through the three entry points: build_pipeline, aerotrack-replay, the node.

Each run must get detections into the engine: no Recognizer or Segmenter error, at least one track,
and masks in the output. YOLO-World cannot be installed here; its entry points must fail with one line.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("transformers")

from backend_cases import (
    DELTA,
    DT,
    N_FRAMES,
    PAIRS,
    QUERY,
    STAMP0,
    build_models,
    cli_args,
    frames,
    params_for,
)
from backend_cases import write_bag as write_model_bag

from aerotrack_ros import rle
from aerotrack_ros.backends.hf_recognizers import GroundingDinoConfig, Owlv2Config, Sam3RecognizerConfig
from aerotrack_ros.backends.hf_sam2 import Sam2SegmenterConfig, Sam3TrackerSegmenterConfig
from aerotrack_ros.backends.hf_sam3_video import Sam3VideoSegmenterConfig
from aerotrack_ros.bag import open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.recognizer import parse_query
from aerotrack_ros.pipeline import build_pipeline

CONFIGS = {"grounding_dino": GroundingDinoConfig, "owlv2": Owlv2Config, "sam3": Sam3RecognizerConfig}
SEG_CONFIGS = {"sam2": Sam2SegmenterConfig, "sam3": Sam3TrackerSegmenterConfig, "sam3_video": Sam3VideoSegmenterConfig}


@pytest.fixture(scope="module")
def models(tiny_checkpoint) -> dict[str, Path]:
    return build_models(tiny_checkpoint)


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_model_bag(tmp_path_factory.mktemp("bag") / "in.mcap")


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_build_pipeline_by_name(models, pair: str) -> None:
    rec_name, seg_name, _ = PAIRS[pair]
    pipe = build_pipeline(params_for(pair, models), threaded=False)
    # The registry built each back-end with its own config class (not an inherited base one).
    assert type(pipe.recognizer.config) is CONFIGS[rec_name]
    assert type(pipe.segmenter.config) is SEG_CONFIGS[seg_name]
    assert pipe.recognizer.config.box_threshold == 0.0 == pipe.engine.recognizer_config.score_threshold
    if rec_name == "grounding_dino":
        assert pipe.recognizer.config.text_threshold == 0.0
    engine = pipe.engine
    results = [engine.push(img, STAMP0 + i * DT) for i, img in enumerate(frames())]
    engine.finish()
    st = engine.stats
    assert (st.recognizer_errors, st.segmenter_errors, st.last_error) == (0, 0, "")
    assert st.segments == -(-N_FRAMES // DELTA)
    instances = [x for r in results for x in r.instances]
    assert instances, "no detection reached the output"
    assert {x.global_id for x in instances} and {x.label for x in instances} <= set(parse_query(QUERY))
    assert all(x.mask.full().shape == (240, 320) and x.mask.area > 0 for x in instances)
    assert any(r.instances for r in results if not r.keyframe)  # propagated, not only the keyframes


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_replay_by_name(models, bag: Path, tmp_path: Path, pair: str) -> None:
    out, ytvis = tmp_path / "out.mcap", tmp_path / "r.json"
    code = replay_main([str(bag), "--output", str(out), "--ytvis", str(ytvis), "--no-progress",
                        *cli_args(params_for(pair, models))])
    assert code == 0
    with open_bag(out) as r:
        diags = [m.msg for m in r.messages(["/diagnostics"])]
        inst = [m.msg for m in r.messages(["/aerotrack/instances"])]
    assert diags and len(inst) == N_FRAMES
    for d in diags:
        values = {kv.key: kv.value for kv in d.status[0].values}
        assert values["recognizer_errors"] == "0"
    masks = [x for m in inst for x in m.instances]
    assert masks and all(rle.decode({"size": [x.mask_height, x.mask_width], "counts": x.mask_counts}).any()
                         for x in masks)
    tracks = json.loads(ytvis.read_text())
    assert len(tracks) >= 1
    assert all(any(s is not None for s in t["segmentations"]) and len(t["segmentations"]) == N_FRAMES
               for t in tracks)
    assert {t["label"] for t in tracks} <= set(parse_query(QUERY))


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_node_by_name(models, pair: str) -> None:
    pytest.importorskip("rclpy")
    from aerotrack_msgs.msg import InstanceArray
    from diagnostic_msgs.msg import DiagnosticArray
    from test_ros_common import Client, diag_values, domain_env, image_bytes, wait_until

    from aerotrack_ros.ros.node import run_node

    domain, _ = domain_env()
    client = Client(domain)
    params = {**params_for(pair, models), "image_qos.reliability": "reliable", "image_qos.depth": 50,
              "diagnostics_period": 0.2, "publish_overlay": False, "recognizer.threaded": "false"}
    stop = threading.Event()
    codes: list[int] = []
    thread = threading.Thread(target=lambda: codes.append(run_node(params, stop=stop, context=client.context)),
                              daemon=True)
    try:
        got = client.listen("/aerotrack/instances", InstanceArray)
        diags = client.listen("/diagnostics", DiagnosticArray)
        thread.start()
        wait_until(lambda: client.node.count_publishers("/aerotrack/instances") > 0 or codes, 120, "the node")
        assert not codes, "the node exited at start-up"
        from sensor_msgs.msg import Image

        pub = client.publisher("/camera/image_raw", Image)
        wait_until(lambda: pub.get_subscription_count() > 0, 30, "discovery")
        for i, img in enumerate(frames()):
            pub.publish(image_bytes(img, STAMP0 + i * DT))
            wait_until(lambda: len(got) == i + 1, 120, f"the output of frame {i}")  # noqa: B023 - lock-step
        wait_until(lambda: diags and diag_values(diags[-1]).get("frames_out") == str(N_FRAMES), 30,
                   "diagnostics of every frame")
        values = diag_values(diags[-1])
    finally:
        stop.set()
        thread.join(30)
        client.close()
    assert codes == [0]
    assert values["recognizer_errors"] == "0" and values["segmenter_errors"] == "0"
    assert values["query"] == ", ".join(parse_query(QUERY))
    instances = [x for m in got for x in m.instances]
    assert instances and {x.label for x in instances} <= set(parse_query(QUERY))
    for x in instances:
        mask = rle.decode({"size": [x.mask_height, x.mask_width], "counts": x.mask_counts})
        assert mask.shape == (240, 320) and mask.any()


# -- YOLO-World: not installable here (its set_classes needs OpenAI's clip from GitHub) ---------------
YOLO = {"query": "car", "recognizer.backend": "yolo_world", "recognizer.model": "/nonexistent/yolov8l-worldv2.pt"}


def _yolo_installed() -> bool:
    import importlib.util

    return importlib.util.find_spec("ultralytics") is not None and importlib.util.find_spec("clip") is not None


@pytest.mark.skipif(_yolo_installed(), reason="ultralytics and clip are installed")
def test_yolo_world_unavailable_is_one_line(bag: Path, tmp_path: Path, capfd) -> None:
    with pytest.raises(RuntimeError, match=r"^recognizer yolo_world is unavailable: .*pip install ultralytics") as e:
        build_pipeline(YOLO)
    assert "\n" not in str(e.value)
    code = replay_main([str(bag), "--output", str(tmp_path / "o.mcap"), "--ytvis", str(tmp_path / "r.json"),
                        "--no-progress", *cli_args(YOLO)])
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("aerotrack-replay: error: recognizer yolo_world is "
                                                            "unavailable")
    assert not (tmp_path / "r.json").exists()

    # the node: configure fails with that line, the node stays up unconfigured and says so on /diagnostics
    pytest.importorskip("rclpy")
    from diagnostic_msgs.msg import DiagnosticArray
    from test_ros_common import Client, domain_env, wait_until

    from aerotrack_ros.ros.node import run_node

    client = Client(domain_env()[0])
    stop = threading.Event()
    codes: list[int] = []
    thread = threading.Thread(target=lambda: codes.append(run_node({**YOLO, "diagnostics_period": 0.2}, stop=stop,
                                                                   context=client.context)), daemon=True)
    try:
        diags = client.listen("/diagnostics", DiagnosticArray)
        thread.start()
        wait_until(lambda: diags or codes, 60, "diagnostics from the node")
        assert not codes, capfd.readouterr().err
        status = diags[-1].status[0]
    finally:
        stop.set()
        thread.join(30)
        client.close()
    assert codes == [0]
    level = status.level[0] if isinstance(status.level, bytes) else status.level  # a byte in rclpy
    assert level == 2 and status.message.startswith("not configured: recognizer yolo_world is unavailable")
    assert "\n" not in status.message
    text = capfd.readouterr().err
    assert "configure failed: recognizer yolo_world is unavailable" in text and "Traceback" not in text



def test_preset_reaches_the_models(models) -> None:
    """recognizer.preset:=person sets the back-ends' own thresholds, scale and caps in the built models."""
    base = {"query": "car", "recognizer.preset": "person", "recognizer.local_files_only": True,
            "segmenter.local_files_only": True}
    pipe = build_pipeline({**base, "recognizer.backend": "grounding_dino", "recognizer.model": str(models["gdino"]),
                           "segmenter.backend": "sam3_video", "segmenter.model": str(models["sam3v"])},
                          threaded=False)
    rec, seg, eng = pipe.recognizer, pipe.segmenter, pipe.engine
    assert (rec.config.box_threshold, rec.config.text_threshold, rec.config.infer_scale) == (0.20, 0.25, 1.1)
    # the tiny checkpoint's 128 px edges × 1.1, rounded to a multiple of 4 as the released code does
    assert dict(rec.processor.image_processor.size) == {"shortest_edge": 140, "longest_edge": 140}
    r = eng.recognizer_config
    assert (r.score_threshold, r.budget, r.max_detections, r.nms_iou) == (0.20, 100, 150, 0.25)
    assert (seg.model.new_det_thresh, seg.model.max_num_objects) == (0.65, 100)
    pipe = build_pipeline({**base, "recognizer.backend": "sam3", "recognizer.model": str(models["sam3v"]),
                           "segmenter.backend": "sam2", "segmenter.model": str(models["sam2"]),
                           "recognizer.budget": 5}, threaded=False)
    assert pipe.recognizer.config.box_threshold == 0.65 == pipe.engine.recognizer_config.score_threshold
    assert pipe.segmenter.config.mask_nms_iou == 0.40 and pipe.engine.recognizer_config.budget == 5


def test_runtime_score_threshold_moves_the_backend_threshold(models) -> None:
    """One effective threshold at run time too: `ros2 param set ... recognizer.score_threshold` also moves the
    live back-end's own box threshold (from the next frame)."""
    pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image
    from test_ros_common import Client, domain_env, image_bytes, wait_until
    from test_ros_inprocess import spin_node

    from aerotrack_ros.ros.node import AeroTrackNode

    domain, _ = domain_env()
    client = Client(domain)
    params = {**params_for("owlv2+sam3", models), "image_qos.reliability": "reliable", "publish_overlay": False,
              "recognizer.threaded": "false", "recognizer.score_threshold": 0.05}
    node = AeroTrackNode(params, context=client.context)
    ex, spin, t = spin_node(node, client.context)
    try:
        rec = node.processor.pipeline.recognizer
        assert rec.config.box_threshold == 0.05
        assert node.set_parameters([Parameter("recognizer.score_threshold", value=0.3)])[0].successful
        from aerotrack_msgs.msg import InstanceArray

        got = client.listen("/aerotrack/instances", InstanceArray)
        pub = client.publisher("/camera/image_raw", Image)
        wait_until(lambda: pub.get_subscription_count() > 0, 30, "discovery")
        pub.publish(image_bytes(frames(1)[0], STAMP0))
        wait_until(lambda: len(got) == 1, 120, "one output")
        assert node.processor.pipeline.recognizer.config.box_threshold == 0.3
        assert node.processor.engine.recognizer_config.score_threshold == 0.3
    finally:
        spin.set()
        t.join(5)
        node.shutdown()
        ex.shutdown()
        node.destroy_node()
        client.close()


def test_replay_exits_6_when_the_recognizer_fails_on_every_keyframe(models, bag: Path, tmp_path: Path,
                                                                     capsys) -> None:
    """A back-end that fails on every keyframe must not look like an empty scene: replay's own exit code 6,
    the count and the reason on stderr, ERROR diagnostics in the output. (Every call here runs past a
    recognizer.timeout_s of one microsecond: no model returns that fast.)"""
    out, ytvis = tmp_path / "out.mcap", tmp_path / "r.json"
    code = replay_main([str(bag), "--output", str(out), "--ytvis", str(ytvis), "--no-progress",
                        *cli_args({**params_for("owlv2+sam3", models), "recognizer.timeout_s": 1e-6})])
    captured = capsys.readouterr()
    assert code == 6, captured.err
    assert "failed on every keyframe" in captured.err and "timeout_s" in captured.err
    assert "recognizer failed on" in captured.out
    with open_bag(out) as r:
        last = [m.msg for m in r.messages(["/diagnostics"])][-1].status[0]
    assert last.level in (2, b"\x02") and "recognizer" in last.message
    assert json.loads(ytvis.read_text()) == []
