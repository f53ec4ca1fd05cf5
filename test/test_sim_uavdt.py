"""UAVDT trajectories rendered as bags (``aerotrack-generate-bag --uavdt``); the mask-quality harness on such a
bag: test_quality_harness.py.

The tests write their own small UAVDT-format MOT file (the real data set is not in the repository).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils

from aerotrack_ros.bag import image_to_rgb, open_bag
from aerotrack_ros.sim.cli import main as generate_main

FRAMES = 40
SCALE = 0.5  # rendered at 512 x 270 (UAVDT is 1024 x 540): boxes are scaled by this


def mot_rows() -> list[tuple[int, int, float, float, float, float, int, int, int]]:
    """frame (1-based), id, x, y, w, h, out_of_view, occlusion, category."""
    rows = []
    for f in range(1, FRAMES + 1):
        rows.append((f, 1, 300 + 3 * f, 200, 60, 28, 1, 1, 1))  # car driving right, 3 px/frame
        occ = 3 if 11 <= f <= 30 else 1  # medium occlusion from frame 11 to 30
        rows.append((f, 2, 600, 320, 110, 44, 1, occ, 2))  # standing truck
        rows.append((f, 3, 0, 100, 50, 26, 2, 1, 1))  # car half out of the left border (medium-out)
        rows.append((f, 4, 700 - 2 * f, 120, 22, 14, 1, 1, 1))  # small car (~77 px rendered)
    return rows


def write_mot(path: Path, shift_per_frame: float = 0.0) -> Path:
    lines = [f"{f},{i},{x + shift_per_frame * f:g},{y},{w},{h},{o},{c},{k}" for f, i, x, y, w, h, o, c, k in mot_rows()]
    path.write_text("\n".join(lines) + "\n")
    return path


def generate(tmp_path: Path, mot: Path, name: str, *extra: str) -> tuple[Path, dict]:
    bag = tmp_path / f"{name}.mcap"
    rc = generate_main(["--uavdt", str(mot), "--frames", str(FRAMES), "--size", "512x270", "--out", str(bag),
                        "--seed", "3", "--miss-rate", "0", "--jitter", "0", "--fp-rate", "0", *extra])
    assert rc == 0
    return bag, json.loads((tmp_path / f"{name}.gt.json").read_text())


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, Path]:
    tmp = tmp_path_factory.mktemp("uavdt")
    mot = write_mot(tmp / "M9999_gt_whole.txt")
    bag, gt = generate(tmp, mot, "scene", "--smooth", "1", "--camera", "static")
    return bag, gt, mot


def ann(gt: dict, tid: int) -> dict:
    return next(a for a in gt["annotations"] if a["id"] == tid)


def test_boxes_follow_the_real_trajectories_with_exact_gt(scene: tuple[Path, dict, Path]) -> None:
    bag, gt, _ = scene
    v = gt["videos"][0]
    assert (v["length"], v["width"], v["height"]) == (FRAMES, 512, 270)
    assert gt["info"]["source"] == "uavdt" and gt["info"]["sequence"] == "M9999"
    cats = {c["name"]: c["id"] for c in gt["categories"]}
    assert ann(gt, 1)["category_id"] == cats["car"] and ann(gt, 2)["category_id"] == cats["truck"]
    for f in range(FRAMES):  # the unflagged car fills its scaled box (x y w h) to within a pixel
        x, y, w, h = ann(gt, 1)["bboxes"][f]
        exp = np.array([300 + 3 * (f + 1), 200, 60, 28]) * SCALE
        assert np.abs(np.array([x, y, x + w, y + h]) - [exp[0], exp[1], exp[0] + exp[2], exp[1] + exp[3]]).max() <= 1.0
        seg = ann(gt, 1)["segmentations"][f]
        m = mask_utils.decode({"size": seg["size"], "counts": seg["counts"].encode()})
        assert m.sum() == ann(gt, 1)["areas"][f] and 0.6 * w * h < m.sum() <= w * h  # a vehicle shape, not the box
    with open_bag(bag) as r:
        assert r.message_count("/camera/image_raw") == FRAMES and r.message_count("/detections") == FRAMES
        assert r.message_count("/aerotrack/query") == 1


def test_occlusion_and_out_of_view_flags_are_rendered(scene: tuple[Path, dict, Path]) -> None:
    _, gt, _ = scene
    truck = np.array(ann(gt, 2)["areas"], float)
    clear = np.r_[truck[:10], truck[30:]]
    hidden = truck[10:30] / clear.mean()  # medium occlusion hides ~45 % (UAVDT: 30-70 %)
    assert np.ptp(clear) <= 0.02 * clear.mean()
    assert 0.3 < hidden.min() and hidden.max() < 0.75
    x, _, w, _ = ann(gt, 3)["bboxes"][0]  # medium-out at the border: visible part = the GT box
    assert x == 0 and abs(w - 50 * SCALE) <= 1.0


def test_same_seed_same_bytes_other_seed_other_looks(tmp_path: Path, scene: tuple[Path, dict, Path]) -> None:
    bag, gt, mot = scene
    again, gt2 = generate(tmp_path, mot, "again", "--smooth", "1", "--camera", "static")
    assert again.read_bytes() == bag.read_bytes() and gt2["annotations"] == gt["annotations"]
    other = tmp_path / "other.mcap"
    assert generate_main(["--uavdt", str(mot), "--frames", "5", "--size", "512x270", "--out", str(other),
                          "--seed", "4", "--smooth", "1", "--camera", "static"]) == 0
    first = next(image_to_rgb(m.msg) for m in open_bag(other).messages(["/camera/image_raw"]))
    mine = next(image_to_rgb(m.msg) for m in open_bag(bag).messages(["/camera/image_raw"]))
    assert not np.array_equal(first, mine)


def test_camera_follows_the_boxes_or_stays_still(tmp_path: Path) -> None:
    """Every box drifting 2 rendered px a frame (a camera pan in the real video): with --camera boxes
    the ground moves with them, with --camera static it does not."""
    mot = tmp_path / "M9998_gt_whole.txt"  # five parked cars top left; every box moves 4 source px a frame
    mot.write_text("".join(f"{f},{i},{40 * i + 4 * f},{30 + 25 * i},30,16,1,1,1\n"
                           for f in range(1, 12) for i in range(1, 6)))
    shifts = {}
    for mode in ("boxes", "static"):
        bag, _ = generate(tmp_path, mot, mode, "--camera", mode, "--frames", "11")
        frames = [cv2.cvtColor(image_to_rgb(m.msg), cv2.COLOR_RGB2GRAY).astype(np.float32)[130:, 250:]
                  for m in open_bag(bag).messages(["/camera/image_raw"])]  # bare ground, far from the cars
        (dx, dy), _ = cv2.phaseCorrelate(frames[0], frames[10], cv2.createHanningWindow(frames[0].shape[::-1],
                                                                                         cv2.CV_32F))
        shifts[mode] = (dx, dy)
    assert abs(shifts["boxes"][0] - 20.0) < 2.0 and abs(shifts["boxes"][1]) < 2.0
    assert abs(shifts["static"][0]) < 1.0 and abs(shifts["static"][1]) < 1.0


@pytest.mark.parametrize(("argv", "needle"), [
    (["--uavdt", "{missing}"], "does not exist"),
    (["--uavdt", "{bad}"], "bad_gt_whole.txt:2"),
    (["--uavdt", "{good}", "--preset", "dense"], "exclude each other"),
    (["--uavdt", "{good}", "--start-frame", "500"], "beyond"),
    (["--uavdt", "{good}", "--pan", "1"], "--pan"),
    (["--uavdt", "{good}", "--camera", "boxes", "--smooth", "0"], "smooth"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture, argv: list[str],
                                          needle: str) -> None:
    good = write_mot(tmp_path / "M9997_gt_whole.txt")
    bad = tmp_path / "bad_gt_whole.txt"
    bad.write_text("1,1,10,10,20,20,1,1,1\n1,1,x,10,20,20,1,1,1\n")
    names = {"missing": str(tmp_path / "nope.txt"), "bad": str(bad), "good": str(good)}
    args = [a.format(**names) for a in argv] + ["--out", str(tmp_path / "o.mcap")]
    assert generate_main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aerotrack-generate-bag: error:") and needle in err[0]
    assert not (tmp_path / "o.mcap").exists()


def test_synthetic_pan_moves_the_whole_scene(tmp_path: Path, scene: tuple[Path, dict, Path]) -> None:
    _, gt, mot = scene
    _, panned = generate(tmp_path, mot, "panned", "--smooth", "1", "--camera", "static", "--pan", "1.5,0")
    for f in (0, 10, 20, 39):  # the standing truck: the camera pans right, so it drifts left 1.5 px a frame
        x0, y0, w0, _ = ann(gt, 2)["bboxes"][f]
        x1, y1, w1, _ = ann(panned, 2)["bboxes"][f]
        assert abs((x1 - x0) + 1.5 * f) <= 1.0 and abs(y1 - y0) <= 1.0 and abs(w1 - w0) <= 1.0
