"""Recorded type names ↔ installed rclpy message classes; CDR header peeking."""

from __future__ import annotations

import importlib
import struct

from aerotrack_ros.bag import VISION_MSGS
from aerotrack_ros.bag.names import AEROTRACK_DETECTIONS, VISION_DETECTIONS

LABEL_INFO_TYPE = "vision_msgs/msg/LabelInfo"


def rclpy_class(msgtype: str) -> type | None:
    """``pkg/msg/Name`` → the rclpy class, or None when that interface package is not installed.

    rclpy can only create a publisher or subscription (raw ones too) for a type whose typesupport
    library is installed; there is no dynamic typesupport in Jazzy's rclpy.
    """
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        return None
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError):
        return None


def vision_msgs_installed() -> bool:
    return rclpy_class(VISION_DETECTIONS) is not None


def cdr_stamp_ns(data: bytes) -> int | None:
    """Stamp of a message whose first field is ``std_msgs/Header`` (sec int32, nanosec uint32), from CDR."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nsec


__all__ = ["AEROTRACK_DETECTIONS", "LABEL_INFO_TYPE", "VISION_DETECTIONS", "VISION_MSGS", "cdr_stamp_ns", "rclpy_class",
           "vision_msgs_installed"]
