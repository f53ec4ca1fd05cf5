"""FrameResult → the node's output messages, as rosbags objects / CDR bytes.

One conversion for the offline replay (written to MCAP) and the live node (published as raw CDR
with rclpy, byte-identical to rclpy's own serialisation), so both emit exactly the same messages.
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
from rosbags.typesys.store import Typestore

from aerotrack_ros import rle
from aerotrack_ros.bag import jazzy_typestore, register_msgdefs
from aerotrack_ros.bag.names import (  # noqa: F401 - re-exported for callers of messages
    DETECTION_ARRAY_TYPE,
    DETECTION_TYPE,
    DIAGNOSTICS_TYPE,
    IMAGE_TYPE,
    INSTANCE_TYPE,
    INSTANCES_TYPE,
)
from aerotrack_ros.core.types import FrameResult, LifecycleState

STATE_CODE = {LifecycleState.NEW: 0, LifecycleState.ACTIVE: 1, LifecycleState.LOST: 2}


def encode_instances(result: FrameResult) -> dict[int, dict]:
    """Global id → COCO RLE of each instance's mask (from its crop), once per frame."""
    return {inst.global_id: rle.encode(inst.mask) for inst in result.instances}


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
    """ROS 2 Jazzy types + vision_msgs + aerotrack_msgs."""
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

    def diagnostics(self, stamp_ns: int, name: str, level: int, message: str, values: dict[str, object],
                    hardware_id: str = "aerotrack") -> object:
        status = self._DiagStatus(
            level=int(level), name=name, message=message, hardware_id=hardware_id,
            values=[self._KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        return self._DiagArray(header=self.header(stamp_ns, ""), status=[status])

    def serialize(self, msg: object, msgtype: str) -> bytes:
        return bytes(self.store.serialize_cdr(msg, msgtype))
