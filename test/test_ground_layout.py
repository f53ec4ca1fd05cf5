"""The ground-station example: config/foxglove_ground_station.json (aerotrack-view layout) names stock panels
and only topics and fields the node publishes; aerotrack-view tracks; the MCAP schema decodes independently."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from test_ground_replay import replay

from aerotrack_ros.bag.names import COMPRESSED_TYPE, IMAGE_TYPE
from aerotrack_ros.cli.view import layout
from aerotrack_ros.cli.view import main as view_main
from aerotrack_ros.frames import OUTPUTS
from aerotrack_ros.geo_frames import GEO_OUTPUTS
from aerotrack_ros.messages import typestore

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "config" / "foxglove_ground_station.json"
DRONES = ["/uav1", "/uav2"]
# stock Foxglove panel types of the app's layout format and the config keys this layout relies on
PANELS = {"Image": {"imageMode", "foxglovePanelTitle"}, "Table": {"topicPath", "foxglovePanelTitle"},
          "DiagnosticStatusPanel": {"topicToRender", "selectedHardwareId", "selectedName", "splitFraction",
                                    "foxglovePanelTitle"},
          "DiagnosticSummary": {"minLevel", "pinnedIds", "hardwareIdFilter", "topicToRender", "sortByLevel",
                                "foxglovePanelTitle"},
          "Tab": {"activeTabIdx", "tabs"},
          "map": {"foxglovePanelTitle", "customTileUrl", "disabledTopics", "followTopic", "layer", "topicColors",
                  "zoomLevel"}}


def leaves(tree: object) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    assert isinstance(tree, dict) and tree["direction"] in ("row", "column"), tree
    assert set(tree) <= {"first", "second", "direction", "splitPercentage"}
    assert 0 < tree.get("splitPercentage", 50) < 100
    return leaves(tree["first"]) + leaves(tree["second"])


def published(ns: str) -> dict[str, str]:
    """Topic -> type of everything the node named aerotrack publishes in namespace ``ns``, and its input."""
    out = {("/diagnostics" if k == "diagnostics" else f"{ns}/aerotrack/{k}"): t for k, t in OUTPUTS.items()}
    out[f"{ns}/camera/image_raw"] = IMAGE_TYPE  # the default image_topic, relative to the namespace
    out.update({f"{ns}/aerotrack/{k}": t for k, t in GEO_OUTPUTS.items()})  # with geo.fix_topic set
    out[f"{ns}/mavros/global_position/global"] = "sensor_msgs/msg/NavSatFix"  # the geo input the Map follows
    return out


def field_exists(msgtype: str, path: list[str]) -> bool:
    store = typestore()
    for name in path:
        fields = dict(store.fielddefs[msgtype][1])
        if name not in fields:
            return False
        _, spec = fields[name]
        msgtype = spec[0][1] if isinstance(spec, tuple) and spec and isinstance(spec[0], tuple) else spec
    return True


def test_layout_file_is_the_generated_one_and_consistent() -> None:
    doc = json.loads(LAYOUT.read_text())
    assert doc == layout(DRONES)  # regenerate: aerotrack-view layout -n /uav1 -n /uav2 -o config/...
    assert set(doc) == {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}
    cfg = doc["configById"]
    for pid, conf in cfg.items():
        kind, _, suffix = pid.partition("!")
        assert kind in PANELS and suffix and set(conf) <= PANELS[kind], pid
    tabs = cfg["Tab!drones"]["tabs"]
    assert [t["title"] for t in tabs] == ["uav1", "uav2"]
    placed = leaves(doc["layout"]) + [p for t in tabs for p in leaves(t["layout"])]
    assert sorted(placed) == sorted(cfg)  # every panel placed exactly once, nothing dangling
    topics = {t: ty for ns in DRONES for t, ty in published(ns).items()}
    for pid, conf in cfg.items():
        if pid.startswith("Image!"):
            mode = conf["imageMode"]
            assert topics[mode["imageTopic"]] in (IMAGE_TYPE, COMPRESSED_TYPE)
            for ann in mode.get("annotations", {}):
                assert topics[ann] == "foxglove_msgs/msg/ImageAnnotations"
        if pid.startswith("Table!"):
            topic, *path = conf["topicPath"].split(".")
            assert topics[topic] == "aerotrack_msgs/msg/TrackArray" and field_exists(topics[topic], path)
        if pid.startswith("map!"):  # follows the drone's fix; draws the node's GeoJSON over it
            assert topics[conf["followTopic"]] == "sensor_msgs/msg/NavSatFix"
            assert {topics[t] for t in conf["topicColors"]} == {"sensor_msgs/msg/NavSatFix", "foxglove_msgs/msg/GeoJSON"}
        if "topicToRender" in conf:
            assert topics[conf["topicToRender"]] == "diagnostic_msgs/msg/DiagnosticArray"
        if pid.startswith("DiagnosticStatusPanel!"):  # the node's status: hardware_id and name
            ns = "/" + pid.split("!")[1].split("_")[0]
            assert (conf["selectedHardwareId"], conf["selectedName"]) == (f"{ns}/aerotrack", f"{ns}/aerotrack: pipeline")
    assert field_exists("aerotrack_msgs/msg/TrackArray", ["tracks", "label"])
    assert not field_exists("aerotrack_msgs/msg/TrackArray", ["tracks", "colour"])
    per_drone = {ns: [p for p in cfg if p.split("!")[1].startswith(ns.strip("/") + "_")] for ns in DRONES}
    assert all(len(v) == 5 for v in per_drone.values())


def test_layout_cli(tmp_path: Path, capsys) -> None:
    out = tmp_path / "l.json"
    assert view_main(["layout", "-n", "/a/b", "--image-topic", "/cam/img", "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["configById"]["Image!a_b_camera"]["imageMode"]["imageTopic"] == "/cam/img"
    assert doc["configById"]["Table!a_b_tracks"]["topicPath"] == "/a/b/aerotrack/tracks.tracks"
    for bad in (["layout", "-n", "uav 1"], ["layout", "-n", "/u1", "-n", "u1"]):
        assert view_main(bad) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("lay")
    code, out = replay(tmp, ROOT / "bags" / "occlusion", frames=80)
    assert code == 0
    return out


def test_tracks_cli_prints_each_life(replayed: Path, capsys) -> None:
    assert view_main(["tracks", str(replayed)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) >= 20 and all(line.startswith("#") for line in lines)
    assert any("LOST 25-74  ENDED 75" in line for line in lines), lines
    assert any("LOST" in line and "RECOVERED 75  ACTIVE 76-79" in line for line in lines), lines
    assert view_main(["tracks", str(ROOT / "bags" / "raw_short.mcap")]) == 2
    assert "has no /aerotrack/tracks" in capsys.readouterr().err


def test_annotation_schema_in_the_mcap_decodes_independently(replayed: Path) -> None:
    """What Foxglove does with a file: decode the channel from the ros2msg schema stored in it (mcap_ros2)."""
    n = 0
    with open(replayed, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, _, _, msg in reader.iter_decoded_messages(topics=["/aerotrack/annotations"]):
            assert (schema.name, schema.encoding) == ("foxglove_msgs/msg/ImageAnnotations", "ros2msg")
            assert "MSG: foxglove_msgs/PointsAnnotation" in schema.data.decode()
            assert all(p.type == 2 and len(p.points) >= 4 and p.thickness > 0 for p in msg.points)
            assert all(t.text.startswith("#") and t.font_size > 0 for t in msg.texts)
            assert not msg.circles and msg.timestamp.sec > 0
            n += 1
    assert n == 80
