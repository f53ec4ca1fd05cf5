"""The live ROS 2 side: the ``aerotrack`` node and the ros2-CLI stand-ins (play, record)."""
