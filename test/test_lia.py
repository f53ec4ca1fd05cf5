"""LIA against hand-made cases for every rule of the released code (docs/paper_fidelity.md), and against a literal reference."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from aerotrack_ros.core.lia import LIA, LIAConfig, valid_bbox

SIZE = (1000, 1000)


def box(cx: float, cy: float, w: float, h: float | None = None) -> tuple[float, float, float, float]:
    h = w if h is None else h
    return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)


def one_track(cfg: LIAConfig, b=(90.0, 90.0, 110.0, 110.0)) -> tuple[LIA, int]:
    lia = LIA(cfg, SIZE)
    g = lia.assign(0, {1: b})[1]
    lia.end_segment(0)
    return lia, g


def paper_score(b, r, gamma=2.5):
    ab = (b[2] - b[0]) * (b[3] - b[1])
    ar = (r[2] - r[0]) * (r[3] - r[1])
    ix = max(0.0, min(b[2], r[2]) - max(b[0], r[0]))
    iy = max(0.0, min(b[3], r[3]) - max(b[1], r[1]))
    inter = ix * iy
    iou = inter / (ab + ar - inter)
    d = math.hypot((b[0] + b[2] - r[0] - r[2]) / 2, (b[1] + b[3] - r[1] - r[3]) / 2)
    gate = max(1.0, gamma * math.sqrt(max(ab, ar)))
    return 0.45 * iou + 0.30 * max(0.0, 1 - d / gate) + 0.25 * min(ab, ar) / max(ab, ar), d, gate


# -- gates ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(("ratio", "matched"), [(0.30, True), (0.2999, False), (4.5, True), (4.5001, False)])
def test_area_ratio_gate_edges(ratio: float, matched: bool) -> None:
    cfg = LIAConfig(tau_life=0.0)
    lia, g = one_track(cfg, box(100, 100, 20))
    got = lia.assign(1, {1: box(100, 100, 20 * ratio, 20)})[1]  # area(b) / area(r) == ratio
    assert (got == g) is matched


def test_area_ratio_is_one_directional() -> None:
    # ratio = area(b)/area(r); with rho = [0.5, 1.0] a smaller b passes, a bigger one does not.
    cfg = LIAConfig(tau_life=0.0, rho_min=0.5, rho_max=1.0)
    lia, g = one_track(cfg, box(100, 100, 20))
    assert lia.assign(1, {1: box(100, 100, 20 * math.sqrt(0.6))})[1] == g
    lia2, g2 = one_track(cfg, box(100, 100, 20))
    assert lia2.assign(1, {1: box(100, 100, 20 * math.sqrt(1.5))})[1] != g2


@pytest.mark.parametrize(("offset", "matched"), [(50.0, True), (50.01, False)])
def test_centre_gate_edge(offset: float, matched: bool) -> None:
    # gate = gamma * sqrt(max area) = 2.5 * 20 = 50 px
    cfg = LIAConfig(tau_life=0.0)
    lia, g = one_track(cfg, box(100, 100, 20))
    assert (lia.assign(1, {1: box(100 + offset, 100, 20)})[1] == g) is matched


def test_centre_gate_has_a_floor_of_one_pixel() -> None:
    cfg = LIAConfig(tau_life=0.0, gamma=0.01)  # gamma*sqrt(area) = 0.0025 px → gate = 1 px
    lia, g = one_track(cfg, box(100, 100, 0.5))
    assert lia.assign(1, {1: box(100.9, 100, 0.5)})[1] == g
    lia2, g2 = one_track(cfg, box(100, 100, 0.5))
    assert lia2.assign(1, {1: box(101.1, 100, 0.5)})[1] != g2


# -- score, decay, bonus -------------------------------------------------------------------------
def test_score_threshold_uses_the_paper_formula() -> None:
    r, b = box(100, 100, 20), box(120, 105, 24, 18)
    s, _, _ = paper_score(b, r)
    for tau, matched in [(s - 1e-9, True), (s + 1e-6, False)]:
        # an active track (seen in the previous segment) is compared without decay
        lia, g = one_track(LIAConfig(tau_life=tau), r)
        assert (lia.assign(1, {1: b})[1] == g) is matched


def test_lost_decay_is_applied_before_the_threshold() -> None:
    r, b = box(100, 100, 20), box(110, 100, 20)
    s, _, _ = paper_score(b, r)
    cfg = LIAConfig(tau_life=s - 0.02, t_lost=3)
    lia, g = one_track(cfg, r)
    lia.end_segment(1)  # unobserved one segment → lost, missed = 1 → S - 0.03 < tau
    assert lia.track(g)["state"] == "lost" and lia.track(g)["missed"] == 1
    assert lia.assign(2, {1: b})[1] != g
    cfg = LIAConfig(tau_life=s - 0.04, t_lost=3)
    lia, g = one_track(cfg, r)
    lia.end_segment(1)
    assert lia.assign(2, {1: b})[1] == g  # S - 0.03 >= tau
    assert lia.track(g)["state"] == "active"  # a matched lost track becomes active


def test_decay_grows_with_missed_segments() -> None:
    r, b = box(100, 100, 20), box(110, 100, 20)
    s, _, _ = paper_score(b, r)
    cfg = LIAConfig(tau_life=s - 0.05, t_lost=5)  # 1 missed: -0.03 ok; 2 missed: -0.06 fails
    lia, g = one_track(cfg, r)
    lia.end_segment(1)
    lia.end_segment(2)
    assert lia.track(g)["missed"] == 2
    assert lia.assign(3, {1: b})[1] != g


def test_active_bonus_is_for_ranking_only() -> None:
    r, b = box(100, 100, 20), box(110, 100, 20)
    s, _, _ = paper_score(b, r)
    lia, g = one_track(LIAConfig(tau_life=s + 0.01), r)  # bonus 0.02 would lift it, must not
    assert lia.assign(1, {1: b})[1] != g


def test_active_bonus_ranks_active_over_lost() -> None:
    # Track A (lost, missed 1) and track B (active) both pass for one new local id; A's raw score is
    # higher by 0.04, so after decay (-0.03) it leads by 0.01 and the +0.02 bonus makes B win.
    cfg = LIAConfig(tau_life=0.0, t_lost=3, gamma=10.0)
    lia = LIA(cfg, SIZE)
    target = ra = box(200, 200, 20)
    s_a, _, _ = paper_score(target, ra, 10.0)
    # find an offset for B's box whose score against the target is s_a - 0.04
    lo, hi = 0.0, 150.0
    for _ in range(100):
        mid = (lo + hi) / 2
        if paper_score(target, box(200 + mid, 200, 20), 10.0)[0] > s_a - 0.04:
            lo = mid
        else:
            hi = mid
    rb = box(200 + lo, 200, 20)
    ids = lia.assign(0, {1: ra, 2: rb})
    ga, gb = ids[1], ids[2]
    lia.end_segment(0)
    assert lia.assign(1, {4: rb})[4] == gb  # only B is seen in segment 1
    lia.end_segment(1)
    assert lia.track(ga)["state"] == "lost" and lia.track(gb)["state"] == "active"
    assert lia.assign(3, {1: target})[1] == gb


def test_tie_order_higher_local_then_higher_global_as_released() -> None:
    # the released code sorts (rank, local id, global id, source) tuples with reverse=True
    cfg = LIAConfig(tau_life=0.0)
    lia = LIA(cfg, SIZE)
    g = lia.assign(0, {1: box(100, 100, 20)})[1]
    lia.end_segment(0)
    # two new local ids at equal score for the same track: the higher local id wins
    out = lia.assign(1, {5: box(105, 100, 20), 3: box(95, 100, 20)})
    assert out[5] == g and out[3] not in (g, -1)
    # one new local id at equal score from two tracks: the higher global id wins
    lia = LIA(cfg, SIZE)
    ids = lia.assign(0, {1: box(95, 100, 20), 2: box(105, 100, 20)})
    lia.end_segment(0)
    assert lia.assign(1, {9: box(100, 100, 20)})[9] == max(ids.values())


def test_greedy_one_to_one_by_descending_score() -> None:
    cfg = LIAConfig(tau_life=0.0)
    lia = LIA(cfg, SIZE)
    ids = lia.assign(0, {1: box(100, 100, 20), 2: box(130, 100, 20)})
    lia.end_segment(0)
    # local 5 sits on track 1 exactly; local 6 is between: it must take track 2, not steal track 1
    out = lia.assign(1, {5: box(100, 100, 20), 6: box(112, 100, 20)})
    assert out == {5: ids[1], 6: ids[2]}


# -- within-segment rules --------------------------------------------------------------------------
def test_mapping_kept_for_the_segment_and_box_refreshed() -> None:
    lia = LIA(LIAConfig(), SIZE)
    g = lia.assign(0, {1: box(100, 100, 20)})[1]
    far = box(600, 600, 20)  # would fail every gate, but the local id is already associated
    assert lia.assign(0, {1: far})[1] == g
    assert lia.track(g)["box"] == far
    assert lia.frames_seen(g) == 2


def test_blocked_ids_cannot_be_taken_by_a_new_local_id() -> None:
    lia = LIA(LIAConfig(tau_life=0.0), SIZE)
    g = lia.assign(0, {1: box(100, 100, 20)})[1]
    out = lia.assign(0, {1: box(100, 100, 20), 2: box(101, 100, 20)})
    assert out[1] == g and out[2] not in (g, -1)


def test_hand_over_drops_the_older_mapping() -> None:
    lia = LIA(LIAConfig(tau_life=0.0), SIZE)
    g = lia.assign(0, {1: box(100, 100, 20)})[1]
    out = lia.assign(0, {1: None, 2: box(102, 100, 20)})  # local 1 lost its mask; 2 inherits g
    assert out == {1: -1, 2: g}
    out = lia.assign(0, {1: box(100, 100, 20), 2: box(102, 100, 20)})
    assert out[2] == g and out[1] not in (g, -1)  # 1 is associated afresh; g is blocked by 2


def test_ids_are_never_reused() -> None:
    lia = LIA(LIAConfig(t_lost=0), SIZE)
    seen: set[int] = set()
    for seg in range(5):
        out = lia.assign(seg, {1: box(100 + 300 * (seg % 2), 100, 20)})
        assert out[1] not in seen
        seen.add(out[1])
        lia.end_segment(seg)


# -- invalid boxes ---------------------------------------------------------------------------------
def test_invalid_boxes_get_minus_one() -> None:
    lia = LIA(LIAConfig(max_mask_area_ratio=0.4), (100, 100))
    out = lia.assign(0, {1: None, 2: (0, 0, 70, 70), 3: (5, 5, 5, 9), 4: (float("nan"), 0, 3, 3), 5: (1, 1, 3, 3)})
    assert out[1] == out[2] == out[3] == out[4] == -1 and out[5] >= 1  # 70*70 > 0.4*100*100


def test_valid_bbox() -> None:
    m = np.zeros((10, 20), bool)
    assert valid_bbox(m, 0.4) is None
    m[2:4, 5:9] = True
    assert valid_bbox(m, 0.4) == (5.0, 2.0, 9.0, 4.0)
    big = np.zeros((10, 20), bool)
    big[0, 0] = big[9, 19] = True  # two pixels, but the box covers the whole image
    assert valid_bbox(big, 0.4) is None
    single = np.zeros((10, 20), bool)
    single[3, 7] = True  # no minimum area
    assert valid_bbox(single, 0.4) == (7.0, 3.0, 8.0, 4.0)


# -- end of segment, TTL -----------------------------------------------------------------------------
def test_ttl_expiry_and_empty_segments() -> None:
    cfg = LIAConfig(tau_life=0.0, t_lost=1)
    lia, g = one_track(cfg)
    lia.end_segment(1)  # a segment with no detections still ends: missed 1 → lost
    assert lia.lost_ids == [g] and lia.track(g)["missed"] == 1
    assert lia.assign(2, {1: box(100, 100, 20)})[1] == g  # recovered within T_lost
    lia.end_segment(2)
    assert lia.active_ids == [g]
    lia.end_segment(3)
    lia.end_segment(4)  # missed 2 > T_lost → dropped
    assert lia.track(g) is None and lia.active_ids == [] and lia.lost_ids == []
    assert lia.assign(5, {1: box(100, 100, 20)})[1] != g


def test_end_segment_is_idempotent_and_lost_ages_once_per_segment() -> None:
    lia, g = one_track(LIAConfig(t_lost=3))
    lia.end_segment(1)
    lia.end_segment(1)
    assert lia.track(g)["missed"] == 1


# -- ablation ----------------------------------------------------------------------------------------
def test_ablation_gives_a_fresh_id_per_segment_and_local_id() -> None:
    lia = LIA(LIAConfig(enabled=False), SIZE)
    ids = []
    for seg in range(3):
        a = lia.assign(seg, {1: box(100, 100, 20), 2: box(300, 100, 20)})
        b = lia.assign(seg, {1: box(101, 100, 20), 2: None})
        assert b[1] == a[1] and b[2] == -1
        ids += [a[1], a[2]]
        lia.end_segment(seg)
    assert len(set(ids)) == 6


# -- config ------------------------------------------------------------------------------------------
def test_presets_and_validation() -> None:
    paper = LIAConfig()
    assert (paper.tau_life, paper.rho_min, paper.rho_max, paper.t_lost, paper.max_mask_area_ratio) == (
        0.10, 0.30, 4.5, 1, 0.4)
    code = LIAConfig.code_defaults()
    assert (code.tau_life, code.rho_min, code.rho_max, code.t_lost, code.max_mask_area_ratio) == (
        0.45, 0.35, 2.8, 2, 0.5)
    for kwargs, word in [({"tau_life": 1.5}, "tau_life"), ({"rho_min": 5.0}, "rho_min"),
                         ({"t_lost": -1}, "t_lost"), ({"gamma": float("nan")}, "gamma")]:
        with pytest.raises(ValueError, match=word):
            LIAConfig(**kwargs)


# -- literal reference ---------------------------------------------------------------------------------
class ReferenceLIA:
    """Pure-Python transcription of the released code's rules (docs/paper_fidelity.md), to check the vectorised version against."""

    def __init__(self, cfg: LIAConfig, size):
        self.c, self.cap = cfg, cfg.max_mask_area_ratio * size[0] * size[1]
        self.bank: dict[int, dict] = {}
        self.next, self.seg, self.phi, self.obs = 1, None, {}, set()

    def assign(self, seg, boxes):
        if seg != self.seg:
            self.seg, self.phi, self.obs = seg, {}, set()
        c = self.c
        valid = {lo: b for lo, b in boxes.items()
                 if b is not None and b[2] > b[0] and b[3] > b[1] and (b[2] - b[0]) * (b[3] - b[1]) <= self.cap}
        out = {lo: -1 for lo in boxes if lo not in valid}
        new = [lo for lo in valid if lo not in self.phi]
        blocked = {self.phi[lo] for lo in valid if lo in self.phi}
        cands = []
        for lo in new:
            for g, t in self.bank.items():
                if g in blocked or (t["lost"] and t["missed"] > c.t_lost):
                    continue
                b, r = valid[lo], t["box"]
                ab, ar = (b[2] - b[0]) * (b[3] - b[1]), (r[2] - r[0]) * (r[3] - r[1])
                if not c.rho_min <= ab / ar <= c.rho_max:
                    continue
                s, d, gate = paper_score(b, r, c.gamma)
                if d > gate:
                    continue
                if t["lost"]:
                    s -= c.lost_decay * max(1, t["missed"])
                if s >= c.tau_life:
                    cands.append((-(s + (0 if t["lost"] else c.active_bonus)), -lo, -g))
        used_l, used_g = set(), set()
        for _, mlo, mg in sorted(cands):  # released: sort(reverse=True) — ties to the higher local, global id
            lo, g = -mlo, -mg
            if lo in used_l or g in used_g:
                continue
            used_l.add(lo)
            used_g.add(g)
            for other in [k for k, v in self.phi.items() if v == g]:
                del self.phi[other]
            self.phi[lo] = g
            self.bank[g]["lost"] = False
        for lo in new:
            if lo not in self.phi:
                self.phi[lo] = self.next
                self.bank[self.next] = {"box": valid[lo], "missed": 0, "lost": False}
                self.next += 1
        for lo, b in valid.items():
            out[lo] = self.phi[lo]
            self.bank[self.phi[lo]]["box"] = b
            self.obs.add(self.phi[lo])
        return out

    def end_segment(self, seg):
        for g in list(self.bank):
            t = self.bank[g]
            if g in self.obs:
                t["missed"], t["lost"] = 0, False
            else:
                t["missed"] += 1
                t["lost"] = True
                if t["missed"] > self.c.t_lost:
                    del self.bank[g]
        self.obs = set()


@pytest.mark.parametrize("seed", range(12))
def test_vectorised_equals_literal_reference(seed: int) -> None:
    rng = random.Random(seed)
    cfg = [LIAConfig(), LIAConfig.code_defaults()][seed % 2]
    size = (400, 500)
    a, ref = LIA(cfg, size), ReferenceLIA(cfg, size)
    objs = [[rng.uniform(0, 500), rng.uniform(0, 400), rng.uniform(4, 60)] for _ in range(25)]
    for seg in range(10):
        local_of = {}
        for f in range(6):
            boxes = {}
            for k, o in enumerate(objs):
                o[0] += rng.gauss(0, 4)
                o[1] += rng.gauss(0, 4)
                o[2] = max(2.0, o[2] * rng.uniform(0.9, 1.1))
                if rng.random() < 0.15:
                    continue
                if k not in local_of:
                    if f > 0 and rng.random() < 0.7:
                        continue
                    local_of[k] = len(local_of) + 1
                boxes[local_of[k]] = None if rng.random() < 0.05 else box(o[0], o[1], o[2], o[2] * 0.7)
            assert a.assign(seg, boxes) == ref.assign(seg, boxes), (seg, f)
        a.end_segment(seg)
        ref.end_segment(seg)
        assert sorted(a.active_ids + a.lost_ids) == sorted(ref.bank)


def test_assign_refuses_malformed_input_and_keeps_state() -> None:
    lia = LIA(LIAConfig(), image_size=(100, 100))
    assert lia.assign(1, {1: (10.0, 10.0, 20.0, 20.0)}) == {1: 1}
    for bad in ({1: "10,10,20"}, {1: ("1", "2", "3", "4")}, {None: (1.0, 1.0, 5.0, 5.0)},
                {"a": (1.0, 1.0, 5.0, 5.0)}, {1: (1.0, 2.0, 3.0)}, {1: (1.0, None, 3.0, 4.0)}):
        with pytest.raises(ValueError):
            lia.assign(1, bad)
    with pytest.raises(ValueError, match="must not decrease"):
        lia.assign(0, {1: (10.0, 10.0, 20.0, 20.0)})
    with pytest.raises(ValueError, match="must not decrease"):
        lia.end_segment(0)
    assert lia.assign(1, {1: (11.0, 10.0, 21.0, 20.0), 2: None, 3: (5.0, 5.0, 5.0, 9.0)}) == {1: 1, 2: -1, 3: -1}
    assert lia.track(1)["box"] == (11.0, 10.0, 21.0, 20.0)


@pytest.mark.parametrize("name", ["enabled", "camera_motion", "motion_model"])
def test_switches_must_be_booleans(name: str) -> None:
    with pytest.raises(ValueError, match=name):
        LIAConfig(**{name: "no"})


@pytest.mark.parametrize("seed", range(4))
def test_refresh_frames_equal_the_literal_reference(seed: int) -> None:
    """Long segments of many targets (most frames are refresh frames), with invalid and missing boxes
    and numpy-integer local ids: ids, bank boxes and frames_seen as the literal reference gives them."""
    rng = random.Random(100 + seed)
    cfg = [LIAConfig(), LIAConfig.code_defaults()][seed % 2]
    size = (600, 800)
    a, ref = LIA(cfg, size), ReferenceLIA(cfg, size)
    seen: dict[int, int] = {}
    objs = [[rng.uniform(0, 800), rng.uniform(0, 600), rng.uniform(3, 40)] for _ in range(150)]
    for seg in range(4):
        order = rng.sample(range(len(objs)), len(objs))
        local_of = {k: i + 1 for i, k in enumerate(order)}
        for f in range(12):
            boxes: dict = {}
            for k, o in enumerate(objs):
                o[0] += rng.gauss(0, 2)
                o[1] += rng.gauss(0, 2)
                lo = local_of[k]
                key = np.int64(lo) if lo % 7 == 0 else lo
                u = rng.random()
                if u < 0.03:
                    boxes[key] = None
                elif u < 0.05:
                    boxes[key] = (o[0], o[1], o[0] - 1.0, o[1] + 5.0)  # inverted: no global id this frame
                elif u < 0.06:
                    boxes[key] = (0.0, 0.0, 700.0, 500.0)  # over the area cap
                else:
                    boxes[key] = box(o[0], o[1], o[2], o[2] * 0.8)
            got = a.assign(seg, boxes)
            want = ref.assign(seg, {int(k): v for k, v in boxes.items()})
            assert got == want, (seg, f)
            # order: no box, then invalid boxes, then the valid ones, each in input order
            assert list(got) == ([int(k) for k, v in boxes.items() if v is None]
                                 + [int(k) for k, v in boxes.items() if v is not None and want[int(k)] == -1]
                                 + [int(k) for k in boxes if want[int(k)] != -1])
            for g in got.values():
                if g >= 0:
                    seen[g] = seen.get(g, 0) + 1
            for g, t in ref.bank.items():
                assert a.track(g)["box"] == tuple(t["box"])
        a.end_segment(seg)
        ref.end_segment(seg)
        assert sorted(a.active_ids + a.lost_ids) == sorted(ref.bank)
        assert all(a.frames_seen(g) == seen[g] for g in ref.bank)


def test_refresh_frame_refuses_bad_keys_and_boxes_and_keeps_state() -> None:
    lia = LIA(LIAConfig(), image_size=(100, 100))
    first = {1: (10.0, 10.0, 20.0, 20.0), 2: (40.0, 40.0, 50.0, 52.0)}
    ids = lia.assign(0, first)
    assert lia.assign(0, first) == ids
    for bad in ({2: (10.0, 10.0, 20.0, 20.0), True: (40.0, 40.0, 50.0, 52.0)},
                {1: (10.0, 10.0, 20.0, 20.0), 2: ("40", "40", "50", "52")},
                {1: (10.0, 10.0, 20.0, 20.0), 2: (40.0, 40.0, 50.0)}):
        with pytest.raises(ValueError):
            lia.assign(0, bad)
    assert lia.frames_seen(ids[1]) == 2 and lia.track(ids[2])["box"] == (40.0, 40.0, 50.0, 52.0)
    assert lia.assign(0, {np.int32(1): (11.0, 10.0, 21.0, 20.0), 2: None}) == {2: -1, 1: ids[1]}
    assert lia.track(ids[1])["box"] == (11.0, 10.0, 21.0, 20.0) and lia.frames_seen(ids[1]) == 3
