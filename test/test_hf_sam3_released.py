"""The released code's SAM3 settings, through aerotrack-replay on a bag with the tiny SAM3 video checkpoint:
memory (2 mask memories, 4 object pointers, pruning to 2 frames), keep-alive 4, hot-start, box injection
up to max_detections with N capping SAM3's own objects, Native SAM3 prompted once, coverage track scores.

The runs are the user's command (``aerotrack-replay BAG -p ...``, in-process); spies on the back-end's
classes record what the model was run with."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

sys.path.insert(0, str(Path(__file__).parent))

from backend_cases import N_FRAMES, cli_args, write_bag
from transformers import Sam3TrackerVideoModel, Sam3VideoModel

from aerotrack_ros.backends.hf_sam3_video import Sam3VideoSegmenter, Sam3VideoSegmenterConfig
from aerotrack_ros.bag import open_bag
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.core.types import Detection

QUERY = "car, red truck"
BASE = {"query": QUERY, "keyframe_interval": 3, "recognizer.backend": "sam3", "recognizer.local_files_only": True,
        "segmenter.backend": "sam3_video", "segmenter.local_files_only": True, "lia.max_mask_area_ratio": 1.0}


@pytest.fixture(scope="module")
def model(tiny_checkpoint) -> Path:
    return tiny_checkpoint("sam3v")


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_bag(tmp_path_factory.mktemp("bag") / "in.mcap")


@pytest.fixture
def spy(monkeypatch: pytest.MonkeyPatch) -> dict[str, list]:
    """Record segmenters built, box objects injected, text prompts added and the tracker's memory reads."""
    seen: dict[str, list] = {"segs": [], "injected": [], "text": [], "memory": [], "pointers": [], "local": []}
    init, add, fwd = Sam3VideoSegmenter.__init__, Sam3VideoSegmenter._add_box_objects, Sam3VideoSegmenter._forward
    gather, pointers = Sam3TrackerVideoModel._gather_memory_frame_outputs, Sam3TrackerVideoModel._get_object_pointers

    def _init(self, config=None):
        init(self, config)
        seen["segs"].append(self)
        text = self.processor.add_text_prompt
        self.processor.add_text_prompt = lambda session, t: (seen["text"].append(list(t)), text(session, t))[1]

    def _add(self, frame_idx, prompts, size):
        seen["injected"].append(len(prompts))
        return add(self, frame_idx, prompts, size)

    def _fwd(self, *a, **k):
        out = fwd(self, *a, **k)
        seen["local"].append(sorted(out))
        return out

    def _gather(self, *a, **k):
        out = gather(self, *a, **k)
        seen["memory"].append(sorted(off for off, o in out if o is not None))
        return out

    def _pointers(self, *a, **k):
        out = pointers(self, *a, **k)
        seen["pointers"].append((len(out[0]), out[2]))
        return out

    monkeypatch.setattr(Sam3VideoSegmenter, "__init__", _init)
    monkeypatch.setattr(Sam3VideoSegmenter, "_add_box_objects", _add)
    monkeypatch.setattr(Sam3VideoSegmenter, "_forward", _fwd)
    monkeypatch.setattr(Sam3TrackerVideoModel, "_gather_memory_frame_outputs", _gather)
    monkeypatch.setattr(Sam3TrackerVideoModel, "_get_object_pointers", _pointers)
    return seen


def replay(bag: Path, out_dir: Path, params: dict, frames: int = N_FRAMES) -> tuple[int, list, list[dict]]:
    """``aerotrack-replay BAG --max-frames FRAMES -p ...``: (exit code, instance messages, [last diagnostics,
    *YouTube-VIS tracks])."""
    out, ytvis = out_dir / "out.mcap", out_dir / "r.json"
    code = replay_main([str(bag), "--output", str(out), "--ytvis", str(ytvis), "--no-progress",
                        "--max-frames", str(frames), *cli_args(params)])
    if code != 0:
        return code, [], []
    with open_bag(out) as r:
        inst = [m.msg for m in r.messages(["/aerotrack/instances"])]
        diags = [{kv.key: kv.value for kv in m.msg.status[0].values} for m in r.messages(["/diagnostics"])]
    assert len(inst) == frames and diags[-1]["segmenter_errors"] == "0"
    return code, inst, [diags[-1], *json.loads(ytvis.read_text())]


def test_released_memory_keep_alive_and_hotstart_reach_the_model(model, bag, tmp_path, spy) -> None:
    # SAM3's own detections only (the Recognizer's boxes not injected)
    params = {**BASE, "recognizer.model": str(model), "segmenter.model": str(model), "segmenter.box_prompts": False,
              "segmenter.new_det_threshold": 0.2, "segmenter.detection_threshold": 0.2, "segmenter.max_objects": 2}
    code, _, _ = replay(bag, tmp_path, params, frames=5)
    assert code == 0
    seg = spy["segs"][0]
    assert seg.settings == {"num_maskmem": 2, "max_obj_ptrs_in_encoder": 4, "memory_rows": 2,
                            "max_trk_keep_alive": 4, "hotstart_delay": 15, "hotstart_unmatch_thresh": 8,
                            "hotstart_dup_thresh": 8}
    assert seg.memory_window == 2
    # the tracker read the prompted frame (offset 0) and at most the previous frame (num_maskmem 2) ...
    assert spy["memory"] and all(set(m) <= {0, 1} for m in spy["memory"]) and [0, 1] in spy["memory"]
    # ... and at most 1 + 3 object pointers (max_obj_ptrs_in_encoder 4, pruned to the 2-frame window)
    assert spy["pointers"] and all(n <= 4 and cap <= 4 for n, cap in spy["pointers"])
    # the memories' temporal encoding: the checkpoint's rows 0 and 1 (the released indexing with 2 memories)
    full = Sam3VideoModel.from_pretrained(model).tracker_model.memory_temporal_positional_encoding
    assert torch.equal(seg.model.tracker_model.memory_temporal_positional_encoding, full[:2])

    spy["segs"].clear()
    code, _, _ = replay(bag, tmp_path, {**params, "segmenter.num_maskmem": 3, "segmenter.max_obj_ptrs_in_encoder": 6,
                                        "segmenter.max_trk_keep_alive": 30, "segmenter.hotstart_delay": 0}, frames=1)
    assert code == 0
    s = spy["segs"][0].settings
    assert (s["num_maskmem"], s["max_obj_ptrs_in_encoder"], s["memory_rows"], s["max_trk_keep_alive"],
            s["hotstart_delay"]) == (3, 6, 3, 30, 0)


def test_sam3_tracker_segmenter_runs_the_released_memory(model, bag, tmp_path, spy, monkeypatch) -> None:
    from aerotrack_ros.backends.hf_sam2 import Sam3TrackerSegmenter

    built = []
    init = Sam3TrackerSegmenter.__init__
    monkeypatch.setattr(Sam3TrackerSegmenter, "__init__", lambda self, c=None: (init(self, c), built.append(self))[0])
    code, _, _ = replay(bag, tmp_path, {**BASE, "recognizer.model": str(model), "recognizer.score_threshold": 0.0,
                                        "recognizer.budget": 2, "segmenter.backend": "sam3",
                                        "segmenter.model": str(model)}, frames=4)
    assert code == 0
    trk = built[0].model
    assert (trk.num_maskmem, trk.config.max_object_pointers_in_encoder, built[0].memory_window) == (2, 4, 2)
    assert trk.memory_temporal_positional_encoding.shape[0] == 2
    assert spy["memory"] and all(set(m) <= {0, 1} for m in spy["memory"]) and [0, 1] in spy["memory"]


def test_num_maskmem_above_the_checkpoint_is_one_line(model, bag, tmp_path, capsys) -> None:
    code = replay_main([str(bag), "--output", str(tmp_path / "o.mcap"), "--no-progress",
                        *cli_args({**BASE, "recognizer.model": str(model), "segmenter.model": str(model),
                                   "segmenter.box_prompts": False,
                                   "segmenter.num_maskmem": 8})])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and any("segmenter.num_maskmem=8: the checkpoint has 7 mask memories" in line for line in err)
    assert "Traceback" not in "\n".join(err)


def test_boxes_up_to_max_detections_are_injected_and_n_caps_sam3s_own(model, bag, tmp_path, spy) -> None:
    params = {**BASE, "recognizer.model": str(model), "recognizer.score_threshold": 0.0,
              "recognizer.nms_iou": 1.0, "recognizer.max_detections": 3, "recognizer.budget": 1,
              "segmenter.model": str(model), "segmenter.new_det_threshold": 0.2, "segmenter.detection_threshold": 0.2,
              "keyframe_interval": 4}
    code, _, _ = replay(bag, tmp_path, {**params, "segmenter.max_objects": 1}, frames=5)
    assert code == 0 and spy["injected"] == [3, 3]  # every keyframe: max_detections boxes, not N = 1
    # 3 live >= N = 1: SAM3 added none of its own (its local ids would be above the 3 prompts)
    assert len(spy["local"]) == 5 + 1  # the boundary frame twice: the old segment's, the new one's
    assert all(set(lo) <= {1, 2, 3} for lo in spy["local"])
    spy["injected"].clear(), spy["local"].clear()
    code, _, _ = replay(bag, tmp_path, {**params, "segmenter.max_objects": 5}, frames=2)
    assert code == 0 and spy["injected"] == [3]
    # N = 5: SAM3 adds its own while fewer than 5 are live, the injected ones counted: at most 2
    assert max(len(lo) for lo in spy["local"]) <= 5 and any(set(lo) - {1, 2, 3} for lo in spy["local"])
    spy["injected"].clear()
    code, _, _ = replay(bag, tmp_path, {**params, "segmenter.box_prompt_limit": "budget",
                                        "segmenter.new_det_threshold": 1.0}, frames=1)
    assert code == 0 and spy["injected"] == [1]  # the former rule: the first N


def test_native_sam3_is_prompted_once_with_its_own_ids_and_coverage_scores(model, bag, tmp_path, spy) -> None:
    params = {**BASE, "recognizer.model": str(model), "segmenter.model": str(model), "segmenter.reset_per_segment": False,
              "segmenter.box_prompts": False, "segmenter.new_det_threshold": 0.2,
              "segmenter.detection_threshold": 0.2, "segmenter.max_objects": 3, "lia.enabled": False}
    code, inst, (diag, *tracks) = replay(bag, tmp_path, params)
    assert code == 0
    assert spy["text"] == [["car", "red truck"]]  # one text prompt for the stream (7 frames, Δ 3)
    assert diag["segments"] == "1" and diag["keyframes"] == "3"  # one segment: no re-detection
    local = {lo for frame in spy["local"] for lo in frame}
    assert len(spy["local"]) == N_FRAMES and local and min(local) > 0
    # SAM3's own ids for the stream: one global track per SAM3 object (w/o LIA: a fresh id per local id)
    assert len({x.global_id for m in inst for x in m.instances}) == len(local) == len(tracks)
    assert tracks and all(t["score"] == round(sum(s is not None for s in t["segmentations"]) / N_FRAMES, 6)
                          for t in tracks)  # coverage alone (no Recognizer confidence), as released

    spy["text"].clear()
    code, _, (diag, *_) = replay(bag, tmp_path, {**params, "segmenter.prompt_once": False}, frames=4)
    assert code == 0 and diag["segments"] == "2" and len(spy["text"]) == 2  # the former: prompted per keyframe


def test_hotstart_removes_an_object_sam3_never_confirms(model) -> None:
    """With SAM3's detector off (threshold 1), an injected box is unmatched on every frame: the released
    hot-start (15 frames, 8 unmatched) removes it on its 8th frame; with hotstart_delay 0 it stays."""
    rng = np.random.default_rng(0)
    clip = [(rng.random((96, 160, 3)) * 255).astype(np.uint8) for _ in range(9)]
    prompts = [Detection((10, 10, 50, 50), "car", 0.9)]
    kept = []
    for delay in (15, 0):
        seg = Sam3VideoSegmenter(Sam3VideoSegmenterConfig(model=str(model), local_files_only=True,
                                                          new_det_threshold=1.0, detection_threshold=1.0,
                                                          hotstart_delay=delay))
        kept.append([sorted(seg.start(clip[0], prompts))] + [sorted(seg.track(img)) for img in clip[1:]])
    assert kept[0] == [[1]] * 7 + [[]] * 2 and kept[1] == [[1]] * 9


def test_track_score_is_coverage_alone_without_a_recognizer_confidence() -> None:
    """The released ytvis_utils rule: mean of the Recognizer confidences x sqrt(coverage); a track with no
    such confidence (SAM3's own objects, ``scored=False``) scores its coverage, valid / video frames."""
    from aerotrack_ros.core.types import CropMask, FrameResult, Instance
    from aerotrack_ros.results import YtvisResults

    res = YtvisResults(["car"])
    m = CropMask.from_crop(np.ones((4, 4), bool), 2, 3, (40, 60))
    for i in range(10):
        insts = [Instance(1, 1, "car", 0.8, m, m.box)] if i < 4 else []  # Recognizer box: scored
        if i < 5:
            insts.append(Instance(2, 2, "car", 0.9, m, m.box, scored=False))  # SAM3's own object
        if 2 <= i < 6:  # a track made of both: only the scored frames' confidences count
            insts.append(Instance(3, 3 if i < 4 else 4, "car", 0.6 if i < 4 else 0.99, m, m.box, scored=i < 4))
        res.add(i, FrameResult(i, i, "cam", (40, 60), False, 0, insts))
    scores = {e["track_id"]: e["score"] for e in res.entries()}
    assert scores == {1: round(0.8 * (4 / 10) ** 0.5, 6), 2: 0.5, 3: round(0.6 * (4 / 10) ** 0.5, 6)}
