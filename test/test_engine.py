"""Engine schedule, reset, query changes, late Recognizer results, post-processing order, bad input.

The Recognizer/Segmenter here are test doubles (labelled as such): they record calls so the
schedule can be checked; the real embedded pair is tested in test_embedded_pair.py.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from aerotrack_ros.core.engine import AeroTrackEngine, EngineConfig
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.core.recognizer import RecognizerConfig, parse_query, postprocess
from aerotrack_ros.core.recognizer_calls import ThreadedCalls
from aerotrack_ros.core.types import Detection

H, W = 120, 160


class ScriptedRecognizer:
    """Test double: returns fixed boxes for every call and records (stamp, phrases)."""

    def __init__(self, dets: list[Detection], delay_s: float = 0.0, gate: threading.Event | None = None):
        self.dets, self.delay_s, self.gate = dets, delay_s, gate
        self.calls: list[tuple[int, list[str]]] = []

    def detect(self, image, phrases, stamp):
        self.calls.append((stamp, list(phrases)))
        if self.gate is not None:
            assert self.gate.wait(60), "the test never opened the gate"
        time.sleep(self.delay_s)
        return [d for d in self.dets if d.label in phrases]


class BoxSegmenter:
    """Test double: mask = the prompt box, moving 1 px/frame to the right; records its calls."""

    def __init__(self):
        self.calls: list[str] = []
        self.held = 0
        self.max_held = 0
        self.boxes: dict[int, list[float]] = {}
        self.start_images: list[int] = []

    def _masks(self):
        out = {}
        for lo, (x1, y1, x2, y2) in self.boxes.items():
            m = np.zeros((H, W), bool)
            m[int(y1) : int(y2), int(x1) : int(x2)] = True
            out[lo] = m
        return out

    def start(self, image, prompts):
        self.calls.append("start")
        self.start_images.append(int(image[0, 0, 0]))
        self.boxes = {j + 1: list(p.box) for j, p in enumerate(prompts)}
        self.held = 1
        self.max_held = max(self.max_held, self.held)
        return self._masks()

    def track(self, image):
        self.calls.append("track")
        for b in self.boxes.values():
            b[0] += 1
            b[2] += 1
        self.held += 1
        self.max_held = max(self.max_held, self.held)
        return self._masks()

    def reset(self):
        self.calls.append("reset")
        self.boxes, self.held = {}, 0

    @property
    def state_frames(self):
        return self.held


def frame(i: int) -> np.ndarray:
    img = np.zeros((H, W, 3), np.uint8)
    img[0, 0, 0] = i % 256  # lets the double tell which image it was started on
    return img


DETS = [Detection((10, 10, 30, 30), "car", 0.9), Detection((60, 40, 80, 70), "person", 0.8)]


def test_schedule_reset_and_ids_across_segments() -> None:
    rec, seg = ScriptedRecognizer(DETS), BoxSegmenter()
    eng = AeroTrackEngine(rec, seg, EngineConfig(query="car, person", keyframe_interval=5))
    results = [eng.push(frame(i), stamp=1000 + i, frame_id="cam") for i in range(23)]
    assert [r.keyframe for r in results] == [i % 5 == 0 for i in range(23)]
    assert [c[0] for c in rec.calls] == [1000, 1005, 1010, 1015, 1020]
    assert seg.calls.count("start") == 5 and seg.calls.count("reset") == 5
    assert seg.max_held == 6  # one segment of state: k … k + Δ inclusive, as released
    assert [r.segment_index for r in results] == [i // 5 for i in range(23)]
    # boxes drift 1 px/frame and jump back at each keyframe (4 px); LIA keeps both ids
    ids = {tuple(sorted((inst.label, inst.global_id) for inst in r.instances)) for r in results}
    assert ids == {(("car", 1), ("person", 2))}
    assert all(r.stamp == 1000 + r.frame_index and r.frame_id == "cam" for r in results)
    assert results[0].instances[0].state.value == "new" and results[1].instances[0].state.value == "active"


def test_ablation_issues_new_ids_every_segment() -> None:
    eng = AeroTrackEngine(ScriptedRecognizer(DETS), BoxSegmenter(),
                          EngineConfig(query="car, person", keyframe_interval=5), lia_config=LIAConfig(enabled=False))
    gids = {inst.global_id for i in range(15) for inst in eng.push(frame(i)).instances}
    assert len(gids) == 6  # 2 objects × 3 segments


def test_query_change_takes_effect_at_next_keyframe() -> None:
    rec = ScriptedRecognizer(DETS)
    eng = AeroTrackEngine(rec, BoxSegmenter(), EngineConfig(query="car", keyframe_interval=4))
    labels = []
    for i in range(10):
        if i == 2:
            assert eng.set_query("person") == ["person"]
        labels.append(sorted(x.label for x in eng.push(frame(i)).instances))
    assert labels[:4] == [["car"]] * 4 and labels[4:] == [["person"]] * 6
    assert [c[1] for c in rec.calls] == [["car"], ["person"], ["person"]]


def test_no_query_means_empty_segments_and_tracks_age() -> None:
    seg = BoxSegmenter()
    eng = AeroTrackEngine(ScriptedRecognizer(DETS), seg, EngineConfig(query="car", keyframe_interval=3),
                          lia_config=LIAConfig(t_lost=1))
    for i in range(3):
        eng.push(frame(i))
    eng.set_query("bus")  # nothing matches: segments with no detections still end
    out = [eng.push(frame(i)) for i in range(3, 12)]
    # keyframe 3: the old segment ran on it and the empty new one writes nothing, so its output stands (as released)
    assert [x.label for x in out[0].instances] == ["car"] and all(not r.instances for r in out[1:])
    assert out[0].lost_tracks == 0 and out[3].lost_tracks == 1  # lost after one empty segment
    assert out[6].lost_tracks == 0 and eng.lia.active_ids == []  # expired after T_lost = 1


def test_late_result_catch_up_policy() -> None:
    gate = threading.Event()
    rec, seg = ScriptedRecognizer(DETS, gate=gate), BoxSegmenter()
    eng = AeroTrackEngine(rec, seg, EngineConfig(query="car", keyframe_interval=10), calls=ThreadedCalls(rec))
    out = [eng.push(frame(i)) for i in range(3)]
    assert eng.calls.busy and not gate.is_set()  # push returned while the recognizer was still blocked
    assert all(not r.instances for r in out)  # no segment yet
    gate.set()
    assert eng.calls.wait(5)  # the worker finishes
    r3 = eng.push(frame(3))
    # the segment started on the keyframe image (frame 0), caught up over frames 1-2, output at 3
    assert seg.start_images == [0]
    assert eng.stats.late_results == 1 and eng.stats.catchup_frames == 2
    (inst,) = r3.instances
    assert inst.box == (13.0, 10.0, 33.0, 30.0)  # 3 propagation steps since the keyframe
    eng.finish()


def test_too_late_results_are_discarded_and_busy_keyframes_skipped() -> None:
    gate = threading.Event()
    rec = ScriptedRecognizer(DETS, gate=gate)
    eng = AeroTrackEngine(rec, BoxSegmenter(), EngineConfig(query="car", keyframe_interval=4, max_latency_frames=2),
                          calls=ThreadedCalls(rec))
    for i in range(6):  # keyframe 4 finds the worker busy with keyframe 0
        eng.push(frame(i))
    assert eng.stats.late_results_discarded == 1 and eng.stats.keyframes_skipped_busy == 1
    gate.set()
    assert eng.calls.wait(5)
    assert not eng.push(frame(6)).instances  # the stale result of keyframe 0 is not applied
    assert eng.stats.segments == 0
    eng.push(frame(7))
    gate.clear()  # keyframe 8's job waits for the gate: its result cannot land within push(8) (it did, 1 in 6)
    eng.push(frame(8))  # keyframe 8 is served normally, its result lands at frame 9
    gate.set()
    assert eng.calls.wait(5)
    out = eng.push(frame(9))
    assert eng.stats.segments == 1 and out.instances and eng.stats.late_results == 1
    eng.finish()


def test_recognizer_error_keeps_the_stream() -> None:
    class Failing:
        def detect(self, image, phrases, stamp):
            raise RuntimeError("model exploded")

    eng = AeroTrackEngine(Failing(), BoxSegmenter(), EngineConfig(query="car", keyframe_interval=2))
    out = [eng.push(frame(i)) for i in range(5)]
    assert len(out) == 5 and eng.stats.recognizer_errors == 3 and "exploded" in eng.stats.last_error


def test_bad_frames_raise_and_do_not_break_the_stream() -> None:
    eng = AeroTrackEngine(ScriptedRecognizer(DETS), BoxSegmenter(), EngineConfig(query="car", keyframe_interval=5))
    eng.push(frame(0))
    with pytest.raises(ValueError, match="dtype"):
        eng.push(np.zeros((H, W, 3), np.float32))
    with pytest.raises(ValueError, match="shape"):
        eng.push(np.zeros((H, W), np.uint8))
    with pytest.raises(ValueError, match="size changed"):
        eng.push(np.zeros((H + 1, W, 3), np.uint8))
    r = eng.push(frame(1))
    assert r.frame_index == 1 and len(r.instances) == 1


@pytest.mark.parametrize(("kwargs", "word"), [
    ({"keyframe_interval": 0}, "keyframe_interval"), ({"query": " , ,x" * 400}, "query"),
])
def test_engine_config_validation(kwargs, word) -> None:
    with pytest.raises(ValueError, match=word):
        EngineConfig(**kwargs)


def test_parse_query() -> None:
    assert parse_query(" car,  red   truck ,Car, person ") == ["car", "red truck", "person"]
    for bad in ["", " , ,", "x" * 2000]:
        with pytest.raises(ValueError, match="query"):
            parse_query(bad)


def test_postprocess_order_filter_nms_max_budget() -> None:
    cands = [
        Detection((0, 0, 10, 10), "car", 0.95),
        Detection((1, 0, 11, 10), "car", 0.90),  # IoU 0.82 with the first → suppressed
        Detection((50, 50, 60, 60), "car", 0.20),  # below the threshold
        Detection((20, 20, 30, 30), "car", 0.70),
        Detection((40, 0, 50, 10), "car", 0.60),
        Detection((70, 0, 80, 10), "car", 0.50),
        Detection((float("nan"), 0, 5, 5), "car", 0.99),  # invalid → dropped and counted
        Detection((-20, -20, -5, -5), "car", 0.99),  # outside the image → dropped
        Detection((150, 110, 170, 130), "car", 0.40),  # partly outside → clipped
    ]
    cfg = RecognizerConfig(score_threshold=0.3, nms_iou=0.5, max_detections=4, budget=10)
    kept, rejected = postprocess(cands, cfg, (H, W))
    assert rejected == 2
    assert [d.score for d in kept] == [0.95, 0.70, 0.60, 0.50]  # NMS before max_detections
    kept, _ = postprocess(cands, RecognizerConfig(score_threshold=0.3, nms_iou=0.5, max_detections=10, budget=2), (H, W))
    assert [d.score for d in kept] == [0.95, 0.70]
    kept, _ = postprocess(cands, RecognizerConfig(score_threshold=0.3, nms_iou=0.5, max_detections=10, budget=10), (H, W))
    assert kept[-1].box == (150.0, 110.0, 160.0, 120.0)
    for name in ("budget", "max_detections"):  # 0 would be an empty result that looks like success: refused
        with pytest.raises(ValueError, match=rf"{name} must be an integer in \[1,"):
            RecognizerConfig(**{name: 0})
    # a score equal to the threshold is dropped: strictly above, as the released Grounding DINO / YOLO-World
    at = [Detection((0, 0, 10, 10), "car", 0.3), Detection((20, 0, 30, 10), "car", 0.30001)]
    assert [d.score for d in postprocess(at, RecognizerConfig(score_threshold=0.3), (H, W))[0]] == [0.30001]


@pytest.mark.parametrize(("kwargs", "word"), [
    ({"score_threshold": 1.2}, "score_threshold"), ({"nms_iou": -0.1}, "nms_iou"),
    ({"budget": -1}, "budget"), ({"max_detections": 2.5}, "max_detections"),
])
def test_recognizer_config_validation(kwargs, word) -> None:
    with pytest.raises(ValueError, match=word):
        RecognizerConfig(**kwargs)


@pytest.mark.parametrize(("box", "word"), [
    ((float("nan"), 0, 5, 5), "non-finite"), ((0, 0, float("inf"), 5), "non-finite"),
    ((5, 5, 2, 9), "inverted"), ((3, 3, 3, 9), "zero area"), ((500, 500, 510, 510), "outside"),
    ((1, 2, 3), "4 values"),
])
def test_check_box_names_the_offending_value(box, word) -> None:
    from aerotrack_ros.core.types import check_box

    with pytest.raises(ValueError, match=word):
        check_box(box, (H, W))
    assert check_box((1, 2, 3, 4), (H, W)) == (1.0, 2.0, 3.0, 4.0)


def test_reconfigure_swaps_thresholds_and_refuses_structural_changes() -> None:
    eng = AeroTrackEngine(ScriptedRecognizer(DETS), BoxSegmenter(), EngineConfig(query="car", keyframe_interval=5))
    eng.push(frame(0))
    # a 20x20 box on a 120x160 image is 2 % of it: a 1 % area cap makes it invalid from now on
    eng.reconfigure(lia_config=LIAConfig(max_mask_area_ratio=0.01))
    assert eng.push(frame(1)).instances == []
    eng.reconfigure(lia_config=LIAConfig(), recognizer_config=RecognizerConfig(score_threshold=1.0))
    assert len(eng.push(frame(2)).instances) == 1  # the threshold applies from the next keyframe
    eng.push(frame(3))
    eng.push(frame(4))
    assert len(eng.push(frame(5)).instances) == 1  # boundary: the empty new segment leaves the old one's output
    assert eng.push(frame(6)).instances == []
    with pytest.raises(ValueError, match="lia.enabled"):
        eng.reconfigure(lia_config=LIAConfig(enabled=False))


def test_bad_stamp_leaves_state_untouched() -> None:
    eng = AeroTrackEngine(ScriptedRecognizer(DETS), BoxSegmenter(), EngineConfig(query="car", keyframe_interval=5))
    for bad in (None, -1, 1.5, "7", True):
        with pytest.raises(ValueError, match="stamp"):
            eng.push(frame(0), bad)
    assert eng.stats.frames == 0
    r = eng.push(frame(0), 0)
    assert r.frame_index == 0 and r.keyframe and len(r.instances) == 1


def test_failed_keyframe_ends_the_segment_and_ages_tracks_as_released() -> None:
    """A Recognizer error on a keyframe: the live segment ends on it (tracks age), no instances after it
    until the next keyframe that succeeds (the released code skips the segment)."""

    class FailsOnce(ScriptedRecognizer):
        def detect(self, image, phrases, stamp):
            if len(self.calls) == 1:
                self.calls.append((stamp, list(phrases)))
                raise RuntimeError("model exploded")
            return super().detect(image, phrases, stamp)

    eng = AeroTrackEngine(FailsOnce(DETS), BoxSegmenter(), EngineConfig(query="car", keyframe_interval=3))
    out = [eng.push(frame(i)) for i in range(9)]
    # keyframe 3: the old segment ran on it (as released, the skipped segment writes nothing there)
    assert [len(r.instances) for r in out] == [1, 1, 1, 1, 0, 0, 1, 1, 1]
    assert out[3].lost_tracks == 0 and out[5].lost_tracks == 0  # aged at the segment boundary: active → lost
    assert eng.stats.recognizer_errors == 1 and eng.stats.segments == 3
    assert out[3].segment_index == 1 and out[6].segment_index == 2
    assert out[6].instances[0].global_id == out[0].instances[0].global_id  # re-found after one missed segment
    assert eng.stats.recognizer_failed_in_a_row == 0


def test_recognizer_timeout_abandons_the_keyframe_inline_and_threaded() -> None:
    for threaded in (False, True):
        gate = threading.Event()
        rec = ScriptedRecognizer(DETS, gate=gate)
        eng = AeroTrackEngine(rec, BoxSegmenter(), EngineConfig(query="car", keyframe_interval=3,
                                                                recognizer_timeout_s=0.2),
                              calls=ThreadedCalls(rec, 0.2) if threaded else None)
        out = [eng.push(frame(0))]  # inline: this push waits the 0.2 s, then abandons the keyframe
        if threaded:  # the worker is polled at every frame: one frame after the deadline sees the timeout
            time.sleep(0.3)
            out.append(eng.push(frame(1)))
        assert eng.stats.recognizer_timeouts == 1, threaded
        assert eng.stats.recognizer_errors == 1 and "timeout_s" in eng.stats.last_error
        assert eng.calls.hung and eng.calls.busy  # the abandoned call is never run twice at once
        n = len(out)
        for i in range(n, n + 6):
            out.append(eng.push(frame(i)))
        assert eng.stats.keyframes_skipped_busy >= 1 and all(not r.instances for r in out)
        gate.set()
        assert wait_for(lambda: not eng.calls.hung)  # noqa: B023
        k = len(out)
        while not out[-1].instances:  # the next keyframe is served again
            out.append(eng.push(frame(len(out))))
            if threaded and eng.calls.busy:
                assert eng.calls.wait(30)  # let the worker run: no race with a tight push loop
            assert len(out) < k + 10
        eng.finish()


def wait_for(pred, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_reset_stream_clears_the_bank_and_never_reuses_ids() -> None:
    eng = AeroTrackEngine(ScriptedRecognizer(DETS), BoxSegmenter(), EngineConfig(query="car", keyframe_interval=3))
    a = [eng.push(frame(i), 10 + i) for i in range(4)]
    eng.reset_stream()
    b = [eng.push(frame(i), i) for i in range(4)]
    assert b[0].frame_index == 0 and b[0].keyframe and eng.stats.streams == 2
    assert b[0].instances[0].global_id > a[-1].instances[0].global_id
    assert b[0].segment_index > a[-1].segment_index


def test_segmenter_failing_mid_segment_ends_the_segment_and_the_stream_goes_on() -> None:
    class FailsOnFrame(BoxSegmenter):
        def __init__(self, fail_at: int) -> None:
            super().__init__()
            self.n, self.fail_at = 0, fail_at

        def track(self, image):
            self.n += 1
            if self.n == self.fail_at:
                raise RuntimeError("out of memory")
            return super().track(image)

    seg = FailsOnFrame(fail_at=2)
    eng = AeroTrackEngine(ScriptedRecognizer(DETS), seg, EngineConfig(query="car", keyframe_interval=5))
    out = [eng.push(frame(i)) for i in range(10)]
    assert [len(r.instances) for r in out] == [1, 1, 0, 0, 0, 1, 1, 1, 1, 1]
    assert eng.stats.segmenter_errors == 1 and "out of memory" in eng.stats.last_error
    assert out[5].instances[0].global_id == out[0].instances[0].global_id  # the next segment re-finds it
    assert seg.calls[seg.calls.index("track") + 2] == "reset"  # the failed segment's state was freed
