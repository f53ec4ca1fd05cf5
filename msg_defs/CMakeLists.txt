# Built on its own into the venv by scripts/build_msgs.sh (pip route), and as a subdirectory of the
# repository root's CMakeLists.txt in a colcon workspace (colcon does not discover nested packages).
cmake_minimum_required(VERSION 3.16)
project(aerotrack_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Instance.msg"
  "msg/InstanceArray.msg"
  "msg/Detection.msg"
  "msg/DetectionArray.msg"
  "msg/Track.msg"
  "msg/TrackArray.msg"
  "msg/GeoTrack.msg"
  "msg/GeoTrackArray.msg"
  "srv/SetQuery.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
