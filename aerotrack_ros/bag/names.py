"""The one table of ROS message type names the project reads and writes."""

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
