"""MCAP / rosbag2 bags without rosbag2: writer, reader and message conversions."""

from .convert import (
    COMPRESSED_TYPE,
    DETECTIONS_TYPE,
    IMAGE_TYPE,
    STRING_TYPE,
    detections_from_msg,
    image_to_rgb,
    make_compressed_msg,
    make_detections_msg,
    make_image_msg,
    make_string_msg,
    stamp_to_ns,
)
from .errors import BagError
from .msgdefs import VISION_MSGS, jazzy_typestore, register_msgdefs
from .reader import BagMessage, BagReader, TopicInfo, open_bag
from .writer import BagWriter

__all__ = [
    "COMPRESSED_TYPE", "DETECTIONS_TYPE", "IMAGE_TYPE", "STRING_TYPE", "VISION_MSGS",
    "BagError", "BagMessage", "BagReader", "BagWriter", "TopicInfo",
    "detections_from_msg", "image_to_rgb", "jazzy_typestore", "make_compressed_msg", "make_detections_msg",
    "make_image_msg", "make_string_msg", "open_bag", "register_msgdefs", "stamp_to_ns",
]
