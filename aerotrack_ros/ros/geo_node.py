"""The node's geo wiring: ``~/tracks/geo`` and ``~/tracks/geojson`` publishers, the pose subscriptions
(``geo.fix_topic``, ``geo.attitude_topic`` or ``geo.gimbal_topic``, ``geo.range_topic``) feeding the
frame path's :class:`~aerotrack_ros.geo.stage.GeoStage`. Nothing is created while ``geo.fix_topic`` is ''."""

from __future__ import annotations

import logging
from typing import Any

from aerotrack_ros.bag.names import IMU_TYPE, POSE_STAMPED_TYPE
from aerotrack_ros.geo.stage import GeoStage
from aerotrack_ros.geo_frames import (
    GEO_OUTPUTS,
    INPUT_TYPES,
    GeoInputs,
    build_stage,
    geo_config,
    input_topics,
)
from aerotrack_ros.ros.msgtypes import rclpy_class

log = logging.getLogger("aerotrack_ros.node")


def geo_publishers(node: Any, values: dict[str, Any], qos: Any) -> dict[str, Any]:
    """Lifecycle publishers of the geo outputs (ValueError for a bad geo.* set; {} when geo is off)."""
    if not geo_config(values).enabled:
        return {}
    pubs = {}
    for key, msgtype in GEO_OUTPUTS.items():
        cls = rclpy_class(msgtype)
        if cls is None:
            node.get_logger().warn(f"~/{key} not published: {msgtype} is not installed for rclpy "
                                   "(scripts/build_msgs.sh, scripts/build_vision_msgs.sh build it)")
            continue
        pubs[key] = node.create_lifecycle_publisher(cls, f"~/{key}", qos)
    return pubs


def _attitude_type(node: Any, topic: str) -> str:
    """PoseStamped when the graph offers the topic only as that, else Imu (MAVROS imu/data)."""
    advertised = dict(node.get_topic_names_and_types()).get(node.resolve_topic_name(topic), [])
    return POSE_STAMPED_TYPE if POSE_STAMPED_TYPE in advertised and IMU_TYPE not in advertised else IMU_TYPE


def attach_geo(node: Any, processor: Any, values: dict[str, Any], qos: Any) -> list[Any]:
    """A fresh geo stage on ``processor`` and its input subscriptions (returned; the node destroys them
    with its others at deactivate)."""
    stage: GeoStage | None = build_stage(values)
    processor.geo = stage
    if stage is None:
        return []
    inputs = GeoInputs(stage, processor.factory.store)
    subs = []
    for kind, topic in input_topics(stage.config).items():
        msgtype = _attitude_type(node, topic) if kind == "attitude" else INPUT_TYPES[kind][0]

        def on_msg(raw: bytes, kind: str = kind, msgtype: str = msgtype) -> None:
            inputs.add(kind, raw, msgtype)

        subs.append(node.create_subscription(rclpy_class(msgtype), topic, on_msg, qos, raw=True))
    node.get_logger().info("geo: " + ", ".join(f"{s.topic_name} [{k}]" for s, k in zip(subs, input_topics(
        stage.config), strict=True)) + " -> ~/tracks/geo, ~/tracks/geojson")
    return subs
