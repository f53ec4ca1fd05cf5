<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aerotrack_ros</name>
  <version>0.1.0</version>
  <description>
    Streaming open-vocabulary video instance segmentation and tracking for UAV video (AeroTrack):
    a Recognizer every keyframe_interval frames, a promptable video Segmenter reset per segment,
    and Lifecycle-aware Instance Association (LIA) for global ids.
  </description>
  <maintainer email="maintainers@aerotrack-ros.org">AeroTrack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>aerotrack_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pycocotools, mcap, mcap-ros2-support, rosbags, trackeval: pip, see requirements.txt -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
