"""Overlay for people: masks tinted per global id, contours, ``#id label`` tags (OpenCV); mask outlines
as polygons for annotation messages."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from aerotrack_ros.core.types import CropMask, FrameResult

_3x3 = np.ones((3, 3), np.uint8)


def id_colour(gid: int) -> tuple[int, int, int]:
    """A stable, well-spread RGB colour per global id (golden-ratio hue walk)."""
    h = (gid * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.85, 1.0)
    return int(r * 255), int(g * 255), int(b * 255)


def outline_polygons(mask: CropMask, epsilon: float = 0.5) -> list[np.ndarray]:
    """The outer outline of each connected part of ``mask`` as a closed polygon, (n, 2) float64 x, y.

    Coordinates are pixel corners with the origin at the top-left corner of the top-left pixel (the
    convention of foxglove_msgs annotations), so the polygon of a mask without holes encloses exactly its
    pixels (a pixel centre (x + 0.5, y + 0.5) lies inside iff the pixel is set); holes are not outlined.
    ``epsilon`` > 0 simplifies each polygon (Douglas-Peucker, at most ``epsilon`` px off the exact one):
    straight staircase edges become one segment, which keeps messages small.

    OpenCV traces the centres of boundary pixels, not pixel edges; so each mask pixel (x, y) becomes the
    closed square [2x, 2x + 2]^2 of a grid twice as fine (the crop on the odd cells, then a 3 x 3
    dilation), whose traced boundary cells / 2 are points on pixel edges. The 8-connected trace cuts
    each concave corner diagonally; the corner (the neighbour with both coordinates even) is put back.
    """
    if not mask.area:
        return []
    h, w = mask.crop.shape
    grid = np.zeros((2 * h + 1, 2 * w + 1), np.uint8)
    grid[1::2, 1::2] = mask.crop
    grid = cv2.dilate(grid, _3x3)
    contours, _ = cv2.findContours(grid, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for c in contours:
        poly = _pixel_edge_polygon(c.reshape(-1, 2).tolist())
        if epsilon > 0 and len(poly) > 4:
            poly = cv2.approxPolyDP(np.asarray(poly, np.int32).reshape(-1, 1, 2), 2.0 * epsilon, True).reshape(-1, 2)
        out.append(np.asarray(poly, np.float64) * 0.5 + (mask.x0, mask.y0))
    return out


def _pixel_edge_polygon(pts: list[list[int]]) -> list[tuple[int, int]]:
    """Traced boundary vertices (grid units) with the concave corners restored and collinear points dropped.

    Plain Python on the few vertices of one outline: cheaper here than numpy's per-call overhead.
    """
    n = len(pts)
    full: list[tuple[int, int]] = []
    for k in range(n):
        (ax, ay), (bx, by) = pts[k], pts[(k + 1) % n]
        full.append((ax, ay))
        if ax != bx and ay != by:  # a diagonal cut joins (even, odd) and (odd, even): its (even, even) corner
            full.append((ax, by) if ax % 2 == 0 else (bx, ay))
    m = len(full)
    if m < 3:
        return full
    out = []
    for k in range(m):
        (px, py), (x, y), (nx, ny) = full[k - 1], full[k], full[(k + 1) % m]
        if (x - px) * (ny - y) != (y - py) * (nx - x) or (x - px) * (nx - x) + (y - py) * (ny - y) < 0:
            out.append((x, y))  # a turn (or a reversal, on a one-pixel-wide part) is a vertex
    return out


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
