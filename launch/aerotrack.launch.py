"""Launch the AeroTrack lifecycle node (needs launch_ros: a sourced ROS 2 Jazzy install, not the pip wheels).

    ros2 launch aerotrack_ros aerotrack.launch.py query:="car, person"
    ros2 launch aerotrack_ros aerotrack.launch.py namespace:=uav1 params_file:=/path/to/fleet.yaml
    ros2 launch aerotrack_ros aerotrack.launch.py use_sim_time:=true      # with `ros2 bag play --clock`
    ros2 launch aerotrack_ros aerotrack.launch.py managed:=true           # then `ros2 lifecycle set ...`
    ros2 launch aerotrack_ros aerotrack.launch.py image:=/front/image_raw detections:=/yolo/detections \
        camera_info:=/front/camera_info log_level:=debug                  # remap the inputs (as yolo_bringup)

The params file is the base; an argument overrides the file's value only when it is given
(``query:=...``); left out, the file's value (or the node's default) stays. Topics are relative
(``camera/image_raw``, ``detections``, ``~/query``), so ``namespace:=uav1`` gives a drone's own
``/uav1/camera/image_raw`` → ``/uav1/aerotrack/instances``. ``image`` / ``detections`` / ``camera_info``
remap the node's input names (``camera/image_raw``, ``detections``, ``camera/camera_info``) to a camera's
or detector's own topics; ``image`` is the image_transport base topic (``image_transport:=compressed`` reads
``<image>/compressed``). ``log_level`` is the node's ``--log-level``.

Without launch_ros (pip set-up) run the same node directly:
    .venv/bin/aerotrack-node --ros-args --params-file config/aerotrack.yaml -r __ns:=/uav1 -p query:="car, person"
"""

from __future__ import annotations

import os
from typing import Any

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode

from launch import LaunchDescription

# launch argument → node parameter; each overrides the params file only when given (not '')
OVERRIDES: dict[str, tuple[str, str]] = {
    "query": ("query", "comma-separated phrases, e.g. 'car, person'"),
    "image_topic": ("image_topic", "input images (relative: under the namespace)"),
    "detections_topic": ("recognizer.detections_topic", "external detector output (relative: under the namespace)"),
    "recognizer": ("recognizer.backend", "detections | grounding_dino | owlv2 | sam3 | yolo_world"),
    "keyframe_interval": ("keyframe_interval", "Δ: frames between Recognizer runs"),
    "hardware_id": ("hardware_id", "diagnostics hardware_id"),
    "use_sim_time": ("use_sim_time", "true: the node's clock follows /clock (ros2 bag play --clock)"),
}
NOT_GIVEN = ""
# launch argument → the node's default input name it remaps (each applies only when given)
REMAPS: dict[str, tuple[str, str]] = {
    "image": ("camera/image_raw", "image topic (image_transport base) to read, e.g. /front/image_raw"),
    "detections": ("detections", "detector output (vision_msgs/Detection2DArray) to read, e.g. /yolo/detections"),
    "camera_info": ("camera/camera_info", "CameraInfo topic to read, e.g. /front/camera_info"),
}
LOG_LEVELS = ("debug", "info", "warn", "error", "fatal")


def _default_params_file() -> str:
    try:
        return os.path.join(get_package_share_directory("aerotrack_ros"), "config", "aerotrack.yaml")
    except (PackageNotFoundError, OSError):  # a source checkout (OSError: no AMENT_PREFIX_PATH at all)
        return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "aerotrack.yaml")


def node_parameters(given: dict[str, str]) -> dict[str, str]:
    """The launch arguments that were given (not '') → node parameter name: value.

    Values stay strings: launch_ros reads each as YAML (``7`` → int, ``true`` → bool), as ``-p`` does.
    """
    params = {OVERRIDES[k][0]: v for k, v in given.items() if k in OVERRIDES and v != NOT_GIVEN}
    managed = given.get("managed", "false").strip().lower()
    if managed not in ("true", "false"):
        raise ValueError(f"launch argument managed must be true or false, got {given['managed']!r}")
    if managed == "true":
        params["auto_start"] = "false"
    return params


def remappings(given: dict[str, str]) -> list[tuple[str, str]]:
    """The remapping arguments that were given (not '') → (the node's input name, the topic it reads)."""
    return [(REMAPS[k][0], v) for k, v in given.items() if k in REMAPS and v != NOT_GIVEN]


def ros_arguments(given: dict[str, str]) -> list[str]:
    level = given.get("log_level", "info").strip().lower()
    if level not in LOG_LEVELS:
        raise ValueError(f"launch argument log_level must be one of {', '.join(LOG_LEVELS)}, got {level!r}")
    return ["--log-level", level]


def _launch_node(context: Any, *args: Any, **kwargs: Any) -> list:  # OpaqueFunction signature
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    given = {name: arg(name) for name in (*OVERRIDES, *REMAPS, "managed", "log_level")}
    overrides = node_parameters(given)
    params: list = [arg("params_file")] + ([overrides] if overrides else [])
    return [LifecycleNode(package="aerotrack_ros", executable="aerotrack-node", name="aerotrack",
                          namespace=arg("namespace"), output="screen", emulate_tty=True, parameters=params,
                          remappings=remappings(given), ros_arguments=ros_arguments(given))]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=_default_params_file(),
                              description="ROS 2 params YAML (the base; arguments given override it)"),
        DeclareLaunchArgument("namespace", default_value="", description="node namespace, e.g. uav1 (a fleet)"),
        DeclareLaunchArgument("managed", default_value="false",
                              description="true: auto_start:=false, configure/activate with `ros2 lifecycle set`"),
        DeclareLaunchArgument("log_level", default_value="info", description=" | ".join(LOG_LEVELS)),
        *[DeclareLaunchArgument(name, default_value=NOT_GIVEN, description=f"{param}: {doc} ('' = from the file)")
          for name, (param, doc) in OVERRIDES.items()],
        *[DeclareLaunchArgument(name, default_value=NOT_GIVEN, description=f"remaps {frm}: {doc} ('' = no remap)")
          for name, (frm, doc) in REMAPS.items()],
        OpaqueFunction(function=_launch_node),
    ])
