"""Synthetic YouTube-VIS GT + results with box masks (tests, benchmarks, LIA studies).

Predictions are the GT tracks perturbed the ways trackers fail: jittered boxes, missed frames,
fragments (a track split into new ids), identity switches, false-positive tracks, wrong categories.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from aerotrack_ros.eval.boxmask import box_rle


@dataclass
class SynthConfig:
    """Size of the synthetic benchmark and how badly the simulated tracker behaves."""

    n_videos: int = 1
    length: int = 30
    height: int = 48
    width: int = 64
    n_gt: int = 6  # GT tracks per video
    n_fp: int = 2  # false-positive tracks per video
    n_categories: int = 2
    min_size: float = 4.0
    max_size: float = 20.0
    jitter: float = 2.0  # box jitter (pixels) of the predictions
    p_miss: float = 0.1  # per-frame miss probability of a predicted track
    p_fragment: float = 0.05  # per-frame probability a predicted track restarts with a new id
    n_switches: int = 1  # identity switches (tail swaps) per video
    p_wrong_category: float = 0.05
    empty_frames: int = 2  # frames where every GT track is absent
    speed: float = 1.0  # std of the per-frame box velocity (pixels)
    full_length: bool = False  # GT tracks span the whole video (otherwise random start / end)


def _trajectory(rng: np.random.Generator, cfg: SynthConfig) -> tuple[int, int, np.ndarray]:
    start = 0 if cfg.full_length else int(rng.integers(0, max(1, cfg.length - 2)))
    end = cfg.length if cfg.full_length else int(rng.integers(start + 1, cfg.length + 1))
    wh = rng.uniform(cfg.min_size, cfg.max_size, 2)
    p0 = rng.uniform([0, 0], [cfg.width - wh[0], cfg.height - wh[1]])
    vel = rng.normal(0, cfg.speed, 2)
    t = np.arange(cfg.length)[:, None]
    boxes = np.concatenate([p0 + vel * (t - start), np.broadcast_to(wh, (cfg.length, 2))], axis=1)
    return start, end, boxes


def _segs(boxes: np.ndarray, present: np.ndarray, cfg: SynthConfig) -> list[dict | None]:
    return [box_rle(*boxes[t], cfg.height, cfg.width) if present[t] else None for t in range(cfg.length)]


def make_synthetic(cfg: SynthConfig, seed: int = 0) -> tuple[dict, list[dict]]:
    """Return (GT dict, results list) in YouTube-VIS format."""
    rng = np.random.default_rng(seed)
    cats = [{"id": c + 1, "name": f"class{c + 1}"} for c in range(cfg.n_categories)]
    gt: dict = {"videos": [], "categories": cats, "annotations": []}
    results: list[dict] = []
    ann_id = 1
    for v in range(1, cfg.n_videos + 1):
        gt["videos"].append({"id": v, "length": cfg.length, "width": cfg.width, "height": cfg.height})
        empty = rng.choice(cfg.length, size=min(cfg.empty_frames, cfg.length), replace=False)
        pred_tracks: list[tuple[int, np.ndarray, np.ndarray]] = []  # (category, boxes, present)
        for _ in range(cfg.n_gt):
            start, end, boxes = _trajectory(rng, cfg)
            present = np.zeros(cfg.length, dtype=bool)
            present[start:end] = True
            present[empty] = False
            segs = _segs(boxes, present, cfg)
            cat = int(rng.integers(1, cfg.n_categories + 1))
            gt["annotations"].append({"id": ann_id, "video_id": v, "category_id": cat, "iscrowd": 0,
                                      "segmentations": segs})
            ann_id += 1
            pbox = boxes + rng.normal(0, cfg.jitter, boxes.shape)
            pres = present & (rng.random(cfg.length) >= cfg.p_miss)
            cuts = np.flatnonzero(rng.random(cfg.length) < cfg.p_fragment)
            bounds = [0, *cuts.tolist(), cfg.length]
            for a, b in itertools.pairwise(bounds):
                piece = np.zeros(cfg.length, dtype=bool)
                piece[a:b] = pres[a:b]
                if piece.any():
                    wrong = rng.random() < cfg.p_wrong_category
                    pc = int(rng.integers(1, cfg.n_categories + 1)) if wrong else cat
                    pred_tracks.append((pc, pbox, piece))
        for _ in range(cfg.n_switches):
            if len(pred_tracks) >= 2:
                i, j = rng.choice(len(pred_tracks), 2, replace=False)
                t = int(rng.integers(1, cfg.length))
                (ci, bi, pi), (cj, bj, pj) = pred_tracks[i], pred_tracks[j]
                nbi, nbj = bi.copy(), bj.copy()
                npi, npj = pi.copy(), pj.copy()
                nbi[t:], nbj[t:], npi[t:], npj[t:] = bj[t:], bi[t:], pj[t:], pi[t:]
                pred_tracks[i], pred_tracks[j] = (ci, nbi, npi), (cj, nbj, npj)
        for _ in range(cfg.n_fp):
            start, end, boxes = _trajectory(rng, cfg)
            present = np.zeros(cfg.length, dtype=bool)
            present[start:end] = True
            pred_tracks.append((int(rng.integers(1, cfg.n_categories + 1)), boxes, present))
        for cat, boxes, present in pred_tracks:
            results.append({"video_id": v, "category_id": cat, "score": round(float(rng.uniform(0.05, 1.0)), 3),
                            "segmentations": _segs(boxes, present, cfg)})
    return gt, results
