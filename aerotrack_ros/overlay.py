"""Overlay for people: masks tinted per global id, contours, ``#id label`` tags (OpenCV)."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from aerotrack_ros.core.types import FrameResult


def id_colour(gid: int) -> tuple[int, int, int]:
    """A stable, well-spread RGB colour per global id (golden-ratio hue walk)."""
    h = (gid * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.85, 1.0)
    return int(r * 255), int(g * 255), int(b * 255)


def render(image_rgb: np.ndarray, result: FrameResult, alpha: float = 0.45) -> np.ndarray:
    """RGB image with every instance of ``result`` drawn on it, plus a status line."""
    out = image_rgb.copy()
    if result.instances:
        tint = np.zeros_like(out)
        cover = np.zeros(out.shape[:2], bool)
        for inst in result.instances:
            tint[inst.mask] = id_colour(inst.global_id)
            cover |= inst.mask
        out[cover] = (out[cover] * (1 - alpha) + tint[cover] * alpha).astype(np.uint8)
    for inst in result.instances:
        c = id_colour(inst.global_id)
        x1, y1, x2, y2 = (round(v) for v in inst.box)
        contours, _ = cv2.findContours(inst.mask[y1:y2, x1:x2].astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_SIMPLE, offset=(x1, y1))
        cv2.drawContours(out, contours, -1, c, 1, cv2.LINE_AA)
        tag = f"#{inst.global_id} {inst.label}"
        ty = y1 - 3 if y1 > 12 else y2 + 11
        cv2.putText(out, tag, (x1, ty), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 2, cv2.LINE_AA)
        cv2.putText(out, tag, (x1, ty), cv2.FONT_HERSHEY_SIMPLEX, 0.35, c, 1, cv2.LINE_AA)
    status = (f"frame {result.frame_index}  segment {result.segment_index}{'  KEYFRAME' if result.keyframe else ''}"
              f"  instances {len(result.instances)}  lost {result.lost_tracks}")
    cv2.putText(out, status, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, status, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return out


class VideoSink:
    """Writes overlay frames to an .mp4 (mp4v) or .avi (MJPG) file."""

    def __init__(self, path: str, fps: float, size_hw: tuple[int, int]) -> None:
        fourcc = cv2.VideoWriter_fourcc(*("MJPG" if path.lower().endswith(".avi") else "mp4v"))
        self._w = cv2.VideoWriter(path, fourcc, max(1.0, float(fps)), (size_hw[1], size_hw[0]))
        if not self._w.isOpened():
            raise ValueError(f"cannot open video file {path!r} for writing (use .mp4 or .avi)")
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        self._w.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        self._w.release()
