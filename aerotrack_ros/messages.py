"""FrameResult → the node's output messages, as rosbags objects / CDR bytes.

One conversion for the offline replay (written to MCAP) and the live node (published as raw CDR
with rclpy, byte-identical to rclpy's own serialisation), so both emit exactly the same messages.
"""

from __future__ import annotations

import dataclasses
import sys
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
from rosbags.typesys.store import Typestore

from aerotrack_ros import rle
from aerotrack_ros.bag import jazzy_typestore, make_detections_msg, register_msgdefs
from aerotrack_ros.bag.names import (  # noqa: F401 - re-exported for callers of messages
    CAMERA_INFO_TYPE,
    COMPRESSED_TYPE,
    DETECTION_ARRAY_TYPE,
    DETECTION_TYPE,
    DIAGNOSTICS_TYPE,
    IMAGE_ANNOTATIONS_TYPE,
    IMAGE_TYPE,
    INSTANCE_TYPE,
    INSTANCES_TYPE,
    TRACK_TYPE,
    TRACKS_TYPE,
    VISION_DETECTIONS,
)
from aerotrack_ros.core.types import Detection, FrameResult, TrackState
from aerotrack_ros.msg_encode import annotations_cdr, detections_cdr, instances_cdr, tracks_cdr
from aerotrack_ros.overlay import id_colour, outline_polygons

# aerotrack_msgs/Instance STATE_* (an instance is NEW or ACTIVE; LOST kept for the wire's value) and
# aerotrack_msgs/Track STATE_* (NEW, ACTIVE, LOST share Instance's values)
STATE_CODE = {TrackState.NEW: 0, TrackState.ACTIVE: 1, TrackState.LOST: 2}
TRACK_STATE_CODE = {TrackState.NEW: 0, TrackState.ACTIVE: 1, TrackState.LOST: 2, TrackState.RECOVERED: 3,
                    TrackState.ENDED: 4}
LINE_LOOP = 2  # foxglove_msgs/PointsAnnotation.LINE_LOOP
OUTLINE_THICKNESS, FONT_SIZE, FILL_ALPHA = 2.0, 12.0, 0.2


def encode_instances(result: FrameResult) -> dict[int, dict]:
    """Global id → COCO RLE of each instance's mask (from its crop), once per frame, all in one batch."""
    return dict(zip((inst.global_id for inst in result.instances),
                    rle.encode_many([inst.mask for inst in result.instances]), strict=True))


def _ament_share_dir(package: str) -> Path | None:
    """``share/<package>`` of the first ament prefix holding it, or None (no ament_index_python / no index)."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except (LookupError, OSError, ValueError):  # not in the index; AMENT_PREFIX_PATH unset
        return None


def msg_dirs() -> list[Path]:
    """Where the project's .msg files may be, best first (existing directories only).

    The installed aerotrack_msgs package found through the ament index (a colcon install, a
    sourced workspace), then the venv prefix (``scripts/build_msgs.sh``), then the source tree.
    """
    candidates = []
    share = _ament_share_dir("aerotrack_msgs")
    if share is not None:
        candidates.append(share / "msg")
    candidates.append(Path(sys.prefix) / "share" / "aerotrack_msgs" / "msg")
    candidates.append(Path(__file__).resolve().parents[1] / "msg_defs" / "msg")
    return list(dict.fromkeys(p for p in candidates if p.is_dir()))


@lru_cache(maxsize=1)
def aerotrack_msgdefs() -> dict[str, str]:
    """``{"aerotrack_msgs/msg/Name": text}`` for every project message."""
    for d in msg_dirs():
        defs = {f"aerotrack_msgs/msg/{p.stem}": p.read_text() for p in sorted(d.glob("*.msg"))}
        if INSTANCES_TYPE in defs:
            return defs
    raise RuntimeError("aerotrack_msgs .msg files not found (looked in the ament index, "
                       f"{Path(sys.prefix) / 'share' / 'aerotrack_msgs'} and the source tree's msg_defs/msg)")


def typestore() -> Typestore:
    """ROS 2 Jazzy types + vision_msgs + foxglove_msgs + aerotrack_msgs."""
    store = jazzy_typestore()
    register_msgdefs(store, aerotrack_msgdefs())
    return store


class MessageFactory:
    """Builds the output messages of one stream with one typestore."""

    def __init__(self, store: Typestore | None = None) -> None:
        self.store = store or typestore()
        t = self.store.types
        self._Time = t["builtin_interfaces/msg/Time"]
        self._Header = t["std_msgs/msg/Header"]
        self._Image = t[IMAGE_TYPE]
        self._Instance = t[INSTANCE_TYPE]
        self._Array = t[INSTANCES_TYPE]
        self._DiagArray = t[DIAGNOSTICS_TYPE]
        self._DiagStatus = t["diagnostic_msgs/msg/DiagnosticStatus"]
        self._KeyValue = t["diagnostic_msgs/msg/KeyValue"]
        self._Track, self._TrackArray = t[TRACK_TYPE], t[TRACKS_TYPE]
        self._Compressed = t[COMPRESSED_TYPE]

    def _t(self, name: str) -> type:
        return self.store.types[name]

    def header(self, stamp_ns: int, frame_id: str) -> object:
        return self._Header(stamp=self._Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)),
                            frame_id=frame_id)

    def instances(self, r: FrameResult, encoded: dict[int, dict] | None = None) -> object:
        """InstanceArray; ``encoded`` may hold each global id's RLE when the caller has it already."""
        insts = []
        for inst in r.instances:
            enc = encoded[inst.global_id] if encoded and inst.global_id in encoded else rle.encode(inst.mask)
            x1, y1, x2, y2 = inst.box
            insts.append(self._Instance(
                global_id=int(inst.global_id), label=inst.label, score=float(inst.score),
                x1=float(x1), y1=float(y1), x2=float(x2), y2=float(y2),
                state=STATE_CODE[inst.state], frames_seen=int(inst.frames_seen),
                mask_height=int(enc["size"][0]), mask_width=int(enc["size"][1]), mask_counts=enc["counts"],
            ))
        return self._Array(
            header=self.header(r.stamp, r.frame_id), image_height=r.image_size[0], image_width=r.image_size[1],
            segment_index=int(r.segment_index), keyframe=bool(r.keyframe), frame_index=int(r.frame_index),
            instances=insts,
        )

    def image(self, arr: np.ndarray, encoding: str, stamp_ns: int, frame_id: str) -> object:
        h, w = arr.shape[:2]
        itemsize = arr.dtype.itemsize * (arr.shape[2] if arr.ndim == 3 else 1)
        data = np.ascontiguousarray(arr).reshape(-1).view(np.uint8)
        return self._Image(header=self.header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
                           is_bigendian=0, step=w * itemsize, data=data)

    def label_image(self, r: FrameResult) -> object:
        """mono16, pixel = global id (0 = background), header of the source image."""
        return self.image(r.label_image(), "mono16", r.stamp, r.frame_id)

    def compressed(self, arr_rgb: np.ndarray, quality: int, stamp_ns: int, frame_id: str) -> object:
        """sensor_msgs/CompressedImage, JPEG of an RGB image at ``quality`` (1-100)."""
        ok, enc = cv2.imencode(".jpg", cv2.cvtColor(arr_rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        if not ok:
            raise ValueError(f"OpenCV could not encode a {arr_rgb.shape} image as JPEG")
        return self._Compressed(header=self.header(stamp_ns, frame_id), format="jpeg", data=enc.reshape(-1))

    def detections(self, r: FrameResult) -> object:
        """vision_msgs/Detection2DArray: one Detection2D per instance, ``id`` = global id (decimal),
        ``results[0].hypothesis`` = (label, score), ``bbox`` = the mask's box (centre, size), pose unset."""
        return make_detections_msg(self.store, [Detection(i.box, i.label, i.score) for i in r.instances], r.stamp,
                                   r.frame_id, ids=[str(i.global_id) for i in r.instances])

    def tracks(self, r: FrameResult) -> object:
        """aerotrack_msgs/TrackArray: the frame's track lifecycle (``FrameResult.tracks``)."""
        out = []
        for tr in r.tracks:
            x1, y1, x2, y2 = tr.box
            out.append(self._Track(
                global_id=int(tr.global_id), label=tr.label, score=float(tr.score), state=TRACK_STATE_CODE[tr.state],
                visible=bool(tr.visible), x1=float(x1), y1=float(y1), x2=float(x2), y2=float(y2),
                frames_seen=int(tr.frames_seen), segments_since_seen=int(tr.segments_since_seen),
                last_seen_frame=int(tr.last_seen_frame)))
        return self._TrackArray(header=self.header(r.stamp, r.frame_id), frame_index=int(r.frame_index),
                                segment_index=int(r.segment_index), tracks=out)

    def annotations(self, r: FrameResult, epsilon: float = 0.5) -> object:
        """foxglove_msgs/ImageAnnotations for Foxglove's Image panel: per instance its mask outline (one
        LINE_LOOP per connected part, colour per id, lightly filled) and a ``#id label`` text above its
        box; stamped with the image's stamp (the panel pairs annotations and image by it)."""
        t = self._t
        stamp = self.header(r.stamp, "").stamp
        color, point = t("foxglove_msgs/msg/Color"), t("foxglove_msgs/msg/Point2")
        clear = color(r=0.0, g=0.0, b=0.0, a=0.6)
        points, texts = [], []
        for inst in r.instances:
            rgb = [c / 255.0 for c in id_colour(inst.global_id)]
            line, fill = color(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0), color(r=rgb[0], g=rgb[1], b=rgb[2], a=FILL_ALPHA)
            for poly in outline_polygons(inst.mask, epsilon):
                points.append(t("foxglove_msgs/msg/PointsAnnotation")(
                    timestamp=stamp, type=LINE_LOOP, points=[point(x=float(x), y=float(y)) for x, y in poly.tolist()],
                    outline_color=line, outline_colors=[], fill_color=fill, thickness=OUTLINE_THICKNESS, metadata=[]))
            x1, y1, _, y2 = (float(v) for v in inst.box)
            at = point(x=x1, y=y1 - 2.0 if y1 >= FONT_SIZE + 2 else y2 + FONT_SIZE)  # bottom-left of the text
            texts.append(t("foxglove_msgs/msg/TextAnnotation")(
                timestamp=stamp, position=at, text=f"#{inst.global_id} {inst.label}", font_size=FONT_SIZE,
                text_color=line, background_color=clear, metadata=[]))
        return t(IMAGE_ANNOTATIONS_TYPE)(timestamp=stamp, circles=[], points=points, texts=texts, metadata=[])

    def camera_info(self, msg: object, stamp_ns: int, frame_id: str) -> object:
        """A received sensor_msgs/CameraInfo with the image's header (stamp and frame_id)."""
        return dataclasses.replace(msg, header=self.header(stamp_ns, frame_id))  # type: ignore[type-var]

    def diagnostics(self, stamp_ns: int, name: str, level: int, message: str, values: dict[str, object],
                    hardware_id: str = "aerotrack") -> object:
        status = self._DiagStatus(
            level=int(level), name=name, message=message, hardware_id=hardware_id,
            values=[self._KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        return self._DiagArray(header=self.header(stamp_ns, ""), status=[status])

    def serialize(self, msg: object, msgtype: str) -> bytes:
        return bytes(self.store.serialize_cdr(msg, msgtype))

    # -- the per-frame messages as CDR bytes, written directly (aerotrack_ros.msg_encode): the same bytes as
    # ``serialize`` of the builders above, without building message objects (what the frame path emits)
    def instances_cdr(self, r: FrameResult, encoded: dict[int, dict] | None = None) -> bytes:
        enc = encoded if encoded is not None and all(i.global_id in encoded for i in r.instances) else None
        return instances_cdr(r, enc if enc is not None else encode_instances(r), STATE_CODE)

    def detections_cdr(self, r: FrameResult) -> bytes:
        return detections_cdr(r)

    def tracks_cdr(self, r: FrameResult) -> bytes:
        return tracks_cdr(r, TRACK_STATE_CODE)

    def annotations_cdr(self, r: FrameResult, epsilon: float = 0.5) -> bytes:
        return annotations_cdr(r, epsilon, LINE_LOOP, OUTLINE_THICKNESS, FONT_SIZE, FILL_ALPHA)
