"""Overlay for people: masks tinted per global id, contours, ``#id label`` tags (OpenCV); mask outlines
as polygons for annotation messages."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from aerotrack_ros.core.types import CropMask, FrameResult


def id_colour(gid: int) -> tuple[int, int, int]:
    """A stable, well-spread RGB colour per global id (golden-ratio hue walk)."""
    h = (gid * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.85, 1.0)
    return int(r * 255), int(g * 255), int(b * 255)


# Moore-neighbour directions by angle index k (k * 45 degrees, y up): E, NE, N, NW, W, SW, S, SE.
_DIR_INDEX = np.full((3, 3), 64, np.int64)  # [dy + 1, dx + 1] (image rows down) -> k; (0, 0): a lone pixel


def _corner_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per (k_in, k_out) code (k_in * 8 + k_out; 64 = a lone pixel): how many corners of the pixel's square
    the outline passes, where they start in the flat (x, y) offset tables, and those offsets."""
    corner = {1: (1, 0), 3: (0, 0), 5: (0, 1), 7: (1, 1)}  # NE, NW, SW, SE: offsets from the top-left corner
    seqs = []
    for code in range(65):
        k_in, k_out = divmod(code, 8) if code < 64 else (0, 0)
        span = (k_out - k_in) % 8 or 8  # a reversal (a one-pixel-wide end) or a lone pixel: all the way round
        seqs.append([corner[(k_in + j) % 8] for j in range(span + 1) if (k_in + j) % 2 == 1])
    count = np.array([len(q) for q in seqs])
    flat = np.array([c for q in seqs for c in q], np.int64)
    return count, np.cumsum(count) - count, flat


for _k, (_dx, _dy) in enumerate(((1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1))):
    _DIR_INDEX[_dy + 1, _dx + 1] = _k
_N_CORNERS, _FIRST_CORNER, _CORNERS = _corner_table()


def outline_polygons(mask: CropMask, epsilon: float = 0.5) -> list[np.ndarray]:
    """The outer outline of each connected part of ``mask`` as a closed polygon, (n, 2) float64 x, y.

    Coordinates are pixel corners with the origin at the top-left corner of the top-left pixel (the
    convention of foxglove_msgs annotations), so the polygon of a mask without holes encloses exactly its
    pixels (a pixel centre (x + 0.5, y + 0.5) lies inside iff the pixel is set); holes are not outlined.
    ``epsilon`` > 0 simplifies each polygon (Douglas-Peucker, at most ``epsilon`` px off the exact one):
    straight staircase edges become one segment, which keeps messages small.
    """
    return outline_polygons_many([mask], epsilon)[0]


def outline_polygons_many(masks: list[CropMask], epsilon: float = 0.5) -> list[list[np.ndarray]]:
    """:func:`outline_polygons` of each mask, all traced contours of all masks turned into outlines at once.

    OpenCV traces the boundary pixels of each crop (8-connected, background on the right). Around each
    traced pixel the outline runs along the corners of its square met when sweeping from the previous
    boundary pixel's direction to the next one's through the background (Moore tracing: every neighbour
    swept is background); a diagonal step's shared corner is one of them, which restores the concave
    corners and the touch points of diagonal-only parts. One OpenCV trace (the crops stacked in one image)
and one numpy pass over every contour of the frame.
    """
    live = [i for i, m in enumerate(masks) if m.area]
    out: list[list[np.ndarray]] = [[] for _ in masks]
    if not live:
        return out
    # every crop in one image, stacked with a blank row between them: one trace for the frame
    heights = np.array([masks[i].crop.shape[0] for i in live])
    rows = np.cumsum(heights + 1) - (heights + 1)
    canvas = np.zeros((int(rows[-1] + heights[-1] + 1), max(masks[i].crop.shape[1] for i in live)), np.uint8)
    for i, y in zip(live, rows.tolist(), strict=True):
        crop = masks[i].crop
        canvas[y : y + crop.shape[0], : crop.shape[1]] = crop
    contours, _ = cv2.findContours(canvas, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    which = np.searchsorted(rows, [int(c[0, 0, 1]) for c in contours], side="right") - 1
    order = np.argsort(which, kind="stable")  # by crop; a crop's contours in the order of its own trace
    chains, k = [contours[j] for j in order], which[order]
    shift = np.array([(masks[i].x0, masks[i].y0) for i in live], np.int64) - np.c_[np.zeros_like(rows), rows]
    owner = [live[j] for j in k.tolist()]
    for i, poly in zip(owner, _pixel_edge_polygons(chains, shift[k]), strict=True):
        if epsilon > 0 and len(poly) > 4:
            simple = cv2.approxPolyDP(poly.reshape(-1, 1, 2), float(epsilon), True).reshape(-1, 2)
            if len(simple) >= 3:  # a sliver simplified to a line keeps its exact outline (an area, not a segment)
                poly = simple
        out[i].append(poly.astype(np.float64))
    return out


def _ring(lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the previous and the next element of each element of closed rings stored one after another."""
    idx = np.arange(int(lengths.sum()))
    starts = np.cumsum(lengths) - lengths
    ends = starts + lengths - 1
    prev, nxt = idx - 1, idx + 1
    prev[starts], nxt[ends] = ends, starts
    return prev, nxt


def _pixel_edge_polygons(chains: list[np.ndarray], shift: np.ndarray) -> list[np.ndarray]:
    """Traced boundary-pixel chains ((n, 1, 2) x, y), each moved by its ``shift`` (x, y) → their pixel-corner
    outlines ((m, 2) int32), collinear corners dropped."""
    lengths = np.array([len(c) for c in chains])
    pts = np.concatenate(chains).reshape(-1, 2).astype(np.int64) + np.repeat(shift, lengths, axis=0)
    prev, nxt = _ring(lengths)
    back, ahead = pts[prev] - pts, pts[nxt] - pts
    k_in = _DIR_INDEX[back[:, 1] + 1, back[:, 0] + 1]
    code = np.where(k_in == 64, 64, k_in * 8 + _DIR_INDEX[ahead[:, 1] + 1, ahead[:, 0] + 1])
    count = _N_CORNERS[code]
    first = np.cumsum(count) - count
    which = np.repeat(_FIRST_CORNER[code] - first, count) + np.arange(int(count.sum()))
    full = np.repeat(pts, count, axis=0) + _CORNERS[which]
    ring = np.repeat(np.repeat(np.arange(len(chains)), lengths), count)
    x, y = full[:, 0], full[:, 1]
    prev, _ = _ring(np.bincount(ring, minlength=len(chains)))
    keep = (x != x[prev]) | (y != y[prev])  # consecutive repeats (the corner two pixels share)
    x, y, ring = x[keep], y[keep], ring[keep]
    prev, nxt = _ring(np.bincount(ring, minlength=len(chains)))
    ax, ay, bx, by = x - x[prev], y - y[prev], x[nxt] - x, y[nxt] - y
    keep = (ax * by != ay * bx) | (ax * bx + ay * by < 0)  # a turn (or a reversal: one-pixel-wide) is a vertex
    lengths = np.bincount(ring[keep], minlength=len(chains))
    return np.split(np.stack([x[keep], y[keep]], axis=1).astype(np.int32), np.cumsum(lengths)[:-1])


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
