<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aerotrack_ros</name>
  <version>0.1.0</version>
  <description>
    Streaming open-vocabulary video instance segmentation and tracking for UAV video (AeroTrack):
    a Recognizer every keyframe_interval frames, a promptable video Segmenter reset per segment,
    and Lifecycle-aware Instance Association (LIA) for global ids. Its build (CMakeLists.txt) also
    builds and installs the aerotrack_msgs interface package from msg_defs/.
  </description>
  <maintainer email="maintainers@aerotrack-ros.org">AeroTrack maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>

  <!-- aerotrack_msgs (msg_defs/package.xml), built by this package: its dependencies are ours.
       It is not a dependency key here, since no package of that name can be found beside this one
       (packages cannot be nested). -->
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>

  <!-- ROS packages the Python code imports -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- vision_msgs/Detection2DArray input when installed (docs/node.md) -->
  <exec_depend>vision_msgs</exec_depend>
  <!-- foxglove_msgs/ImageAnnotations output ~/annotations when installed (docs/node.md) -->
  <exec_depend>foxglove_msgs</exec_depend>

  <!-- Python libraries: rosdep keys (apt packages; *-pip and mcap-ros2-support install with pip).
       pycocotools has no rosdep key: pip install it (docs/install.md). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-pymap3d</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>ament_cmake_pytest</test_depend>
  <test_depend>python3-pytest</test_depend>

  <!-- it provides interfaces (aerotrack_msgs), like any rosidl interface package -->
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
