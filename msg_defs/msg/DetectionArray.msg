# Detections computed on one image; header.stamp equals that image's stamp.

std_msgs/Header header
Detection[] detections
