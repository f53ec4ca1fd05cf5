"""``aerotrack-view``: ground-station helpers for the node's outputs.

    aerotrack-view layout [--namespace /uav1 --namespace /uav2] [--image-topic camera/image_raw] [-o FILE]
    aerotrack-view tracks OUT.mcap [--node /aerotrack]

``layout`` writes a Foxglove layout (the app's "Import from file..." JSON) with one tab per drone
namespace: the camera image with ``~/annotations`` drawn by the Image panel, the pre-rendered
``~/overlay/compressed`` (the one to use over a radio link), a Map panel with the geo-referenced tracks
(``~/tracks/geojson``) over the drone's NavSatFix, the ``~/tracks`` table and the drone's diagnostics; beside the tabs, a diagnostics summary of every drone. ``tracks`` prints the lifecycle of
every global id in an output MCAP of ``aerotrack-replay`` (or a recording of the node): its label and
its states with frame ranges, e.g. ``#7 car  NEW 0  ACTIVE 1-74  LOST 75-99  RECOVERED 100  ACTIVE 101-149``.

Exit codes: 0 success; 2 bad usage or input (one-line reason).
"""

from __future__ import annotations

import argparse
import json
import sys
from itertools import groupby
from pathlib import Path
from typing import Any

from aerotrack_ros.outputs import check_outputs, describe, write_text
from aerotrack_ros.params import NODE_NAME

STATE_NAMES = ("NEW", "ACTIVE", "LOST", "RECOVERED", "ENDED")  # aerotrack_msgs/Track STATE_*


def _ns(namespace: str) -> str:
    ns = "/" + namespace.strip().strip("/")
    if any(not part or not (part[0].isalpha() or part[0] == "_") or not all(c.isalnum() or c == "_" for c in part)
           for part in ns.strip("/").split("/") if ns != "/"):
        raise ValueError(f"namespace {namespace!r} is not a ROS namespace (e.g. /uav1)")
    return "" if ns == "/" else ns


def _key(ns: str) -> str:
    """A panel-id suffix for a namespace (letters, digits, underscores)."""
    return ns.strip("/").replace("/", "_") or "root"


def layout(namespaces: list[str], image_topic: str = "camera/image_raw", node: str = NODE_NAME,
           fix_topic: str = "mavros/global_position/global") -> dict[str, Any]:
    """The Foxglove layout (app export format: configById + mosaic layout) for drones ``namespaces``; the Map
    panel follows the drone's ``fix_topic`` (NavSatFix) and draws ``~/tracks/geojson`` over it."""
    nss = [_ns(n) for n in namespaces] or [""]
    if len(set(nss)) != len(nss):
        raise ValueError(f"namespaces repeat: {', '.join(namespaces)}")
    config: dict[str, Any] = {}
    tabs = []
    for ns in nss:
        k, fq = _key(ns), f"{ns}/{node}"
        camera = image_topic if image_topic.startswith("/") else f"{ns}/{image_topic.lstrip('/')}"
        fix = fix_topic if fix_topic.startswith("/") else f"{ns}/{fix_topic.lstrip('/')}"
        ids = {name: f"{kind}!{k}_{name}" for name, kind in (
            ("camera", "Image"), ("overlay", "Image"), ("tracks", "Table"), ("status", "DiagnosticStatusPanel"),
            ("map", "map"))}
        config[ids["camera"]] = {
            "foxglovePanelTitle": f"{ns or '/'}: camera + annotations",
            "imageMode": {"imageTopic": camera, "annotations": {f"{fq}/annotations": {"visible": True}},
                          "synchronize": True}}  # annotations carry the image's stamp
        config[ids["overlay"]] = {"foxglovePanelTitle": f"{ns or '/'}: overlay (JPEG)",
                                  "imageMode": {"imageTopic": f"{fq}/overlay/compressed"}}
        # Foxglove's Map panel: every NavSatFix and GeoJSON topic is drawn unless disabled; it follows the drone
        config[ids["map"]] = {"foxglovePanelTitle": f"{ns or '/'}: tracks on the map", "customTileUrl": "",
                              "disabledTopics": [], "followTopic": fix, "layer": "map",
                              "topicColors": {fix: "#ffffff", f"{fq}/tracks/geojson": "#ffd700"}, "zoomLevel": 18}
        config[ids["tracks"]] = {"foxglovePanelTitle": f"{ns or '/'}: tracks", "topicPath": f"{fq}/tracks.tracks"}
        config[ids["status"]] = {"foxglovePanelTitle": f"{ns or '/'}: diagnostics", "topicToRender": "/diagnostics",
                                 "selectedHardwareId": fq, "selectedName": f"{fq}: pipeline", "splitFraction": 0.5}
        tabs.append({"title": ns.strip("/") or node, "layout": {
            "direction": "column", "splitPercentage": 62,
            "first": {"direction": "row", "first": ids["camera"], "splitPercentage": 40,
                      "second": {"direction": "row", "first": ids["overlay"], "second": ids["map"],
                                 "splitPercentage": 50}},
            "second": {"direction": "row", "first": ids["tracks"], "second": ids["status"], "splitPercentage": 60}}})
    config["Tab!drones"] = {"activeTabIdx": 0, "tabs": tabs}
    config["DiagnosticSummary!all"] = {"foxglovePanelTitle": "all drones", "minLevel": 0, "pinnedIds": [],
                                       "hardwareIdFilter": "", "topicToRender": "/diagnostics", "sortByLevel": True}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
            "layout": {"direction": "row", "first": "Tab!drones", "second": "DiagnosticSummary!all",
                       "splitPercentage": 80}}


def dump(doc: dict[str, Any]) -> str:
    return json.dumps(doc, indent=2) + "\n"


def track_lives(path: Path, node: str = f"/{NODE_NAME}") -> list[str]:
    """One line per global id of ``{node}/tracks`` in a bag: label and state runs with frame ranges."""
    from aerotrack_ros.bag import open_bag

    topic = f"{node.rstrip('/')}/tracks"
    runs: dict[int, list[tuple[int, int]]] = {}  # id -> (state, frame) per message
    labels: dict[int, str] = {}
    with open_bag(path) as r:
        if topic not in r.list_topics():
            raise ValueError(f"{str(path)!r} has no {topic} (topics: {', '.join(r.list_topics()) or 'none'})")
        for m in r.messages([topic]):
            for t in m.msg.tracks:
                runs.setdefault(t.global_id, []).append((t.state, m.msg.frame_index))
                labels[t.global_id] = t.label
    lines = []
    for gid in sorted(runs):
        parts = []
        for state, group in groupby(runs[gid], key=lambda sf: sf[0]):
            frames = [f for _, f in group]
            span = str(frames[0]) if frames[0] == frames[-1] else f"{frames[0]}-{frames[-1]}"
            parts.append(f"{STATE_NAMES[state] if state < len(STATE_NAMES) else state} {span}")
        lines.append(f"#{gid} {labels[gid]}  " + "  ".join(parts))
    return lines


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="aerotrack-view", description=__doc__.split("\n\n")[0],
                                 epilog="exit codes: 0 ok, 2 bad usage or input")
    sub = ap.add_subparsers(dest="command", required=True)
    lay = sub.add_parser("layout", help="write a Foxglove layout for one or several drone namespaces")
    lay.add_argument("--namespace", "-n", action="append", default=[], help="drone namespace, e.g. /uav1 (repeat)")
    lay.add_argument("--image-topic", default="camera/image_raw",
                     help="camera topic the annotations are drawn on (relative: in each namespace)")
    lay.add_argument("--node", default=NODE_NAME, help="node name")
    lay.add_argument("--fix-topic", default="mavros/global_position/global",
                     help="the drone's NavSatFix the Map panel follows (relative: in each namespace)")
    lay.add_argument("--output", "-o", help="file to write (default: stdout)")
    tr = sub.add_parser("tracks", help="print the lifecycle of every id in an output bag")
    tr.add_argument("bag", help="output MCAP of aerotrack-replay, or a recording of the node's ~/tracks")
    tr.add_argument("--node", default=f"/{NODE_NAME}", help="the node's full name (its topics' prefix)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "layout":
            text = dump(layout(args.namespace, args.image_topic, args.node, args.fix_topic))
            if args.output:
                check_outputs([], {"--output": args.output})
                write_text(args.output, text)  # whole or not at all (aerotrack_ros.outputs)
            else:
                sys.stdout.write(text)
        else:
            print("\n".join(track_lives(Path(args.bag), args.node)))
    except OSError as exc:
        print(f"aerotrack-view: error: {describe(exc)}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"aerotrack-view: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
