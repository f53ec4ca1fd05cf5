"""Message definitions registered from text (vision_msgs and foxglove_msgs are not installable from pip).

The vision_msgs texts are those of vision_msgs 4.x (ROS 2 Jazzy), field for field; the foxglove_msgs
texts are foxglove_msgs 3.4.3's (ROS 2 Jazzy release), verbatim.
"""

from __future__ import annotations

from collections.abc import Mapping

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

VISION_MSGS: dict[str, str] = {
    "vision_msgs/msg/Point2D": """\
# Represents a 2D point in pixel coordinates.
# XY matches the sensor_msgs/Image convention: X is positive right, and Y is positive down.

float64 x
float64 y
""",
    "vision_msgs/msg/Pose2D": """\
# Represents a 2D pose (coordinates and a radian rotation). Rotation is positive counterclockwise.

vision_msgs/Point2D position
float64 theta
""",
    "vision_msgs/msg/BoundingBox2D": """\
# A 2D bounding box that can be rotated about its center.
# All dimensions are in pixels, but represented using floating-point
#   values to allow sub-pixel precision. If an exact pixel crop is required
#   for a rotated bounding box, it can be calculated using Bresenham's line
#   algorithm.

# The 2D position (in pixels) and orientation of the bounding box center.
vision_msgs/Pose2D center

# The total size (in pixels) of the bounding box surrounding the object relative
#   to the pose of its center.
float64 size_x
float64 size_y
""",
    "vision_msgs/msg/ObjectHypothesis": """\
# An object hypothesis that contains no pose information.
# If you would like to define an array of ObjectHypothesis messages,
#   please see the Classification message type.

# The unique ID of the object class. To get additional information about
#   this ID, such as its human-readable class name, listeners should perform a
#   lookup in a metadata database. See vision_msgs/VisionInfo.msg for more detail.
string class_id

# The probability or confidence value of the detected object. By convention,
#   this value should lie in the range [0-1].
float64 score
""",
    "vision_msgs/msg/ObjectHypothesisWithPose": """\
# An object hypothesis that contains pose information.
# If you would like to define an array of ObjectHypothesisWithPose messages,
#   please see the Detection2D or Detection3D message types.

# The object hypothesis (ID and score).
vision_msgs/ObjectHypothesis hypothesis

# The 6D pose of the object hypothesis. This pose should be
#   defined as the pose of some fixed reference point on the object, such as
#   the geometric center of the bounding box, the center of mass of the
#   object or the origin of a reference mesh of the object.
# Note that this pose is not stamped; frame information can be defined by
#   parent messages.
# Also note that different classes predicted for the same input data may have
#   different predicted 6D poses.
geometry_msgs/PoseWithCovariance pose
""",
    "vision_msgs/msg/Detection2D": """\
# Defines a 2D detection result.
#
# This is similar to a 2D classification, but includes position information,
#   allowing a classification result for a specific crop or image point to
#   to be located in the larger image.

std_msgs/Header header

# Class probabilities
ObjectHypothesisWithPose[] results

# 2D bounding box surrounding the object.
BoundingBox2D bbox

# ID used for consistency across multiple detection messages. Detections
# of the same object in different detection messages should have the same id.
# This field may be empty.
string id
""",
    "vision_msgs/msg/Detection2DArray": """\
# A list of 2D detections, for a multi-object 2D detector.

std_msgs/Header header

# A list of the detected proposals. A multi-proposal detector might generate
#   this list with many candidate detections generated from a single input.
Detection2D[] detections
""",
    # the class-id → name map of a detector (recognizer.label_info_topic), vision_msgs 4.1.1
    "vision_msgs/msg/VisionClass": """\
# A key value pair that maps an integer class_id to a string class label
#   in computer vision systems.

# The int value that identifies the class.
# Elements identified with 65535, the maximum uint16 value are assumed
#   to belong to the "UNLABELED" class. For vision pipelines using less
#   than 255 classes the "UNLABELED" is the maximum value in the uint8
#   range.
uint16 class_id

# The name of the class represented by the class_id
string class_name
""",
    "vision_msgs/msg/LabelInfo": """\
# Provides meta-information about a visual pipeline.
#
# This message serves a similar purpose to sensor_msgs/CameraInfo, but instead
#   of being tied to hardware, it represents information about a specific
#   computer vision pipeline. This information stays constant (or relatively
#   constant) over time, and so it is wasteful to send it with each individual
#   result. By listening to these messages, subscribers will receive
#   the context in which published vision messages are to be interpreted.
# Each vision pipeline should publish its LabelInfo messages to its own topic,
#   in a manner similar to CameraInfo.
# This message is meant to allow converting data from vision pipelines that
#   return id based classifications back to human readable string class names.

# Used for sequencing
std_msgs/Header header

# An array of uint16 keys and string values containing the association
#   between class identifiers and their names. According to the amount
#   of classes and the datatype used to store their ids internally, the
#   maxiumum class id allowed (65535 for uint16 and 255 for uint8) belongs to
#   the "UNLABELED" class.
vision_msgs/VisionClass[] class_map

# The value between 0-1 used as confidence threshold for the inference.
float32 threshold
""",
}


# foxglove_msgs 3.4.3 (the ROS 2 Jazzy release, ros2-gbp/foxglove_bridge-release tag
# release/jazzy/foxglove_msgs/3.4.3-1, generated by foxglove/foxglove-sdk ros-v3.4.3; MIT licence,
# Copyright (c) Foxglove Technologies Inc): the texts of the messages ImageAnnotations uses and GeoJSON
# (~/tracks/geojson for the Map panel), verbatim.
# foxglove_msgs has no pip wheel; scripts/gen_vision_msgs.py builds this subset for rclpy.
FOXGLOVE_MSGS: dict[str, str] = {
    "foxglove_msgs/msg/Point2": """\
# foxglove_msgs/msg/Point2
# A point representing a position in 2D space

# Generated by https://github.com/foxglove/foxglove-sdk

# x coordinate position
float64 x

# y coordinate position
float64 y
""",
    "foxglove_msgs/msg/Color": """\
# foxglove_msgs/msg/Color
# A color in RGBA format

# Generated by https://github.com/foxglove/foxglove-sdk

# Red value between 0 and 1
float64 r

# Green value between 0 and 1
float64 g

# Blue value between 0 and 1
float64 b

# Alpha value between 0 and 1
float64 a
""",
    "foxglove_msgs/msg/KeyValuePair": """\
# foxglove_msgs/msg/KeyValuePair
# A key with its associated value

# Generated by https://github.com/foxglove/foxglove-sdk

# Key
string key

# Value
string value
""",
    "foxglove_msgs/msg/CircleAnnotation": """\
# foxglove_msgs/msg/CircleAnnotation
# A circle annotation on a 2D image

# Generated by https://github.com/foxglove/foxglove-sdk

# Timestamp of circle
builtin_interfaces/Time timestamp

# Center of the circle in 2D image coordinates (pixels).
# The coordinate uses the top-left corner of the top-left pixel of the image as the origin.
foxglove_msgs/Point2 position

# Circle diameter in pixels
float64 diameter

# Line thickness in pixels
float64 thickness

# Fill color
foxglove_msgs/Color fill_color

# Outline color
foxglove_msgs/Color outline_color

# Additional user-provided metadata associated with this annotation. Keys must be unique.
foxglove_msgs/KeyValuePair[] metadata
""",
    "foxglove_msgs/msg/PointsAnnotation": """\
# foxglove_msgs/msg/PointsAnnotation
# An array of points on a 2D image

# Generated by https://github.com/foxglove/foxglove-sdk

# Timestamp of annotation
builtin_interfaces/Time timestamp

# Unknown points annotation type
uint8 UNKNOWN=0

# Individual points: 0, 1, 2, ...
uint8 POINTS=1

# Closed polygon: 0-1, 1-2, ..., (n-1)-n, n-0
uint8 LINE_LOOP=2

# Connected line segments: 0-1, 1-2, ..., (n-1)-n
uint8 LINE_STRIP=3

# Individual line segments: 0-1, 2-3, 4-5, ...
uint8 LINE_LIST=4

# Type of points annotation to draw
uint8 type

# Points in 2D image coordinates (pixels).
# These coordinates use the top-left corner of the top-left pixel of the image as the origin.
foxglove_msgs/Point2[] points

# Outline color
foxglove_msgs/Color outline_color

# Per-point colors, if `type` is `POINTS`, or per-segment stroke colors, if `type` is `LINE_LIST`, `LINE_STRIP` or `LINE_LOOP`.
foxglove_msgs/Color[] outline_colors

# Fill color
foxglove_msgs/Color fill_color

# Stroke thickness in pixels
float64 thickness

# Additional user-provided metadata associated with this annotation. Keys must be unique.
foxglove_msgs/KeyValuePair[] metadata
""",
    "foxglove_msgs/msg/TextAnnotation": """\
# foxglove_msgs/msg/TextAnnotation
# A text label on a 2D image

# Generated by https://github.com/foxglove/foxglove-sdk

# Timestamp of annotation
builtin_interfaces/Time timestamp

# Bottom-left origin of the text label in 2D image coordinates (pixels).
# The coordinate uses the top-left corner of the top-left pixel of the image as the origin.
foxglove_msgs/Point2 position

# Text to display
string text

# Font size in pixels
float64 font_size

# Text color
foxglove_msgs/Color text_color

# Background fill color
foxglove_msgs/Color background_color

# Additional user-provided metadata associated with this annotation. Keys must be unique.
foxglove_msgs/KeyValuePair[] metadata
""",
    "foxglove_msgs/msg/GeoJSON": """\
# foxglove_msgs/msg/GeoJSON
# GeoJSON data for annotating maps

# Generated by https://github.com/foxglove/foxglove-sdk

# GeoJSON data encoded as a UTF-8 string
string geojson
""",
    "foxglove_msgs/msg/ImageAnnotations": """\
# foxglove_msgs/msg/ImageAnnotations
# Array of annotations for a 2D image

# Generated by https://github.com/foxglove/foxglove-sdk

# Timestamp of the image annotations. When set, individual annotation timestamps will be ignored.
builtin_interfaces/Time timestamp

# Circle annotations
foxglove_msgs/CircleAnnotation[] circles

# Points annotations
foxglove_msgs/PointsAnnotation[] points

# Text annotations
foxglove_msgs/TextAnnotation[] texts

# Additional user-provided metadata associated with the image annotations. Keys must be unique within this object. Per-annotation metadata takes precedence over these values.
foxglove_msgs/KeyValuePair[] metadata
""",
}


def register_msgdefs(typestore: Typestore, defs: Mapping[str, str]) -> None:
    """Register ``{msgtype: .msg text}`` into ``typestore`` (types already present are kept)."""
    types: dict = {}
    for name, text in defs.items():
        if name in typestore.fielddefs:
            continue
        try:
            types.update(get_types_from_msg(text, name))
        except Exception as err:  # noqa: BLE001 - rosbags raises its own parser errors
            raise ValueError(f"message definition of {name!r} does not parse: {err}") from None
    types = {k: v for k, v in types.items() if k not in typestore.fielddefs}
    if types:
        typestore.register(types)


def jazzy_typestore() -> Typestore:
    """A fresh ROS 2 Jazzy typestore with vision_msgs and foxglove_msgs (the subsets above) registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    register_msgdefs(store, VISION_MSGS)
    register_msgdefs(store, FOXGLOVE_MSGS)
    return store
