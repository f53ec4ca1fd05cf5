"""CUDA check of the transformers backends with tiny random models built here (no weights needed).

Runs each recognizer (Grounding DINO, OWLv2, SAM3) and each segmenter (SAM2.1, SAM3 tracker) on
``cuda`` in fp32 and fp16, then prints per-frame CUDA memory for segmented (reset + pruning) vs native
mode and fps. Exits non-zero on any failure.

    .venv/bin/python scripts/gpu_check.py [--frames 60] [--delta 20] [--objects 8]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--delta", type=int, default=20)
    p.add_argument("--objects", type=int, default=8)
    p.add_argument("--device", default="cuda", help="'cpu' for a dry run of the script itself")
    a = p.parse_args()
    import tiny_models as tm
    import torch

    from aerotrack_ros.backends import hf_recognizers as hr
    from aerotrack_ros.backends import hf_sam2 as hs
    from aerotrack_ros.core.types import Detection

    cuda = a.device.startswith("cuda")
    if cuda and not torch.cuda.is_available():
        print("FAIL: torch.cuda.is_available() is False")
        return 1
    print(f"device: {torch.cuda.get_device_name(0) if cuda else 'cpu'}, torch {torch.__version__}")
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    rng = np.random.default_rng(0)
    h, w = 240, 320
    clip = [(rng.random((h, w, 3)) * 255).astype(np.uint8) for _ in range(a.frames)]
    prompts = [Detection((float(x), float(y), float(x + 30), float(y + 30)), "car", 0.9)
               for x, y in rng.integers(0, [w - 40, h - 40], (a.objects, 2))]
    failures: list[str] = []
    report: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        rec_cases = [("grounding_dino", tm.build_grounding_dino, hr.GroundingDinoRecognizer),
                     ("owlv2", tm.build_owlv2, hr.Owlv2Recognizer), ("sam3", tm.build_sam3, hr.Sam3Recognizer)]
        for name, build, cls in rec_cases:
            path = build(root / name)
            for half in (False, True):
                tag = f"recognizer {name} half={half}"
                try:
                    rec = cls(cls.Config(model=str(path), device=a.device, half=half, box_threshold=0.0,
                                         local_files_only=True))
                    assert next(rec.model.parameters()).is_cuda == cuda
                    rec.detect(clip[0], ["car", "red truck"], 0)
                    sync()
                    t = time.perf_counter()
                    for img in clip[:10]:
                        dets = rec.detect(img, ["car", "red truck"], 0)
                    sync()
                    fps = 10 / (time.perf_counter() - t)
                    assert dets and {d.label for d in dets} <= {"car", "red truck"}
                    report[tag] = {"fps": round(fps, 1), "detections": len(dets)}
                    print(f"OK   {tag}: {fps:.1f} fps, {len(dets)} candidates")
                except Exception:  # noqa: BLE001 - a check script reports every failure and goes on
                    failures.append(tag)
                    print(f"FAIL {tag}\n{traceback.format_exc()}")
                finally:
                    rec = None
                    if cuda:
                        torch.cuda.empty_cache()
        seg_cases = [("sam2", tm.build_sam2_video, hs.Sam2Segmenter, 512),
                     ("sam3_tracker", tm.build_sam3_tracker_video, hs.Sam3TrackerSegmenter, 504)]
        for name, build, cls, size in seg_cases:
            path = build(root / name, size)
            for half in (False, True):
                for native in (False, True):
                    tag = f"segmenter {name} half={half} {'native' if native else 'segmented'}"
                    try:
                        seg = cls(cls.Config(model=str(path), device=a.device, half=half, mask_nms_iou=1.0,
                                             reset_per_segment=not native, prune_history=not native,
                                             local_files_only=True))
                        sync()
                        if cuda:
                            torch.cuda.reset_peak_memory_stats()
                        base = torch.cuda.memory_allocated() if cuda else 0
                        mem, t = [], time.perf_counter()
                        for i, img in enumerate(clip):
                            if i % a.delta == 0:
                                seg.reset()
                                masks = seg.start(img, prompts)
                            else:
                                masks = seg.track(img)
                            mem.append(round(((torch.cuda.memory_allocated() if cuda else 0) - base) / 2**20, 1))
                        sync()
                        fps = len(clip) / (time.perf_counter() - t)
                        assert masks and all(m.shape == (h, w) for m in masks.values())
                        peak = round(((torch.cuda.max_memory_allocated() if cuda else 0) - base) / 2**20, 1)
                        report[tag] = {"fps": round(fps, 1), "peak_mb": peak, "objects": seg.num_objects,
                                       "state_frames": seg.state_frames, "per_frame_mb": mem}
                        print(f"OK   {tag}: {fps:.1f} fps, peak {peak} MB, objects {seg.num_objects}, "
                              f"state_frames {seg.state_frames}\n     per-frame MB: {mem}")
                    except Exception:  # noqa: BLE001
                        failures.append(tag)
                        print(f"FAIL {tag}\n{traceback.format_exc()}")
                    finally:
                        seg = None
                        if cuda:
                            torch.cuda.empty_cache()
        try:
            hr.GroundingDinoRecognizer(hr.GroundingDinoConfig(model=str(root / "grounding_dino"), device="cuda:99",
                                                              local_files_only=True))
            failures.append("cuda:99 accepted")
        except ValueError as exc:
            print(f"OK   bad device rejected: {exc}")
    print(json.dumps({k: {kk: vv for kk, vv in v.items() if kk != "per_frame_mb"} for k, v in report.items()},
                     indent=1))
    if failures:
        print(f"{len(failures)} FAILED: {failures}")
        return 1
    print("all GPU checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
