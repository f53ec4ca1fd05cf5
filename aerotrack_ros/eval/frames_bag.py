"""An image folder as a bag replay can run: one image message per file, stamps ``START + i / fps``.

JPEG and PNG files go in unchanged as ``sensor_msgs/CompressedImage`` on ``TOPIC/compressed``
(replay decodes the same bytes a reader of the file would, and the bag stays small); other formats
are decoded and written as raw ``sensor_msgs/Image`` rgb8 on ``TOPIC``. No detections are written.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from aerotrack_ros.bag import COMPRESSED_TYPE, IMAGE_TYPE, BagWriter, make_image_msg
from aerotrack_ros.outputs import atomic

START_NS = 1_700_000_000_000_000_000
_COMPRESSED = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png"}


def _header(ts: object, stamp_ns: int, frame_id: str) -> object:
    t = ts.types  # type: ignore[attr-defined]
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000,
                                                                          nanosec=stamp_ns % 1_000_000_000),
                                    frame_id=frame_id)


def images_to_bag(images: list[Path], out: Path, topic: str, fps: float = 30.0,
                  size: tuple[int, int] | None = None, frame_id: str = "camera") -> str:
    """Write ``images`` (in order) to the bare MCAP ``out``; returns the image topic written.

    ``size`` (width, height): every image must have it (checked on the first one; a decoder error or
    another size of a later frame is reported by replay for that frame). ValueError on bad input.
    """
    if not images:
        raise ValueError("no images")
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    first = cv2.imread(str(images[0]), cv2.IMREAD_COLOR)
    if first is None:
        raise ValueError(f"cannot read image {images[0]}")
    if size is not None and (first.shape[1], first.shape[0]) != tuple(size):
        raise ValueError(f"image {images[0]} is {first.shape[1]}x{first.shape[0]}, the GT video is "
                         f"{size[0]}x{size[1]}")
    compressed = all(p.suffix.lower() in _COMPRESSED for p in images)
    name = topic.rstrip("/") + "/compressed" if compressed else topic
    with atomic(out) as tmp, BagWriter(tmp, compression="none" if compressed else "zstd") as writer:
        ts = writer.typestore
        writer.add_topic(name, COMPRESSED_TYPE if compressed else IMAGE_TYPE)
        for i, p in enumerate(images):
            stamp = START_NS + round(i * 1e9 / fps)
            if compressed:
                data = np.frombuffer(p.read_bytes(), dtype=np.uint8)
                msg = ts.types[COMPRESSED_TYPE](header=_header(ts, stamp, frame_id),
                                                format=_COMPRESSED[p.suffix.lower()], data=data)
            else:
                bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
                if bgr is None:
                    raise ValueError(f"cannot read image {p}")
                msg = make_image_msg(ts, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), stamp, frame_id)
            writer.write(name, stamp, msg)
    return name
