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
    # tint inside each mask's crop only (overlaps: the later instance's colour, blended once)
    for inst in result.instances:
        m = inst.mask
        if m.area:
            h, w = m.crop.shape
            region = out[m.y0 : m.y0 + h, m.x0 : m.x0 + w]
            src = image_rgb[m.y0 : m.y0 + h, m.x0 : m.x0 + w][m.crop]
            region[m.crop] = (src * (1 - alpha) + np.asarray(id_colour(inst.global_id)) * alpha).astype(np.uint8)
    for inst in result.instances:
        c = id_colour(inst.global_id)
        x1, y1, _, y2 = (round(v) for v in inst.box)
        m = inst.mask
        if m.area:
            contours, _ = cv2.findContours(m.crop.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE,
                                           offset=(m.x0, m.y0))
            cv2.drawContours(out, contours, -1, c, 1, cv2.LINE_AA)
        _label(out, f"#{inst.global_id} {inst.label}", (x1, y1 - 3 if y1 > 12 else y2 + 11), 0.35, c)
    status = (f"frame {result.frame_index}  segment {result.segment_index}{'  KEYFRAME' if result.keyframe else ''}"
              f"  instances {len(result.instances)}  lost {result.lost_tracks}")
    _label(out, status, (6, 16), 0.45, (255, 255, 255))
    return out


def _label(img: np.ndarray, text: str, org: tuple[int, int], scale: float, colour: tuple[int, int, int]) -> None:
    """Text on a dark box (an outline drawn with a thicker stroke would shift OpenCV's glyphs)."""
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = max(0, min(org[0], img.shape[1] - w - 2)), org[1]  # keep tags at the right edge readable
    x0, y0 = max(0, x - 1), max(0, y - h - 2)
    x1, y1 = min(img.shape[1], x + w + 1), min(img.shape[0], y + base)
    if x1 > x0 and y1 > y0:
        img[y0:y1, x0:x1] = (img[y0:y1, x0:x1] * 0.35).astype(np.uint8)
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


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
