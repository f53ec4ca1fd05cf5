"""The node's inputs: the image, camera-info, detections and label-map subscriptions, their callbacks
(executor thread: cheap, they never wait on processing) and the image / detections type following.

:class:`NodeInputs` is a part of :class:`~aerotrack_ros.ros.node.AeroTrackNode`.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from typing import Any

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CompressedImage, Image

from aerotrack_ros.backends.detections import nearest_stamp
from aerotrack_ros.backends.labels import label_info_map
from aerotrack_ros.bag import detections_from_msg
from aerotrack_ros.bag.names import COMPRESSED_TYPE, IMAGE_TYPE
from aerotrack_ros.frame_counters import FrameCounters
from aerotrack_ros.frames import FrameProcessor
from aerotrack_ros.messages import MessageFactory
from aerotrack_ros.pipeline import Pipeline
from aerotrack_ros.ros.msgtypes import (
    AEROTRACK_DETECTIONS,
    LABEL_INFO_TYPE,
    VISION_DETECTIONS,
    cdr_stamp_ns,
    rclpy_class,
)
from aerotrack_ros.ros.node_params import bad_reason
from aerotrack_ros.ros.qos import profile
from aerotrack_ros.ros.worker import FrameWorker
from aerotrack_ros.transport import image_input

# rclpy's standard QoS parameters (qos_overrides.<topic>.<publisher|subscription>.<policy>), start-up only
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


class NodeInputs:
    """Subscriptions and input callbacks of the node (its ``pipeline``, ``processor``, ``worker``, counters)."""

    pipeline: Pipeline | None
    processor: FrameProcessor | None
    worker: FrameWorker | None
    counters: FrameCounters
    factory: MessageFactory
    _subs: list[Any]
    _lock: threading.Lock
    _det_pending: OrderedDict[int, None]  # detection stamps not matched yet
    _image_stamps: OrderedDict[int, None]  # recent image stamps
    _det_type: str
    _det_tol_ns: int
    _image_qos: Any
    _image_msgtype: str

    def _on_camera_info(self, raw: bytes) -> None:
        """The latest CameraInfo goes with the next processed image (re-stamped with its header)."""
        self._camera_info_raw = raw  # a new activation's processor may be handed it (stage(camera_info=...))
        if self.processor is not None:
            self.processor.stage(camera_info=raw)


    def _image_input(self) -> tuple[str, type, str]:
        """(topic, class, type) of the image subscription by image_transport's rule (``transport.py``):
        ``compressed`` reads ``<image_topic>/compressed``."""
        # resolve_topic_name applies the namespace and the -r from:=to remaps (as the subscription will)
        base = self.resolve_topic_name(self.value("image_topic"))
        advertised = dict(self.get_topic_names_and_types()).get(base, [])
        topic, msgtype = image_input(base, str(self.value("image_transport")), advertised)
        if topic == base:  # by the parameter's own name, so that rcl applies remaps once, as before
            topic = str(self.value("image_topic"))
        return topic, (CompressedImage if msgtype == COMPRESSED_TYPE else Image), msgtype


    def _subscribe_detections(self, msgtype: str | None = None) -> None:
        name = str(self.pipeline.settings.recognizer_params["detections_topic"])  # type: ignore[union-attr]
        topic = self.resolve_topic_name(name)  # namespace and remaps applied, as for the subscription
        advertised = dict(self.get_topic_names_and_types()).get(topic, [])
        vision = rclpy_class(VISION_DETECTIONS)
        # vision_msgs (the common detector output) when it is installed, unless the topic already
        # carries the project's own DetectionArray; DDS matches by type, so one type per topic
        if msgtype is None:
            msgtype = VISION_DETECTIONS if (vision is not None and AEROTRACK_DETECTIONS not in advertised) \
                else AEROTRACK_DETECTIONS
        self._det_type = msgtype
        # subscribe by the parameter's name (rcl resolves and remaps it once); the graph look-ups
        # (type following, hints) then use the name the subscription really got
        self._det_sub = self.create_subscription(rclpy_class(msgtype), name, self._on_detections,
                                                 self._detections_qos(), raw=True)
        self._det_topic = self._det_sub.topic_name
        tol = self.pipeline.settings.recognizer_params.get("stamp_tolerance_s", 0.0)  # type: ignore[union-attr]
        self._det_tol_ns = round(float(tol) * 1e9)
        self._subs.append(self._det_sub)


    def _subscribe_label_info(self) -> None:
        """``recognizer.label_info_topic``: the detector's vision_msgs/LabelInfo (class id → name), transient-local
        as vision_msgs asks pipelines to publish it, so a map published once before this node started arrives."""
        rec = self.pipeline.recognizer  # type: ignore[union-attr]
        if hasattr(rec, "labels"):  # unmatched detections WARN through this node's logger (and /rosout)
            rec.labels.warn = lambda text: self.get_logger().warn(text)
        name = str(self.pipeline.settings.recognizer_params.get("label_info_topic", ""))  # type: ignore[union-attr]
        if not name or not hasattr(rec, "set_label_info"):
            return
        cls = rclpy_class(LABEL_INFO_TYPE)
        if cls is None:
            self.get_logger().warn(f"recognizer.label_info_topic {name!r} not subscribed: {LABEL_INFO_TYPE} is not "
                                   "installed for rclpy (scripts/build_vision_msgs.sh builds it); use "
                                   "recognizer.class_names instead")
            return
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

        def on_label_info(msg: Any) -> None:
            names = label_info_map(msg)
            rec.set_label_info(names)
            self.get_logger().info(f"class map from {sub.topic_name}: {len(names)} classes")

        sub = self.create_subscription(cls, name, on_label_info, qos, qos_overriding_options=QOS_OVERRIDES)
        self._subs.append(sub)


    def _follow_image_type(self) -> None:
        """``image_transport: auto``: re-subscribe when the image topic is published only with the other
        image type (a camera that came up after this node activated, so the type was not known yet)."""
        if str(self.value("image_transport")).lower() != "auto" or self.worker is None or not self._subs:
            return
        sub = self._subs[0]
        if sub.get_publisher_count() > 0:
            return
        offered = {p.topic_type for p in self.get_publishers_info_by_topic(sub.topic_name)}  # not our own sub's
        other = IMAGE_TYPE if self._image_msgtype == COMPRESSED_TYPE else COMPRESSED_TYPE
        if other not in offered or self._image_msgtype in offered:
            return
        self.get_logger().info(f"{sub.topic_name} is published as {other}: subscribing with that type")
        self.destroy_subscription(sub)
        self._subs[0] = self.create_subscription(CompressedImage if other == COMPRESSED_TYPE else Image,
                                                 self.value("image_topic"), self._on_image, self._image_qos, raw=True,
                                                 qos_overriding_options=QOS_OVERRIDES)
        self._image_msgtype = self.worker.msgtype = other


    def _follow_detections_type(self) -> None:
        """Re-subscribe when the detections topic is published only with the other accepted type."""
        if self.count_publishers(self._det_topic) == 0 or self._det_sub.get_publisher_count() > 0:
            return
        advertised = dict(self.get_topic_names_and_types()).get(self._det_topic, [])
        other = AEROTRACK_DETECTIONS if self._det_type == VISION_DETECTIONS else VISION_DETECTIONS
        if other in advertised and rclpy_class(other) is not None:
            self.get_logger().info(f"{self._det_topic} is published as {other}: subscribing with that type")
            self._subs.remove(self._det_sub)
            self.destroy_subscription(self._det_sub)
            self._subscribe_detections(other)


    def _detections_qos(self) -> Any:
        return profile(self.value("image_qos.reliability"), max(50, int(self.value("image_qos.depth"))))


    def _on_image(self, raw: bytes) -> None:
        self.counters.image_in()
        stamp = cdr_stamp_ns(raw)
        if stamp is not None:
            with self._lock:
                self._image_stamps[stamp] = None
                self._det_pending.pop(stamp, None)
                if self._det_tol_ns and self._det_pending:  # detections stamped near this image match it
                    near = nearest_stamp(self._det_pending, stamp, self._det_tol_ns)
                    if near is not None:
                        del self._det_pending[near]
                while len(self._image_stamps) > 1024:
                    self._image_stamps.popitem(last=False)
        worker = self.worker
        if worker is not None:
            worker.put(raw, time.monotonic_ns())
        else:
            self.counters.drop("inactive")


    def _on_detections(self, raw: bytes) -> None:
        rec = self.pipeline.recognizer if self.pipeline else None
        try:
            msg = self.factory.store.deserialize_cdr(raw, self._det_type)
            stamp, dets = detections_from_msg(msg)
        except Exception as exc:  # noqa: BLE001 - a bad message is skipped, not fatal
            self.counters.skip_input("bad_detections")
            self.warn_throttled("det", f"detections message skipped: {bad_reason(exc)}")
            return
        if rec is not None and hasattr(rec, "add"):
            rec.add(stamp, dets)
        with self._lock:
            known = stamp in self._image_stamps or (self._det_tol_ns > 0 and nearest_stamp(
                reversed(self._image_stamps), stamp, self._det_tol_ns) is not None)
            if not known:
                self._det_pending[stamp] = None
                while len(self._det_pending) > 1024:
                    self._det_pending.popitem(last=False)
                    self.counters.skip_input("detections_unknown_stamp")
