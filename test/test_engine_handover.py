"""The engine's segment boundary against a transcription of the released segment loop, on random streams.

The released ``run_tracking`` (SAM2 and SAM3 variants alike) propagates each segment with
``propagate_in_video(start_frame_idx=k, max_frame_num_to_track=next_k - k)``, which covers k … next_k
*inclusive*: the old segment's boxes on the next keyframe go to Observe and ``end_segment``, the new
segment's keyframe boxes are then associated on that same frame, and the new segment's output of the
frame replaces the old one (a skipped segment, no detections, writes nothing). ``released_loop`` below
restates that loop and the released lifecycle bank rule by rule (ids from 0 there, from 1 here); the
engine must publish the same ids and boxes on every frame. With a late Recognizer result landing at j,
the same loop with segment s published from j_s and ending on j_{s+1} is the engine's contract.

Test doubles (labelled as such): a recognizer that reads the frame index from the image, a segmenter
whose output is a pure function of (its start frame, frame, local id), and Recognizer calls whose results land
a scripted number of frames late.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from aerotrack_ros.core.engine import AeroTrackEngine, EngineConfig
from aerotrack_ros.core.lia import LIAConfig
from aerotrack_ros.core.recognizer import RecognizerConfig, postprocess
from aerotrack_ros.core.recognizer_calls import RecognizerResult, run_job
from aerotrack_ros.core.types import Detection

H, W = 96, 128


def image(t: int) -> np.ndarray:
    img = np.zeros((H, W, 3), np.uint8)
    img[0, 0, 0], img[0, 0, 1] = t % 256, t // 256
    return img


def index_of(img: np.ndarray) -> int:
    return int(img[0, 0, 0]) + 256 * int(img[0, 0, 1])


class World:
    """Random stream: objects moving with noise, entering and leaving; per-frame integer boxes."""

    def __init__(self, seed: int, frames: int, n: int = 20) -> None:
        rng = random.Random(seed)
        self.rng_seed, self.frames = seed, frames
        self.boxes: list[dict[int, tuple[int, int, int, int]]] = [{} for _ in range(frames)]
        for o in range(n):
            x, y, s = rng.uniform(5, W - 20), rng.uniform(5, H - 20), rng.uniform(5, 14)
            vx, vy = rng.uniform(-1.5, 1.5), rng.uniform(-1.0, 1.0)
            a = rng.randrange(0, frames // 2)
            b = rng.randrange(a + 5, frames + 1)
            for t in range(a, b):
                x, y = x + vx + rng.gauss(0, 0.7), y + vy + rng.gauss(0, 0.7)
                x1, y1 = round(x), round(y)
                x2, y2 = x1 + int(s), y1 + int(0.8 * s)
                if 0 <= x1 and 0 <= y1 and x2 <= W and y2 <= H:
                    self.boxes[t][o] = (x1, y1, x2, y2)

    def u(self, *key: int) -> float:  # a deterministic uniform draw per key
        return random.Random(hash((self.rng_seed,) + key)).random()


class Recognizer:
    """Test double: the world's boxes of the keyframe (read from the image), some missed, scored."""

    def __init__(self, world: World, miss: float, empty: float = 0.0) -> None:
        self.world, self.miss, self.empty = world, miss, empty

    def detect(self, img, phrases, stamp):
        t = index_of(img)
        if t > 0 and self.world.u(8, t) < self.empty:
            return []  # a keyframe with no detections: the released loop skips the segment
        return [Detection(tuple(map(float, b)), "car", 0.5 + 0.4 * self.world.u(1, t, o))
                for o, b in sorted(self.world.boxes[t].items()) if self.world.u(2, t, o) >= self.miss]


def seg_masks(world: World, k: int, t: int, objs: list[int | None]) -> dict[int, np.ndarray]:
    """The scripted segmenter's output on frame t of the segment started at k: local id j + 1 follows
    objs[j] with a per-segment offset, drops out for a frame now and then, is lost for good after a
    random age, and sometimes balloons to a mask over the area cap (ValidBBox rejects it)."""
    out = {}
    for j, o in enumerate(objs):
        lo = j + 1
        if o is None or o not in world.boxes[t] or t - k > 3 + int(40 * world.u(3, k, lo)):
            continue
        if t > k and world.u(4, k, t, lo) < 0.08:
            continue
        m = np.zeros((H, W), bool)
        if t > k and world.u(5, k, t, lo) < 0.02:
            m[:, : int(0.8 * W)] = True
        else:
            x1, y1, x2, y2 = world.boxes[t][o]
            dx, dy = int(3 * world.u(6, k, lo)) - 1, int(3 * world.u(7, k, lo)) - 1
            m[max(0, y1 + dy):y2 + dy, max(0, x1 + dx):x2 + dx] = True
            if not m.any():
                continue
        out[lo] = m
    return out


def prompted_objects(world: World, k: int, prompts: list[Detection]) -> list[int | None]:
    by_box = {tuple(map(float, b)): o for o, b in world.boxes[k].items()}
    return [by_box.get(tuple(p.box)) for p in prompts]


class Segmenter:
    """Test double: start/track return ``seg_masks`` of the segment's start frame and the image's frame."""

    def __init__(self, world: World) -> None:
        self.world, self.k, self.objs = world, -1, []

    def start(self, img, prompts):
        self.k = index_of(img)
        self.objs = prompted_objects(self.world, self.k, prompts)
        return seg_masks(self.world, self.k, self.k, self.objs)

    def track(self, img):
        return seg_masks(self.world, self.k, index_of(img), self.objs)

    def reset(self):
        self.k, self.objs = -1, []


class LateCalls:
    """Test double for the Recognizer calls: the result of keyframe k lands ``delay(k)`` frames late (0 = inline)."""

    def __init__(self, recognizer, delay) -> None:
        self.recognizer, self.delay, self.job, self.polls, self.busy = recognizer, delay, None, 0, False

    def submit(self, job) -> None:
        self.job, self.polls, self.busy = job, 0, True

    def poll(self) -> RecognizerResult | None:
        if self.job is None:
            return None
        self.polls += 1
        if self.polls <= self.delay(index_of(self.job.image)):
            return None
        job, self.job, self.busy = self.job, None, False
        return run_job(self.recognizer, job)

    def close(self) -> None:
        pass


# -- the released loop, restated -------------------------------------------------------------------------
def released_bbox(m: np.ndarray, cap: float):
    area = int(m.sum())
    if area <= 0 or area > cap:
        return None
    ys, xs = np.where(m)
    b = [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]
    return None if (b[2] - b[0]) * (b[3] - b[1]) > cap else b


class ReleasedLIA:
    """The released lifecycle bank and its local → global glue, rule by rule (ids from 0)."""

    def __init__(self, c: LIAConfig, cap: float) -> None:
        self.c, self.cap = c, cap
        self.active: dict[int, list] = {}  # gid -> [box, last_segment, missed]
        self.lost: dict[int, list] = {}
        self.remap: dict[tuple[int, int], int] = {}
        self.next = 0

    def score(self, b, st, lost: bool):
        r = st[0]
        ab, ar = (b[2] - b[0]) * (b[3] - b[1]), (r[2] - r[0]) * (r[3] - r[1])
        if not self.c.rho_min <= ab / ar <= self.c.rho_max:
            return None
        d = math.hypot((b[0] + b[2]) * 0.5 - (r[0] + r[2]) * 0.5, (b[1] + b[3]) * 0.5 - (r[1] + r[3]) * 0.5)
        gate = max(1.0, self.c.gamma * math.sqrt(max(ab, ar)))
        if d > gate:
            return None
        iw = max(0.0, min(b[2], r[2]) - max(b[0], r[0]))
        ih = max(0.0, min(b[3], r[3]) - max(b[1], r[1]))
        inter = iw * ih
        iou = inter / (ab + ar - inter) if inter > 0 else 0.0
        s = 0.45 * iou + 0.30 * max(0.0, 1.0 - d / gate) + 0.25 * min(ab, ar) / max(ab, ar)
        return s - self.c.lost_decay * max(1, st[2]) if lost else s

    def assign_frame(self, seg: int, masks: dict[int, np.ndarray]) -> dict[int, int]:
        boxes = {lo: released_bbox(m, self.cap) for lo, m in masks.items()}
        valid = {lo for lo, b in boxes.items() if b is not None}
        unresolved = {lo: boxes[lo] for lo in masks if lo in valid and (seg, lo) not in self.remap}
        if unresolved:
            blocked = {self.remap[(seg, lo)] for lo in masks if lo in valid and (seg, lo) in self.remap}
            cands = []
            for lo, b in unresolved.items():
                for src, bank in (("active", self.active), ("lost", self.lost)):
                    for g, st in bank.items():
                        if g in blocked or (src == "lost" and st[2] > self.c.t_lost):
                            continue
                        s = self.score(b, st, src == "lost")
                        if s is not None and s >= self.c.tau_life:
                            cands.append((s + (self.c.active_bonus if src == "active" else 0.0), lo, g, src))
            cands.sort(reverse=True)
            got: dict[int, int] = {}
            for _, lo, g, src in cands:
                if lo in got or g in blocked:
                    continue
                got[lo] = g
                blocked.add(g)
                self.lost.pop(g, None)
                self.active[g] = [unresolved[lo], seg, 0]
            for lo, b in unresolved.items():
                if lo not in got:
                    got[lo] = self.next
                    self.next += 1
                    self.active[got[lo]] = [b, seg, 0]
            for lo, g in got.items():  # hand-over from an old local id not valid this frame
                for key in [k for k, v in self.remap.items() if k[0] == seg and v == g and k[1] != lo
                            and k[1] not in valid]:
                    del self.remap[key]
                self.remap[(seg, lo)] = g
        return {lo: self.remap[(seg, lo)] for lo in masks if lo in valid}

    def observe(self, g: int, b, seg: int) -> None:
        self.lost.pop(g, None)
        self.active[g] = [b, seg, 0]

    def end_segment(self, seg: int, observed: dict[int, list]) -> None:
        for g, b in observed.items():
            self.lost.pop(g, None)
            self.active[g] = [b, seg, 0]
        for g in [g for g in self.active if g not in observed]:
            st = self.active.pop(g)
            st[2] += 1
            st[1] = seg
            if st[2] <= self.c.t_lost:
                self.lost[g] = st
        for g in [g for g in self.lost if g not in observed]:
            st = self.lost[g]
            if st[1] == seg:
                continue
            st[2] += 1
            st[1] = seg
            if st[2] > self.c.t_lost:
                del self.lost[g]


def released_loop(world: World, rec: Recognizer, rcfg: RecognizerConfig, c: LIAConfig, delta: int,
                  delay=lambda k: 0) -> list[dict[int, tuple]]:
    """Per frame the saved output {gid + 1: box}. Segment s starts its segmenter on keyframe k_s and is
    published from j_s = k_s + delay(k_s); it propagates through j_{s+1} (the next segment's first output
    frame; the last frame of the video for the last one). delay ≡ 0 is the released loop itself."""
    n = world.frames
    lia = ReleasedLIA(c, c.max_mask_area_ratio * H * W)
    saved: list[dict[int, tuple]] = [{} for _ in range(n)]
    keys = list(range(0, n, delta))
    starts = [min(k + delay(k), n - 1) for k in keys]
    for s, k in enumerate(keys):
        end = starts[s + 1] if s + 1 < len(keys) else n - 1
        j = starts[s]
        if j >= n or (s > 0 and j <= starts[s - 1]):
            continue
        prompts, _ = postprocess(rec.detect(image(k), ["car"], 0), rcfg, (H, W))
        if not prompts:
            lia.end_segment(s, {})
            continue
        objs = prompted_objects(world, k, prompts)
        last: dict[int, list] = {}
        for t in range(j, end + 1):
            masks = seg_masks(world, k, t, objs)
            gids = lia.assign_frame(s, masks)
            frame_out = {}
            for lo, g in gids.items():
                b = released_bbox(masks[lo], lia.cap)
                frame_out[g + 1] = tuple(float(v) for v in b)
                last[g] = b
                lia.observe(g, b, s)
            saved[t] = frame_out
        lia.end_segment(s, last)
    return saved


def engine_outputs(world: World, rec: Recognizer, rcfg: RecognizerConfig, c: LIAConfig, delta: int,
                   delay=None) -> list[dict[int, tuple]]:
    eng = AeroTrackEngine(rec, Segmenter(world), EngineConfig(query="car", keyframe_interval=delta,
                                                              max_latency_frames=delta), rcfg, c)
    if delay is not None:
        eng.calls = LateCalls(rec, delay)
    out = []
    for t in range(world.frames):
        r = eng.push(image(t), t)
        out.append({inst.global_id: inst.box for inst in r.instances})
    eng.finish()
    return out


RCFG = RecognizerConfig(score_threshold=0.0, nms_iou=0.9, max_detections=50, budget=50)


@pytest.mark.parametrize("seed", range(8))
def test_engine_boundary_equals_the_released_loop(seed: int) -> None:
    world = World(seed, 61 + 7 * seed)
    c = [LIAConfig(), LIAConfig.code_defaults()][seed % 2]
    delta = (5, 8, 10, 25)[seed % 4]
    rec = Recognizer(world, miss=0.2, empty=0.3 if seed % 3 == 0 else 0.0)
    want = released_loop(world, rec, RCFG, c, delta)
    got = engine_outputs(world, rec, RCFG, c, delta)
    assert sum(map(len, want)) > 80  # the stream exercises association
    for t, (g, w) in enumerate(zip(got, want)):
        assert g == w, f"frame {t} (keyframe {t % delta == 0})"


@pytest.mark.parametrize("seed", range(4))
def test_late_results_hand_over_on_the_first_published_frame(seed: int) -> None:
    world = World(100 + seed, 70)
    c = LIAConfig()
    delta = 10

    def delay(k: int) -> int:
        return (k // delta * (seed + 1)) % 4

    rec = Recognizer(world, miss=0.1)
    want = released_loop(world, rec, RCFG, c, delta, delay)
    got = engine_outputs(world, rec, RCFG, c, delta, delay)
    for t, (g, w) in enumerate(zip(got, want)):
        assert g == w, f"frame {t}"


def test_the_old_segment_runs_on_the_boundary_frame_and_lia_is_called_twice() -> None:
    world = World(7, 30)
    calls: list[tuple[int, int, bool]] = []
    eng = AeroTrackEngine(Recognizer(world, 0.0), Segmenter(world), EngineConfig(query="car", keyframe_interval=10),
                          RCFG, LIAConfig())
    eng.push(image(0))
    real = eng.lia.assign

    def spy(segment, boxes, same_frame=False):
        calls.append((eng.stats.frames - 1, segment, same_frame))
        return real(segment, boxes, same_frame=same_frame)

    eng.lia.assign = spy
    for t in range(1, 21):
        eng.push(image(t))
    at = [c for c in calls if c[0] in (9, 10, 11, 20)]
    assert at == [(9, 0, False), (10, 0, False), (10, 1, True), (11, 1, False), (20, 1, False), (20, 2, True)]


def test_a_one_session_segmenter_sees_each_frame_once() -> None:
    """Native mode (``segmenter.reset_per_segment: false``, one session for the stream): the old segment does
    not propagate onto the boundary frame again, the new segment's start processes it."""

    class OneSession(Segmenter):
        class config:  # the back-ends' config object, as the engine reads it
            reset_per_segment = False

        def __init__(self, world: World) -> None:
            super().__init__(world)
            self.seen: list[int] = []

        def start(self, img, prompts):
            self.seen.append(index_of(img))
            return super().start(img, prompts)

        def track(self, img):
            self.seen.append(index_of(img))
            return super().track(img)

    world = World(3, 25)
    seg = OneSession(world)
    eng = AeroTrackEngine(Recognizer(world, 0.0), seg, EngineConfig(query="car", keyframe_interval=5), RCFG)
    for t in range(25):
        eng.push(image(t))
    assert seg.seen == list(range(25))
