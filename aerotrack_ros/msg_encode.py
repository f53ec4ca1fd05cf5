"""The per-frame output messages written straight to CDR bytes, without building message objects.

``MessageFactory.instances / detections / tracks / annotations`` build rosbags dataclasses that rosbags
then serialises field by field; at 60 objects that is most of the output side's cost. The encoders here
write the same bytes (XCDR1 little endian, as rclpy and rosbags: tested byte for byte against rosbags'
serialisation of the factory's messages) with one ``struct`` call per group of fixed-size fields, and a
polygon's vertices as one float64 array.
"""

from __future__ import annotations

import struct

import numpy as np

from aerotrack_ros.core.types import FrameResult
from aerotrack_ros.overlay import id_colour, outline_polygons_many

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation header: CDR, little endian
_U32, _STAMP, _F64 = struct.Struct("<I"), struct.Struct("<iI"), struct.Struct("<d")
# ObjectHypothesisWithPose.pose after its score: position 0, orientation (0, 0, 0, 1), covariance zeros
_POSE_UNSET = struct.pack("<7d", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0) + bytes(36 * 8)
_BOX5 = struct.Struct("<5d")  # bbox: centre x, y, theta, size_x, size_y
_INST_BOX = struct.Struct("<5fB")  # score, x1, y1, x2, y2, state
_INST_TAIL = struct.Struct("<3I")  # frames_seen, mask_height, mask_width
_TRACK_MID = struct.Struct("<fBB")  # score, state, visible
_TRACK_TAIL = struct.Struct("<4f3I")  # x1, y1, x2, y2, frames_seen, segments_since_seen, last_seen_frame
_COLOR = struct.Struct("<4d")
_POINT = struct.Struct("<2d")
_IMAGE_SEG = struct.Struct("<3IB")  # image_height, image_width, segment_index, keyframe
_3U32 = struct.Struct("<3I")


class Cdr:
    """An XCDR1 little-endian buffer; alignment counts from the end of the encapsulation header."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(CDR_LE)

    def align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += bytes(pad)

    def put(self, fmt: struct.Struct, *values: object, align: int = 4) -> None:
        self.align(align)
        self.buf += fmt.pack(*values)

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf += _U32.pack(v)

    def string(self, s: str) -> None:
        b = s.encode()
        self.align(4)
        self.buf += _U32.pack(len(b) + 1)
        self.buf += b
        self.buf.append(0)

    def stamp(self, stamp_ns: int) -> None:
        self.put(_STAMP, int(stamp_ns // 1_000_000_000), int(stamp_ns % 1_000_000_000))

    def header(self, stamp_ns: int, frame_id: str) -> None:
        self.stamp(stamp_ns)
        self.string(frame_id)

    def raw(self, data: bytes, align: int) -> None:
        self.align(align)
        self.buf += data

    def bytes(self) -> bytes:
        return bytes(self.buf)


def instances_cdr(r: FrameResult, encoded: dict[int, dict], state_code: dict) -> bytes:
    """aerotrack_msgs/InstanceArray (``MessageFactory.instances``); ``encoded``: global id → RLE."""
    c = Cdr()
    c.header(r.stamp, r.frame_id)
    c.put(_IMAGE_SEG, int(r.image_size[0]), int(r.image_size[1]), int(r.segment_index), bool(r.keyframe))
    c.u32(int(r.frame_index))
    c.u32(len(r.instances))
    for inst in r.instances:
        enc = encoded[inst.global_id]
        c.u32(int(inst.global_id))
        c.string(inst.label)
        x1, y1, x2, y2 = inst.box
        c.put(_INST_BOX, float(inst.score), float(x1), float(y1), float(x2), float(y2), state_code[inst.state])
        c.put(_INST_TAIL, int(inst.frames_seen), int(enc["size"][0]), int(enc["size"][1]))
        c.string(enc["counts"])
    return c.bytes()


def detections_cdr(r: FrameResult) -> bytes:
    """vision_msgs/Detection2DArray (``MessageFactory.detections``)."""
    c = Cdr()
    c.header(r.stamp, r.frame_id)
    c.u32(len(r.instances))
    for inst in r.instances:
        x1, y1, x2, y2 = (float(v) for v in inst.box)
        c.header(r.stamp, r.frame_id)
        c.u32(1)  # results: one hypothesis
        c.string(inst.label)
        c.put(_F64, float(inst.score), align=8)
        c.buf += _POSE_UNSET
        c.buf += _BOX5.pack((x1 + x2) / 2, (y1 + y2) / 2, 0.0, x2 - x1, y2 - y1)
        c.string(str(inst.global_id))
    return c.bytes()


def tracks_cdr(r: FrameResult, state_code: dict) -> bytes:
    """aerotrack_msgs/TrackArray (``MessageFactory.tracks``)."""
    c = Cdr()
    c.header(r.stamp, r.frame_id)
    c.put(_3U32, int(r.frame_index), int(r.segment_index), len(r.tracks))
    for tr in r.tracks:
        c.u32(int(tr.global_id))
        c.string(tr.label)
        c.put(_TRACK_MID, float(tr.score), state_code[tr.state], bool(tr.visible))
        x1, y1, x2, y2 = tr.box
        c.put(_TRACK_TAIL, float(x1), float(y1), float(x2), float(y2), int(tr.frames_seen),
              int(tr.segments_since_seen), int(tr.last_seen_frame))
    return c.bytes()


def annotations_cdr(r: FrameResult, epsilon: float, line_loop: int, thickness: float, font_size: float,
                    fill_alpha: float) -> bytes:
    """foxglove_msgs/ImageAnnotations (``MessageFactory.annotations``): every outline of the frame traced in
    one batch, each polygon's vertices written as one float64 array."""
    c = Cdr()
    c.stamp(r.stamp)
    stamp = bytes(c.buf[4:])
    c.u32(0)  # circles
    outlines = outline_polygons_many([inst.mask for inst in r.instances], epsilon)
    colours = [tuple(v / 255.0 for v in id_colour(inst.global_id)) for inst in r.instances]
    c.u32(sum(len(polys) for polys in outlines))
    buf = c.buf
    head = stamp + bytes([line_loop, 0, 0, 0])  # timestamp, type, padding to the points' length
    for polys, (cr, cg, cb) in zip(outlines, colours, strict=True):
        # after the points (8-aligned): outline_color, outline_colors = [] + padding to 8, fill_color, thickness,
        # metadata = [] — the same bytes for every outline of this instance
        tail = _COLOR.pack(cr, cg, cb, 1.0) + bytes(8) + _COLOR.pack(cr, cg, cb, fill_alpha) + _F64.pack(thickness) \
            + bytes(4)
        for poly in polys:  # each PointsAnnotation starts 4-aligned (the previous one ends with a uint32)
            buf += head
            buf += _U32.pack(len(poly))
            if (len(buf) - 4) % 8:
                buf += bytes(4)
            buf += np.ascontiguousarray(poly, "<f8").tobytes()
            buf += tail
    c.u32(len(r.instances))
    clear = _COLOR.pack(0.0, 0.0, 0.0, 0.6)
    for inst, (cr, cg, cb) in zip(r.instances, colours, strict=True):
        x1, y1, _, y2 = (float(v) for v in inst.box)
        c.raw(stamp, 4)
        c.put(_POINT, x1, y1 - 2.0 if y1 >= font_size + 2 else y2 + font_size, align=8)  # text's bottom-left
        c.string(f"#{inst.global_id} {inst.label}")
        c.put(_F64, font_size, align=8)
        c.buf += _COLOR.pack(cr, cg, cb, 1.0)
        c.buf += clear
        c.u32(0)  # metadata
    c.u32(0)  # metadata
    return c.bytes()
