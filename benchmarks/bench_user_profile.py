"""Where ``aerotrack-replay``'s CPU goes, stage by stage, against the decode + DIS floor of the same run.

Per bag: the floor command of ``bench_user_replay.py`` (read + decode + gray + DIS on every frame, start-up
included) and ``aerotrack-replay BAG --output O.mcap --ytvis R.json`` (every output topic) in a child
process whose stage functions are wrapped with CPU timers (``time.process_time``: every thread of the
process, OpenCV's included; each stage exclusive of the stages it calls, so the stages add up to the
process's user + sys time). Wrapping costs about a microsecond per call (a few hundred calls per frame),
unlike cProfile, which charges every Python call and inflates Python-heavy code.
The stages are grouped: ``floor`` (image decode, gray + DIS: the per-frame work of the floor command),
``start-up+rest`` (imports, bag read, results file: the floor command has its own start-up and bag read),
``propagation``, ``keyframe``, ``engine`` and ``outputs``; ``min_ratio_without`` says which ratio to the
floor would be left if a group cost nothing, i.e. how far a target is out of reach of work on the others.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_user_profile.py [--bags light_pan dense gen_light gen_dense]
Prints a table and JSON, writes benchmarks/results/user_profile.json.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from bench_user_replay import BUNDLED, GENERATED, bench_bags, command, timed

OUT = Path(__file__).resolve().parent / "results"
# (stage, group, module, qualified name): the wrapped functions
STAGES = [
    ("image decode (CDR, JPEG, RGB)", "floor", "aerotrack_ros.frames", "FrameProcessor.decode"),
    ("gray + DIS flow", "floor", "aerotrack_ros.backends.flow_segmenter", "FlowSegmenter._track"),
    ("keyframe masks", "keyframe", "aerotrack_ros.backends.flow_segmenter", "FlowSegmenter._start"),
    ("template match: NCC maps", "propagation", "aerotrack_ros.backends.flow_propagation", "masked_ncc_maps"),
    ("template match: rest", "propagation", "aerotrack_ros.backends.flow_propagation", "Propagation._match"),
    ("median flows", "propagation", "aerotrack_ros.backends.flow_propagation", "Propagation._median_flows"),
    ("trim (published masks)", "propagation", "aerotrack_ros.backends.flow_propagation", "Propagation._trimmed"),
    ("trim (published masks)", "propagation", "aerotrack_ros.backends.flow_propagation",
     "Propagation._object_pixels"),
    ("place / warp", "propagation", "aerotrack_ros.backends.flow_propagation", "Propagation._place"),
    ("place / warp", "propagation", "aerotrack_ros.backends.flow_propagation", "Propagation._place_warped"),
    ("place / warp", "propagation", "aerotrack_ros.backends.flow_propagation", "Propagation._warp"),
    ("propagation: rest", "propagation", "aerotrack_ros.backends.flow_propagation", "Propagation._propagate"),
    ("engine: LIA, recognizer calls, filter", "engine", "aerotrack_ros.core.engine", "AeroTrackEngine.push"),
    ("detections input (CDR)", "engine", "aerotrack_ros.bag_input", "detections_from_cdr"),
    ("RLE", "outputs", "aerotrack_ros.frames", "encode_instances"),
    ("annotation outlines", "outputs", "aerotrack_ros.msg_encode", "outline_polygons_many"),
    ("CDR encoders (instances, detections, tracks, annotations)", "outputs", "aerotrack_ros.messages",
     "MessageFactory.instances_cdr"),
    ("CDR encoders (instances, detections, tracks, annotations)", "outputs", "aerotrack_ros.messages",
     "MessageFactory.detections_cdr"),
    ("CDR encoders (instances, detections, tracks, annotations)", "outputs", "aerotrack_ros.messages",
     "MessageFactory.tracks_cdr"),
    ("CDR encoders (instances, detections, tracks, annotations)", "outputs", "aerotrack_ros.messages",
     "MessageFactory.annotations_cdr"),
    ("label image, overlay (render, JPEG, rosbags CDR)", "outputs", "aerotrack_ros.messages",
     "MessageFactory.label_image"),
    ("label image, overlay (render, JPEG, rosbags CDR)", "outputs", "aerotrack_ros.frames", "FrameOutput.overlay"),
    ("label image, overlay (render, JPEG, rosbags CDR)", "outputs", "aerotrack_ros.messages",
     "MessageFactory.compressed"),
    ("label image, overlay (render, JPEG, rosbags CDR)", "outputs", "aerotrack_ros.messages",
     "MessageFactory.serialize"),
    ("MCAP write", "outputs", "aerotrack_ros.cli.outputs", "BagSink.emit"),
    ("YouTube-VIS collect + frame bookkeeping", "outputs", "aerotrack_ros.cli.outputs", "BagSink.frame_done"),
    ("YouTube-VIS collect + frame bookkeeping", "outputs", "aerotrack_ros.frames", "FrameProcessor.stage_emit"),
    ("frame path: rest", "outputs", "aerotrack_ros.frames", "FrameProcessor.process"),
]
REST = ("start-up, bag read, results file, rest", "start-up+rest")


def child(bag: str, tmp: str) -> None:
    """Run the replay with every stage wrapped; print the exclusive CPU s per stage as JSON."""
    acc: dict[str, float] = {}
    stack: list[float] = []

    def wrap(label: str, fn: Callable) -> Callable:
        def timed_fn(*a: object, **k: object) -> object:
            t0 = time.process_time()
            stack.append(0.0)
            try:
                return fn(*a, **k)
            finally:
                dt = time.process_time() - t0
                inner = stack.pop()
                acc[label] = acc.get(label, 0.0) + dt - inner
                if stack:
                    stack[-1] += dt
        return timed_fn

    for label, _, mod, qualname in STAGES:
        owner: object = importlib.import_module(mod)
        *path, name = qualname.split(".")
        for p in path:
            owner = getattr(owner, p)
        setattr(owner, name, wrap(label, getattr(owner, name)))
    from aerotrack_ros.cli import replay

    rc = replay.main([bag, "--output", f"{tmp}/p.mcap", "--ytvis", f"{tmp}/p.json", "--no-progress"])
    ru = resource.getrusage(resource.RUSAGE_SELF)
    total = ru.ru_utime + ru.ru_stime
    acc[REST[0]] = total - sum(acc.values())
    print(json.dumps({"rc": rc, "total_cpu_s": total, "stages_s": acc}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--child", nargs=2, metavar=("BAG", "TMP"), help=argparse.SUPPRESS)
    ap.add_argument("--bags", nargs="*", default=[*BUNDLED, *GENERATED], choices=[*BUNDLED, *GENERATED])
    ap.add_argument("--repeats", type=int, default=2, help="runs of each command; the least CPU counts")
    ap.add_argument("--label", default="")
    ap.add_argument("--out", default=str(OUT / "user_profile.json"))
    a = ap.parse_args()
    if a.child:
        child(*a.child)
        return
    groups = {label: group for label, group, *_ in STAGES} | {REST[0]: REST[1]}
    res: dict = {"label": a.label, "cpus": os.cpu_count(), "bags": {}}
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        bags = bench_bags(a.bags, tmp)
        for name, bag in bags.items():
            floors, runs = [], []
            for _ in range(a.repeats):
                c, _, r = timed(command("floor", bag, tmp))
                floors.append((c, json.loads(r.stdout)["frames"]))
                r = subprocess.run([sys.executable, __file__, "--child", str(bag), str(tmp)], capture_output=True,
                                   text=True, check=True, env={**os.environ})
                runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
            floor_s, frames = min(floors)
            run = min(runs, key=lambda x: x["total_cpu_s"])
            stages = dict(sorted(run["stages_s"].items(), key=lambda kv: -kv[1]))
            by_group: dict[str, float] = {}
            for label, s in stages.items():
                by_group[groups[label]] = by_group.get(groups[label], 0.0) + s
            total = run["total_cpu_s"]
            res["bags"][name] = {
                "frames": frames, "floor_cpu_s": round(floor_s, 3), "replay_cpu_s": round(total, 3),
                "ratio": round(total / floor_s, 3),
                "stages_ms_per_frame": {k: round(1e3 * v / frames, 3) for k, v in stages.items()},
                "stages_share": {k: round(v / total, 4) for k, v in stages.items()},
                "groups_over_floor": {g: round(v / floor_s, 3) for g, v in sorted(by_group.items(), key=lambda kv: -kv[1])},
                "min_ratio_without": {g: round((total - v) / floor_s, 3) for g, v in by_group.items() if g != "floor"},
            }
    res["load_avg"] = os.getloadavg()
    Path(a.out).write_text(json.dumps(res, indent=1))
    for name, b in res["bags"].items():
        print(f"{name}: {b['frames']} frames, replay {b['replay_cpu_s']} s CPU = {b['ratio']}x the floor "
              f"({b['floor_cpu_s']} s)")
        for k, ms in b["stages_ms_per_frame"].items():
            print(f"  {100 * b['stages_share'][k]:5.1f}%  {ms:7.2f} ms/frame  [{groups[k]}] {k}")
        print("  groups / floor:", b["groups_over_floor"], " ratio without a group:", b["min_ratio_without"])
    print(json.dumps(res))


if __name__ == "__main__":
    main()
