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

# the params file and the Foxglove layout (config/foxglove_ground_station.json, docs/node.md)
install(DIRECTORY config/ DESTINATION share/${PROJECT_NAME}/config FILES_MATCHING PATTERN "*.yaml" PATTERN "*.json")
install(DIRECTORY launch/ DESTINATION share/${PROJECT_NAME}/launch FILES_MATCHING PATTERN "*.py")

# `colcon test` (then `colcon test-result --verbose`): a declared fast subset of test/, run against this
# package's install space (the installed aerotrack_ros and aerotrack_msgs; no model, no network, seconds).
# The rest of the suite (ROS over DDS, replays, test_colcon itself: minutes) runs with pytest (docs/install.md).
if(BUILD_TESTING)
  find_package(ament_cmake_pytest REQUIRED)
  set(AEROTRACK_COLCON_TESTS test_config test_lia test_msgs_build test_results)
  foreach(name ${AEROTRACK_COLCON_TESTS})
    ament_add_pytest_test(${name} "${CMAKE_CURRENT_SOURCE_DIR}/test/${name}.py"
      TIMEOUT 300
      APPEND_ENV
        "PYTHONPATH=${CMAKE_INSTALL_PREFIX}/${PYTHON_INSTALL_DIR}"
        "AMENT_PREFIX_PATH=${CMAKE_INSTALL_PREFIX}"
      APPEND_LIBRARY_DIRS "${CMAKE_INSTALL_PREFIX}/lib")
  endforeach()
endif()

ament_package()
