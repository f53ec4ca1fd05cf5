"""Camera motion through the user's commands: aerotrack-generate-bag makes a static, a panning and a zooming
scene with 30 % keyframe misses (tracks are lost for whole segments) and the panning scene without misses,
aerotrack-replay runs each with ``-p lia.profile:=paper`` and ``-p lia.profile:=uav``, aerotrack-eval's metrics
compare them. The uav profile (robust camera motion + motion model) must never be below the paper's LIA, and
must keep ids the paper loses when tracks are lost during the pan.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from aerotrack_ros.cli.replay import main as replay
from aerotrack_ros.eval import evaluate_files
from aerotrack_ros.sim.cli import main as generate

SCENES = {  # generator preset and camera, keyframe miss rate: 320 x 256, 75 frames, keyframes every 10 frames
    "static": (["--preset", "mech_occluders", "--pan", "0,0"], 0.3),
    "pan": (["--preset", "mech_fastpan"], 0.0),  # 5.5, 1.8 px per frame
    "pan_misses": (["--preset", "mech_fastpan"], 0.3),
    "zoom": (["--preset", "mech_zoom"], 0.3),  # 1.0 -> 1.7 over the clip
}


def replay_metrics(tmp_path: Path, bag: Path, profile: str) -> dict:
    cv2.setRNGSeed(7)  # the flow segmenter's GrabCut draws from OpenCV's global RNG
    res = tmp_path / f"{profile}.json"
    assert replay([str(bag), "--output", str(tmp_path / f"{profile}.mcap"), "--ytvis", str(res), "--no-progress",
                   "-p", f"lia.profile:={profile}", "-p", "keyframe_interval:=10"]) == 0
    return evaluate_files(str(bag.with_name("scene.gt.json")), str(res))["overall"]


@pytest.mark.parametrize("scene", list(SCENES))
def test_uav_profile_is_never_below_the_paper(tmp_path: Path, scene: str) -> None:
    bag = tmp_path / "scene.mcap"
    args, miss = SCENES[scene]
    assert generate([*args, "--seed", "3", "--frames", "75", "--size", "320x256", "--miss-rate", str(miss),
                     "--out", str(bag)]) == 0
    paper, uav = (replay_metrics(tmp_path, bag, p) for p in ("paper", "uav"))
    assert paper["gt_tracks"] == uav["gt_tracks"] > 5
    assert uav["HOTA"] >= paper["HOTA"] - 1e-9, (paper["HOTA"], uav["HOTA"])
    assert uav["AssA"] >= paper["AssA"] - 1e-9 and uav["IDF1"] >= paper["IDF1"] - 1e-9
    assert uav["pred_tracks"] <= paper["pred_tracks"]  # ids per GT object: never more with uav
    assert uav["DetA"] == pytest.approx(paper["DetA"])  # association only: the same masks
    print(scene, {k: (paper[k], uav[k]) for k in ("HOTA", "AssA", "IDF1", "pred_tracks", "gt_tracks")})
    if scene == "pan_misses":  # the paper's centre gate loses ids the camera motion keeps
        assert uav["HOTA"] >= paper["HOTA"] + 1.0 and uav["pred_tracks"] < paper["pred_tracks"], (paper, uav)
