"""The one table of ROS message type names the project reads and writes, and the one rule naming the
files beside a bag (its ground truth)."""

from pathlib import Path

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_TYPE)
STRING_TYPE = "std_msgs/msg/String"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
DETECTIONS_TYPE = VISION_DETECTIONS = "vision_msgs/msg/Detection2DArray"
AEROTRACK_DETECTIONS = DETECTION_ARRAY_TYPE = "aerotrack_msgs/msg/DetectionArray"
DETECTION_TYPE = "aerotrack_msgs/msg/Detection"
INSTANCES_TYPE = "aerotrack_msgs/msg/InstanceArray"
INSTANCE_TYPE = "aerotrack_msgs/msg/Instance"
TRACK_TYPE = "aerotrack_msgs/msg/Track"
TRACKS_TYPE = "aerotrack_msgs/msg/TrackArray"
IMAGE_ANNOTATIONS_TYPE = "foxglove_msgs/msg/ImageAnnotations"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
GEO_TRACKS_TYPE = "aerotrack_msgs/msg/GeoTrackArray"
GEO_TRACK_TYPE = "aerotrack_msgs/msg/GeoTrack"
GEOJSON_TYPE = "foxglove_msgs/msg/GeoJSON"
NAVSATFIX_TYPE = "sensor_msgs/msg/NavSatFix"
IMU_TYPE = "sensor_msgs/msg/Imu"
POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
QUATERNION_STAMPED_TYPE = "geometry_msgs/msg/QuaternionStamped"
RANGE_TYPE = "sensor_msgs/msg/Range"


GT_SUFFIX = ".gt.json"


def bag_stem(bag: str | Path) -> str:
    """A bag's name without ``.mcap`` (a rosbag2 directory: its name): ``bags/x.mcap`` and ``bags/x`` → ``x``."""
    return Path(bag).name.removesuffix(".mcap")


def gt_beside(bag: str | Path) -> Path:
    """The YouTube-VIS ground truth beside a bag: ``bags/x.mcap`` / rosbag2 ``bags/x`` → ``bags/x.gt.json``."""
    return Path(bag).with_name(bag_stem(bag) + GT_SUFFIX)


def stem_of_gt(gt: str | Path) -> str:
    """The bag name a GT file stands for: ``x.gt.json`` (or ``x.json``) → ``x``; the inverse of :func:`gt_beside`."""
    return Path(gt).name.removesuffix(".json").removesuffix(".gt")
