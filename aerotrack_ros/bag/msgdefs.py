"""Message definitions registered from text (vision_msgs is not installable from pip for Jazzy).

The vision_msgs texts are those of vision_msgs 4.x (ROS 2 Jazzy), field for field.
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
    """A fresh ROS 2 Jazzy typestore with vision_msgs registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    register_msgdefs(store, VISION_MSGS)
    return store
