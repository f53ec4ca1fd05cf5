"""Validation of GT / results (clear ValueError naming file, entry and field) and the aerotrack-eval CLI."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from aerotrack_ros.eval import evaluate, evaluate_files
from aerotrack_ros.eval.boxmask import box_rle
from aerotrack_ros.eval.cli import main

H, W = 12, 16


def _case() -> tuple[dict, list]:
    segs = [box_rle(1, 1, 5, 5, H, W), None, box_rle(2, 1, 5, 5, H, W)]
    gt = {"videos": [{"id": 1, "length": 3, "width": W, "height": H}],
          "categories": [{"id": 1, "name": "car"}, {"id": 2, "name": "bus"}],
          "annotations": [{"id": 1, "video_id": 1, "category_id": 1, "segmentations": segs},
                          {"id": 2, "video_id": 1, "category_id": 2, "segmentations": copy.deepcopy(segs)}]}
    res = [{"video_id": 1, "category_id": 1, "score": 0.8, "segmentations": copy.deepcopy(segs)}]
    return gt, res


def _gt_bad(mutate) -> tuple[dict, list]:
    gt, res = _case()
    mutate(gt)
    return gt, res


def _res_bad(mutate) -> tuple[dict, list]:
    gt, res = _case()
    mutate(res)
    return gt, res


def _set(obj, path: tuple, value):
    for key in path[:-1]:
        obj = obj[key]
    obj[path[-1]] = value


BAD = {
    "unknown_gt_category": (_gt_bad(lambda g: _set(g, ("annotations", 1, "category_id"), 7)),
                            r"annotations\[1\]\.category_id: unknown category id 7"),
    "unknown_gt_video": (_gt_bad(lambda g: _set(g, ("annotations", 0, "video_id"), 3)),
                         r"annotations\[0\]\.video_id: unknown video id 3"),
    "duplicate_annotation_id": (_gt_bad(lambda g: _set(g, ("annotations", 1, "id"), 1)),
                                r"annotations\[1\]\.id: duplicate annotation id 1"),
    "gt_frame_count": (_gt_bad(lambda g: g["annotations"][0]["segmentations"].pop()),
                       r"annotations\[0\]\.segmentations: 2 frames but video 1 has 3"),
    "gt_rle_size": (_gt_bad(lambda g: _set(g, ("annotations", 0, "segmentations", 2), box_rle(0, 0, 2, 2, H, W + 1))),
                    r"annotations\[0\]\.segmentations\[2\]: RLE size \[12, 17\] does not match"),
    "gt_rle_runs": (_gt_bad(lambda g: _set(g, ("annotations", 0, "segmentations", 0),
                                           {"size": [H, W], "counts": box_rle(0, 0, 2, 2, H + 3, W)["counts"]})),
                    r"segmentations\[0\]: RLE runs sum to 240, expected H\*W = 192"),
    "gt_rle_garbage": (_gt_bad(lambda g: _set(g, ("annotations", 0, "segmentations", 0),
                                              {"size": [H, W], "counts": "\x7f\x7f"})),
                       r"segmentations\[0\]: RLE 'counts' string is malformed"),
    "gt_missing_field": (_gt_bad(lambda g: g["annotations"][1].pop("segmentations")),
                         r"annotations\[1\]: missing field 'segmentations'"),
    "gt_bad_video_size": (_gt_bad(lambda g: _set(g, ("videos", 0, "width"), 0)),
                          r"videos\[0\]\.width: expected a positive integer"),
    "unknown_result_category": (_res_bad(lambda r: _set(r, (0, "category_id"), 5)),
                                r"\[0\]\.category_id: unknown category id 5"),
    "unknown_result_video": (_res_bad(lambda r: _set(r, (0, "video_id"), 2)), r"\[0\]\.video_id: unknown video id 2"),
    "result_frame_count": (_res_bad(lambda r: r[0]["segmentations"].append(None)),
                           r"\[0\]\.segmentations: 4 frames but video 1 has 3 frames"),
    "result_rle_size": (_res_bad(lambda r: _set(r, (0, "segmentations", 0), box_rle(0, 0, 2, 2, H + 1, W))),
                        r"\[0\]\.segmentations\[0\]: RLE size \[13, 16\]"),
    "score_above_1": (_res_bad(lambda r: _set(r, (0, "score"), 1.5)), r"\[0\]\.score: 1.5 is outside \[0, 1\]"),
    "score_negative": (_res_bad(lambda r: _set(r, (0, "score"), -0.1)), r"\[0\]\.score: -0.1 is outside"),
    "score_nan": (_res_bad(lambda r: _set(r, (0, "score"), float("nan"))), r"\[0\]\.score: nan .*not finite"),
    "score_string": (_res_bad(lambda r: _set(r, (0, "score"), "0.5")), r"\[0\]\.score: expected a number"),
    "results_not_list": ((_case()[0], {"video_id": 1}),
                         r"expected a JSON list"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_raises_named_value_error(name: str) -> None:
    (gt, res), pattern = BAD[name]
    with pytest.raises(ValueError, match=pattern):
        evaluate(gt, res)


def test_good_case_is_accepted() -> None:
    gt, res = _case()
    m = evaluate(gt, res)
    assert m["per_category"]["car"]["HOTA"] == pytest.approx(100.0)
    assert m["per_category"]["bus"]["HOTA"] == 0.0
    assert m["overall"]["HOTA"] == pytest.approx(50.0)


def test_uncompressed_rle_counts_are_accepted() -> None:
    gt, res = _case()
    counts = [13, 5, 7, 5, 7, 5, 7, 5, 7, 5, H * W - 13 - 25 - 28]  # a 5x5 block at (1, 1) column-major
    gt["annotations"][0]["segmentations"][0] = {"size": [H, W], "counts": counts}
    assert evaluate(gt, res)["per_category"]["car"]["HOTA"] == pytest.approx(100.0)
    gt["annotations"][0]["segmentations"][0] = {"size": [H, W], "counts": counts[:-1]}
    with pytest.raises(ValueError, match=r"segmentations\[0\]: RLE runs sum to"):
        evaluate(gt, res)


def test_files_errors_name_the_file(tmp_path: Path) -> None:
    gt, res = _case()
    g, r = tmp_path / "gt.json", tmp_path / "res.json"
    g.write_text(json.dumps(gt))
    r.write_text('[{"video_id": 1,')
    with pytest.raises(ValueError, match=r"results .*res\.json: malformed JSON at line 1"):
        evaluate_files(str(g), str(r))
    r.write_text(json.dumps([{**res[0], "score": 2}]))
    with pytest.raises(ValueError, match=r"results .*res\.json: \[0\]\.score"):
        evaluate_files(str(g), str(r))
    with pytest.raises(ValueError, match=r"GT .*nope\.json: cannot read"):
        evaluate_files(str(tmp_path / "nope.json"), str(r))


def test_cli_writes_table_json_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    gt, res = _case()
    g, r = tmp_path / "gt.json", tmp_path / "res.json"
    g.write_text(json.dumps(gt))
    r.write_text(json.dumps(res))
    out, png = tmp_path / "m.json", tmp_path / "m.png"
    assert main(["--gt", str(g), "--results", str(r), "--json", str(out), "--plot", str(png)]) == 0
    table = capsys.readouterr().out
    assert "car" in table and "bus" in table and "overall" in table
    metrics = json.loads(out.read_text())
    for key in ("HOTA", "DetA", "AssA", "mAP", "MaskJ", "gt_tracks"):
        assert key in metrics["per_category"]["car"] and key in metrics["overall"]
    assert metrics["overall"]["gt_tracks"] == 2
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_bad_input_exits_non_zero_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    gt, res = _case()
    gt["annotations"][1]["id"] = 1
    g, r = tmp_path / "gt.json", tmp_path / "res.json"
    g.write_text(json.dumps(gt))
    r.write_text(json.dumps(res))
    assert main(["--gt", str(g), "--results", str(r)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "duplicate annotation id 1" in err and "gt.json" in err
