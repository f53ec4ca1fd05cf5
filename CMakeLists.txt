# colcon / ament build of this repository: the aerotrack_ros package (this directory) and the
# aerotrack_msgs interface package (msg_defs/), both installed into this package's prefix.
#
# Why one build for two packages: colcon (and rosdep, through catkin_pkg) never look for packages
# below a directory that is a package, so msg_defs/ inside this package is never discovered on its
# own (ROS packages cannot be nested). Adding msg_defs/ as a CMake subdirectory builds it in the
# same `colcon build` as a complete ament package: its own share/aerotrack_msgs (package.xml,
# .msg/.srv, CMake config for find_package), ament index entries and Python module.
# pip installs (scripts/setup.sh) use setup.py instead and build msg_defs/ with scripts/build_msgs.sh.
cmake_minimum_required(VERSION 3.16)
project(aerotrack_ros)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)

add_subdirectory(msg_defs)

# The Python package and its console scripts (entry points in setup.cfg), where
# `ros2 run aerotrack_ros <script>` looks: lib/aerotrack_ros.
ament_python_install_package(${PROJECT_NAME} SCRIPTS_DESTINATION lib/${PROJECT_NAME})

install(DIRECTORY config/ DESTINATION share/${PROJECT_NAME}/config FILES_MATCHING PATTERN "*.yaml")
install(DIRECTORY launch/ DESTINATION share/${PROJECT_NAME}/launch FILES_MATCHING PATTERN "*.py")

ament_package()
