"""aerotrack-build-dataset on UAVDT / VisDrone / MOT fixtures written here (box masks and a plugged segmenter)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from aerotrack_ros import rle
from aerotrack_ros.eval import evaluate, parse_gt
from aerotrack_ros.eval.build_dataset import BuildConfig, build, main

UAVDT_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "uavdt"

# frame, target_id, x, y, w, h, out_of_view, occlusion, category (1 car, 2 truck, 3 bus)
UAVDT_A = """\
1,1,10,20,30,15,1,1,1
2,1,12,21,30,15,1,1,1
3,1,14,22,30,15,1,1,1
1,2,1000,500,50,60,2,1,2
2,2,1010,505,50,60,2,1,2
2,3,-20,-10,40,30,3,1,3
4,3,2000,2000,10,10,3,1,3
"""
UAVDT_B = "1,7,100,100,20,20,1,1,3\n5,7,110,100,20,20,1,1,3\n"


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def _box(h: int, w: int, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
    m = np.zeros((h, w), dtype=bool)
    m[y0:y1, x0:x1] = True
    return m


def test_uavdt_box_masks(tmp_path: Path) -> None:
    a, b = _write(tmp_path, "M0001_gt_whole.txt", UAVDT_A), _write(tmp_path, "M0002_gt_whole.txt", UAVDT_B)
    out = tmp_path / "gt.json"
    assert main([str(a), str(b), "--format", "uavdt", "-o", str(out)]) == 0
    gt = json.loads(out.read_text())
    data = parse_gt(gt)  # valid YouTube-VIS GT
    assert gt["info"]["mask_source"] == "box"
    assert [(v["name"], v["length"], v["height"], v["width"]) for v in gt["videos"]] == [
        ("M0001", 4, 540, 1024), ("M0002", 5, 540, 1024)]
    cats = {c["name"]: c["id"] for c in gt["categories"]}
    assert (cats["person"], cats["car"], cats["truck"], cats["bus"], cats["vehicle"]) == (1, 2, 3, 4, 9)
    anns = {(x["video_id"], x["source_target_id"]): x for x in gt["annotations"]}
    assert len({x["id"] for x in gt["annotations"]}) == len(gt["annotations"]) == 4
    car = anns[(1, 1)]
    assert car["category_id"] == 2 and car["segmentations"][3] is None
    assert np.array_equal(rle.decode(car["segmentations"][1]), _box(540, 1024, 21, 36, 12, 42))
    truck = anns[(1, 2)]  # clipped at the right/bottom border
    assert truck["category_id"] == 3
    assert np.array_equal(rle.decode(truck["segmentations"][0]), _box(540, 1024, 500, 540, 1000, 1024))
    assert truck["areas"][1] == 14 * 35
    bus = anns[(1, 3)]  # clipped at the top-left; the frame-4 box lies outside the image → null
    assert bus["category_id"] == 4 and bus["segmentations"][3] is None
    assert np.array_equal(rle.decode(bus["segmentations"][1]), _box(540, 1024, 0, 20, 0, 20))
    assert gt["info"]["sequences"]["M0001"]["empty_masks"] == 1
    assert anns[(2, 7)]["segmentations"][1:4] == [None, None, None]
    assert len(data.gt[1]) == 3 and len(data.gt[2]) == 1
    perfect = [{"video_id": x["video_id"], "category_id": x["category_id"], "score": 1.0,
                "segmentations": x["segmentations"]} for x in gt["annotations"]]
    assert evaluate(gt, perfect)["overall"]["HOTA"] == pytest.approx(100.0)


def test_category_map_size_and_categories(tmp_path: Path) -> None:
    a = _write(tmp_path, "M0001_gt_whole.txt", UAVDT_A)
    out = tmp_path / "gt.json"
    assert main([str(a), "--format", "uavdt", "-o", str(out), "--width", "64", "--height", "48",
                 "--categories", "vehicle,bus", "--category-map", "1=vehicle,2=vehicle,3=bus"]) == 0
    gt = json.loads(out.read_text())
    assert gt["categories"] == [{"id": 1, "name": "vehicle"}, {"id": 2, "name": "bus"}]
    assert (gt["videos"][0]["height"], gt["videos"][0]["width"]) == (48, 64)
    # target 2 lies outside a 64x48 image in every frame → not written
    assert sorted((x["source_target_id"], x["category_id"]) for x in gt["annotations"]) == [(1, 1), (3, 2)]


def test_visdrone_and_mot_skip_ignored_rows(tmp_path: Path) -> None:
    # VisDrone: frame,id,x,y,w,h,score,category,trunc,occ — score 0 = ignored region, category 11 others
    vd = _write(tmp_path, "uav0001.txt", "1,1,0,0,5,5,1,4,0,0\n1,2,9,9,5,5,0,0,0,0\n1,3,20,0,5,5,1,11,0,0\n"
                                         "2,1,1,0,5,5,1,4,0,0\n2,4,30,5,4,8,1,10,0,0\n")
    gt = build([vd], BuildConfig("visdrone", 40, 60))
    assert sorted((x["source_target_id"], x["category_id"]) for x in gt["annotations"]) == [(1, 2), (4, 6)]
    assert gt["info"]["sequences"]["uav0001"]["skipped_boxes"] == {"ignore-flag": 1, "class 11": 1}
    # MOTChallenge: frame,id,x,y,w,h,conf,class,vis — conf 0 ignored, class 3 car, 8 distractor
    (tmp_path / "MOT17-02" / "gt").mkdir(parents=True)
    mot = _write(tmp_path / "MOT17-02" / "gt", "gt.txt", "1,1,0,0,5,5,1,1,1.0\n1,2,9,9,5,5,0,1,1.0\n"
                                                         "2,3,10,10,5,5,1,3,0.5\n2,4,20,20,5,5,1,8,1.0\n")
    gt = build([mot], BuildConfig("mot", 40, 60))
    assert gt["videos"][0]["name"] == "MOT17-02"
    assert sorted((x["source_target_id"], x["category_id"]) for x in gt["annotations"]) == [(1, 1), (3, 2)]


def test_segmenter_prompted_by_gt_boxes(tmp_path: Path) -> None:
    cv2 = pytest.importorskip("cv2")
    seq = _write(tmp_path, "M0001_gt_whole.txt", "1,1,4,4,10,8,1,1,1\n2,1,6,4,10,8,1,1,1\n2,2,30,20,6,6,1,1,2\n")
    img_dir = tmp_path / "imgs" / "M0001"
    img_dir.mkdir(parents=True)
    for i in range(3):
        cv2.imwrite(str(img_dir / f"img{i + 1:06d}.jpg"), np.full((32, 48, 3), 40 * i, np.uint8))
    calls = []

    def segment(image: np.ndarray, boxes: list) -> list[np.ndarray]:
        calls.append((image.shape, boxes))
        out = []
        for x1, y1, x2, y2 in boxes:  # left half of each box
            out.append(_box(image.shape[0], image.shape[1], int(y1), int(y2), int(x1), int((x1 + x2) / 2)))
        return out

    gt = build([seq], BuildConfig("uavdt", images=str(tmp_path / "imgs" / "{seq}" / "*.jpg")), segment)
    assert gt["info"]["mask_source"] == "segmenter"
    assert gt["videos"][0]["length"] == 3 and gt["videos"][0]["file_names"][0] == "img000001.jpg"
    assert calls == [((32, 48, 3), [(4.0, 4.0, 14.0, 12.0)]),
                     ((32, 48, 3), [(6.0, 4.0, 16.0, 12.0), (30.0, 20.0, 36.0, 26.0)])]
    m = rle.decode(gt["annotations"][0]["segmentations"][1])
    assert np.array_equal(m, _box(32, 48, 4, 12, 6, 11))


@pytest.mark.parametrize("text, pattern", [
    ("1,1,10,20,30\n", r"M0001_gt_whole.txt:1: expected at least 9 columns"),
    ("1,1,10,20,30,15,1,1,1\n1,1,11,20,30,15,1,1,1\n", r":2: duplicate box for target 1 in frame 1"),
    ("0,1,10,20,30,15,1,1,1\n", r":1: frame 0 < 1"),
    ("1,1,10,x,30,15,1,1,1\n", r":1: non-numeric value"),
    ("1,1,10,20,-3,15,1,1,1\n", r":1: negative box size"),
])
def test_bad_box_files(tmp_path: Path, capsys: pytest.CaptureFixture, text: str, pattern: str) -> None:
    a = _write(tmp_path, "M0001_gt_whole.txt", text)
    assert main([str(a), "--format", "uavdt", "-o", str(tmp_path / "o.json")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    with pytest.raises(ValueError, match=pattern):
        build([a], BuildConfig("uavdt"))


def test_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    a = _write(tmp_path, "M0001_gt_whole.txt", UAVDT_A)
    o = str(tmp_path / "o.json")
    assert main([str(a), "--format", "uavdt", "-o", o, "--category-map", "1=plane"]) == 1
    assert "plane" in capsys.readouterr().err
    assert main([str(a), "--format", "uavdt", "-o", o, "--category-map", "x=car"]) == 1
    assert "'x=car'" in capsys.readouterr().err
    assert main([str(a), "--format", "mot", "-o", o]) == 1  # MOT needs --width/--height
    assert "image size unknown" in capsys.readouterr().err


@pytest.mark.skipif(not (UAVDT_DIR / "M0101_gt_whole.txt").exists(), reason="shared UAVDT data absent")
def test_real_uavdt_sequence() -> None:
    gt = build([UAVDT_DIR / "M0101_gt_whole.txt"], BuildConfig("uavdt"))
    data = parse_gt(gt)
    n_masks = sum(s is not None for t in data.gt[1] for s in t.segs)
    assert gt["videos"][0]["length"] == 407 and len(gt["annotations"]) == 20
    assert n_masks + gt["info"]["sequences"]["M0101"]["empty_masks"] == 5414
