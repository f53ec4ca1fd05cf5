"""aerotrack-benchmark: the paper's protocol over a multi-video dataset made of bundled bags, image folders."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from aerotrack_ros.bag import image_to_rgb, open_bag
from aerotrack_ros.batch.benchmark import main
from aerotrack_ros.eval import evaluate
from aerotrack_ros.eval.build_dataset import main as build_dataset
from aerotrack_ros.eval.dataset import truncate
from aerotrack_ros.eval.frames_bag import images_to_bag

BAGS = Path(__file__).resolve().parents[1] / "bags"
VIDEOS = ("raw_short", "occlusion")  # a bare MCAP and a rosbag2 folder
FRAMES = 20


def _gt(name: str) -> dict:
    return json.loads((BAGS / f"{name}.gt.json").read_text())


def _expected_runs() -> dict[str, set[str]]:
    """Video → names of the categories with a non-crowd GT track in it (one run each)."""
    out = {}
    for v in VIDEOS:
        gt = _gt(v)
        names = {c["id"]: c["name"] for c in gt["categories"]}
        out[v] = {names[a["category_id"]] for a in gt["annotations"] if not a.get("iscrowd", 0)}
    return out


def _rewrite(path: Path, video_id: int, cat_ids: dict[str, int]) -> list[dict]:
    """The test's own id rewrite of one run's results (replay writes video 1, category = query position)."""
    return [{**t, "video_id": video_id, "category_id": cat_ids[t["label"]]} for t in json.loads(path.read_text())]


def test_per_category_protocol_on_ray(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("ray")
    out = tmp_path / "bench"
    argv = [*(str(BAGS / f"{v}.gt.json") for v in VIDEOS), "--out", str(out), "--workers", "2",
            "--max-frames", str(FRAMES), "--no-progress"]
    assert main(argv) == 0
    expected = _expected_runs()
    n_runs = sum(map(len, expected.values()))
    assert f"2 videos, 8 categories, protocol per-category: {n_runs} replays" in capsys.readouterr().out
    # one single-phrase run per (video, category present in its GT)
    runs = sorted(p.stem for p in (out / "runs").glob("*.done"))
    assert runs == sorted(f"{v}__{c}" for v, cats in expected.items() for c in cats)
    cat_ids = {c["name"]: c["id"] for c in _gt("raw_short")["categories"]}
    merged = []
    for vid, v in enumerate(VIDEOS, 1):
        for c in expected[v]:
            tracks = json.loads((out / "runs" / f"{v}__{c}.json").read_text())
            assert {t["label"] for t in tracks} <= {c} and {t["category_id"] for t in tracks} <= {1}
            merged += _rewrite(out / "runs" / f"{v}__{c}.json", vid, cat_ids)
    # the merged GT: both videos, ids 1 and 2, cut to the replayed frames
    gt = {"videos": [], "categories": _gt("raw_short")["categories"], "annotations": []}
    for vid, v in enumerate(VIDEOS, 1):
        g = truncate(_gt(v), FRAMES)
        gt["videos"] += [{**x, "id": vid} for x in g["videos"]]
        gt["annotations"] += [{**a, "video_id": vid, "id": len(gt["annotations"]) + i + 1}
                              for i, a in enumerate(g["annotations"])]
    expected_metrics = evaluate(gt, merged)
    metrics = json.loads((out / "METRICS.json").read_text())
    assert metrics == json.loads(json.dumps(expected_metrics))
    assert metrics["overall"]["gt_tracks"] == len(gt["annotations"]) > 0
    table = json.loads((out / "table.json").read_text())
    assert table["protocol"] == "per-category" and table["model"] == "detections + flow"
    for name, row in metrics["per_category"].items():
        hota = None if row["gt_tracks"] == row["pred_tracks"] == 0 else row["HOTA"]
        assert table["per_category_HOTA"][name] == hota
    assert table["overall"] == {k: metrics["overall"][k] for k in ("mAP", "DetA", "AssA", "MaskJ", "HOTA")}
    md = (out / "table.md").read_text().splitlines()
    assert md[0].startswith("| Model | person | car | truck |") and md[0].endswith("| Mask J | HOTA |")
    assert md[2].startswith("| detections + flow | ") and f"{metrics['overall']['HOTA']:.2f} |" in md[2]
    assert (out / "table.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # resumable: the same command replays nothing
    assert main(argv) == 0
    assert f"replays: 0 run, {n_runs} complete from before, 0 failed" in capsys.readouterr().out


def test_joint_protocol_and_a_bag_as_dataset(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "joint"
    assert main([str(BAGS / "raw_short.mcap"), "--protocol", "joint", "--out", str(out), "--serial",
                 "--no-progress"]) == 0
    assert "1 videos, 8 categories, protocol joint: 1 replays" in capsys.readouterr().out
    run = json.loads((out / "runs" / "raw_short.json").read_text())
    assert {t["label"] for t in run} >= {"car", "truck"}  # one run, every category in its query
    gt = _gt("raw_short")
    cat_ids = {c["name"]: c["id"] for c in gt["categories"]}
    expected = evaluate(gt, _rewrite(out / "runs" / "raw_short.json", 1, cat_ids))
    assert json.loads((out / "METRICS.json").read_text()) == json.loads(json.dumps(expected))


def test_bad_dataset_inputs_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    gt = _gt("raw_short")
    (tmp_path / "lonely.gt.json").write_text(json.dumps(gt))  # frames under raw_short/ are not here
    cases = [
        ([str(tmp_path / "lonely.gt.json")], "no frames for video 1 ('raw_short')"),
        ([str(tmp_path / "missing.json")], "no such GT JSON file or bag"),
        ([str(BAGS / "raw_short.gt.json"), "-p", "query:=car"], "drop -p query"),
    ]
    for args, pattern in cases:
        assert main([*args, "--out", str(tmp_path / "o"), "--serial"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("aerotrack-benchmark: error: ") and pattern in err[0], err


def _image_dataset(tmp_path: Path) -> tuple[Path, Path, list[np.ndarray]]:
    """aerotrack-build-dataset output: MOT boxes + PNG frames (raw_short's first 6 images)."""
    reader = open_bag(BAGS / "raw_short.mcap")
    frames = [image_to_rgb(m.msg) for m in reader.messages(["/camera/image_raw"])][:6]
    seq = tmp_path / "imgs" / "clip"
    seq.mkdir(parents=True)
    for i, f in enumerate(frames):
        cv2.imwrite(str(seq / f"{i:05d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    rows = "".join(f"{t + 1},1,{40 + 3 * t},60,40,24,1,3,1.0\n{t + 1},2,200,150,20,30,1,1,1.0\n" for t in range(6))
    (tmp_path / "clip.txt").write_text(rows)
    gt = tmp_path / "clip.gt.json"
    assert build_dataset([str(tmp_path / "clip.txt"), "--format", "mot", "--categories", "car,person",
                          "--category-map", "3=car,1=person", "--images", str(tmp_path / "imgs" / "{seq}" / "*.png"),
                          "-o", str(gt)]) == 0
    return gt, tmp_path / "imgs", frames


def test_image_folder_becomes_an_exact_bag(tmp_path: Path) -> None:
    _, imgs, frames = _image_dataset(tmp_path)
    files = sorted((imgs / "clip").glob("*.png"))
    topic = images_to_bag(files, tmp_path / "clip.mcap", "/camera/image_raw", fps=10.0, size=(320, 256))
    assert topic == "/camera/image_raw/compressed"
    msgs = list(open_bag(tmp_path / "clip.mcap").messages([topic]))
    assert len(msgs) == len(frames)
    for i, (m, f) in enumerate(zip(msgs, frames)):
        assert np.array_equal(image_to_rgb(m.msg), f)  # the PNG bytes went in unchanged
        assert m.log_time_ns - msgs[0].log_time_ns == i * 100_000_000
    with pytest.raises(ValueError, match="the GT video is 640x512"):
        images_to_bag(files, tmp_path / "x.mcap", "/camera/image_raw", size=(640, 512))


def test_image_folder_needs_a_model_recognizer(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    gt, imgs, _ = _image_dataset(tmp_path)
    assert main([str(gt), "--frames", str(imgs), "--out", str(tmp_path / "o"), "--serial"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "image folder" in err[0] and "-p recognizer.backend:=" in err[0]


def test_image_folder_with_a_model_recognizer(tmp_path: Path, capsys: pytest.CaptureFixture,
                                              tiny_checkpoint) -> None:
    pytest.importorskip("torch")
    pytest.importorskip("transformers")
    model = tiny_checkpoint("owl")
    gt, imgs, _ = _image_dataset(tmp_path)
    out = tmp_path / "o"
    assert main([str(gt), "--frames", str(imgs), "--out", str(out), "--serial", "--no-progress",
                 "-p", "recognizer.backend:=owlv2", "-p", f"recognizer.model:={model}",
                 "-p", "recognizer.box_threshold:=0.0",
                 "-p", "recognizer.local_files_only:=true", "-p", "keyframe_interval:=3"]) == 0
    assert "1 videos, 2 categories, protocol per-category: 2 replays" in capsys.readouterr().out
    assert not (out / "frames").exists()  # the temporary bag is gone
    for c in ("car", "person"):
        assert json.loads((out / "runs" / f"clip__{c}.done").read_text())["exit_code"] == 0
        tracks = json.loads((out / "runs" / f"clip__{c}.json").read_text())
        assert all(len(t["segmentations"]) == 6 and t["label"] == c for t in tracks)  # every image replayed
    metrics = json.loads((out / "METRICS.json").read_text())
    assert metrics["overall"]["gt_tracks"] == 2
    assert metrics["overall"]["pred_tracks"] > 0  # the frames reached the model: a random one finds boxes
    assert json.loads((out / "table.json").read_text())["model"] == "owlv2 + flow"
