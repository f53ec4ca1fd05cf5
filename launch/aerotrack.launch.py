"""Launch the AeroTrack node (needs launch_ros: a sourced ROS 2 Jazzy install, not the pip wheels).

    ros2 launch aerotrack_ros aerotrack.launch.py query:="car, person" image_topic:=/camera/image_raw
    ros2 launch aerotrack_ros aerotrack.launch.py params_file:=/path/to/aerotrack.yaml

Without launch_ros (pip set-up) run the same node directly:
    .venv/bin/aerotrack-node --ros-args --params-file config/aerotrack.yaml -p query:="car, person"
"""

from __future__ import annotations

import os

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import (
    EqualsSubstitution,
    LaunchConfiguration,
    NotEqualsSubstitution,
    PythonExpression,
)
from launch_ros.actions import Node

from launch import LaunchDescription


def _default_params_file() -> str:
    try:
        return os.path.join(get_package_share_directory("aerotrack_ros"), "config", "aerotrack.yaml")
    except PackageNotFoundError:  # running from a source checkout
        return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "aerotrack.yaml")


def generate_launch_description() -> LaunchDescription:
    args = [
        DeclareLaunchArgument("params_file", default_value=_default_params_file(), description="ROS 2 params YAML"),
        DeclareLaunchArgument("query", default_value="", description="comma-separated phrases ('' = from the file)"),
        DeclareLaunchArgument("image_topic", default_value="/camera/image_raw", description="input images"),
        DeclareLaunchArgument("namespace", default_value="", description="node namespace"),
        DeclareLaunchArgument("managed", default_value="false",
                              description="true: auto_start:=false, configure/activate with `ros2 lifecycle set`"),
    ]
    query = LaunchConfiguration("query")
    params = [LaunchConfiguration("params_file"),
              {"image_topic": LaunchConfiguration("image_topic"),
               "auto_start": PythonExpression(["'", LaunchConfiguration("managed"), "'.lower() != 'true'"])}]

    def node(extra: list, condition: IfCondition) -> Node:
        # the node is a lifecycle node itself; a plain Node action starts it (ros2 lifecycle works on it)
        return Node(package="aerotrack_ros", executable="aerotrack-node", name="aerotrack",
                    namespace=LaunchConfiguration("namespace"), output="screen", emulate_tty=True,
                    parameters=[*params, *extra], condition=condition)

    return LaunchDescription([
        *args,
        node([], IfCondition(EqualsSubstitution(query, ""))),  # query from the params file
        node([{"query": query}], IfCondition(NotEqualsSubstitution(query, ""))),
    ])
