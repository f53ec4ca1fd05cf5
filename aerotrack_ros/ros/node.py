"""``aerotrack-node``: the live AeroTrack ROS 2 node (managed lifecycle node ``aerotrack``).

    aerotrack-node --ros-args --params-file config/aerotrack.yaml -p query:="car, person"
    aerotrack-node --help

Subscribes to ``image_topic``, the image_transport base topic (Image; CompressedImage on a name ending
in ``/compressed`` or advertised as such; ``image_transport:=compressed``: CompressedImage on
``<image_topic>/compressed``), ``query_topic`` (std_msgs/String) and, for
``recognizer.backend: detections``, ``recognizer.detections_topic`` (vision_msgs/Detection2DArray
when the vision_msgs interface package is installed, else aerotrack_msgs/DetectionArray) and
``recognizer.label_info_topic`` (vision_msgs/LabelInfo, transient-local: class ids → names). Publishes
``~/instances`` (every frame), and while subscribed ``~/detections`` (vision_msgs/Detection2DArray),
``~/tracks`` (lifecycle events), ``~/annotations`` (foxglove_msgs/ImageAnnotations), ``~/label_image``
(mono16), ``~/overlay`` and ``~/overlay/compressed`` (rate-limited), ``~/camera_info``; ``/diagnostics``;
serves ``~/set_query`` (docs/node.md has the topic table). Input names are relative: under ``-r __ns:=/uav1`` every topic is the drone's own.
``use_sim_time:=true`` stamps diagnostics from ``/clock``. The detections Recognizer never holds frames up
(``core/detections_calls.py``): a late detector's result is applied through the engine's late-result path.
Lifecycle: configure builds the pipeline (loads models), activate starts processing, deactivate
stops it and ends the stream, cleanup frees the models; ``auto_start`` (default true) configures and
activates at start-up (a failure leaves the node unconfigured, the reason logged and on /diagnostics).
Structural parameters are settable while unconfigured and apply at configure (the reconfigure cycle:
deactivate, cleanup, set, configure); runtime ones apply from the next frame (``ros/node_params.py``).
QoS: rclpy's ``qos_overrides.<topic>.<publisher|subscription>.<policy>`` parameters (start-up only).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Iterable, Mapping
from typing import Any

import rclpy
from aerotrack_msgs.srv import SetQuery
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException, ParameterNotDeclaredException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import String

from aerotrack_ros.backends.detections import nearest_stamp
from aerotrack_ros.backends.labels import label_info_map
from aerotrack_ros.bag import detections_from_msg
from aerotrack_ros.bag.names import COMPRESSED_TYPE, IMAGE_TYPE
from aerotrack_ros.core.detections_calls import DetectionsCalls
from aerotrack_ros.core.protocols import Recognizer, Segmenter
from aerotrack_ros.core.recognizer import parse_query
from aerotrack_ros.frame_counters import FrameCounters
from aerotrack_ros.frames import OUTPUTS, FrameOptions, FrameProcessor
from aerotrack_ros.messages import DIAGNOSTICS_TYPE, MessageFactory
from aerotrack_ros.params import CORE_PARAMS, NODE_NAME, known_params, resolve
from aerotrack_ros.pipeline import Pipeline, build_pipeline
from aerotrack_ros.ros.cli_args import (
    ArgsError,
    check_params,
    is_ros_param,
    own_params,
    parse_ros_args,
    unknown_hint,
    usage,
    wants_help,
)
from aerotrack_ros.ros.diagnostics import rss_bytes
from aerotrack_ros.ros.geo_node import attach_geo, geo_config, geo_publishers
from aerotrack_ros.ros.msgtypes import (
    AEROTRACK_DETECTIONS,
    LABEL_INFO_TYPE,
    VISION_DETECTIONS,
    cdr_stamp_ns,
    rclpy_class,
)
from aerotrack_ros.ros.node_params import (
    NodeParams,
    bad_reason,
    override,
    with_node_defaults,
)
from aerotrack_ros.ros.qos import profile, silent_topic_hint
from aerotrack_ros.ros.worker import FrameWorker, RclpySink
from aerotrack_ros.throttle import Throttle
from aerotrack_ros.transport import image_input

log = logging.getLogger("aerotrack_ros.node")

_bad_reason = bad_reason
# rclpy's standard QoS parameters (qos_overrides.<topic>.<publisher|subscription>.<policy>), start-up only
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


class AeroTrackNode(NodeParams, LifecycleNode):
    """The AeroTrack pipeline as a managed ROS 2 node.

    ``params``: parameter overrides on top of the command line's; ``explicit``: names given on the
    command line / params files (they win over ``recognizer.preset``). ``recognizer``/``segmenter``
    replace the configured back-ends (test doubles, Python API). Unknown parameter names and bad values
    raise ``ValueError`` (one line) before anything starts.
    """

    def __init__(self, params: Mapping[str, Any] | None = None, *, recognizer: Recognizer | None = None,
                 segmenter: Segmenter | None = None, node_name: str = NODE_NAME, explicit: Iterable[str] = (),
                 **kwargs: Any) -> None:
        params = dict(params or {})
        check_params(with_node_defaults(params))  # accepts use_sim_time & co., which rclpy declares
        super().__init__(node_name, parameter_overrides=[override(k, v) for k, v in params.items()], **kwargs)
        self._recognizer_override = recognizer
        self._segmenter_override = segmenter
        # the standard ROS parameters (use_sim_time, ...) are rclpy's own: declared and handled by it
        self._explicit = {n for n in set(explicit) | set(params) if not is_ros_param(n)}
        # the back-end names first: their fields are the rest of the parameters
        for name in ("recognizer.backend", "segmenter.backend"):
            self._declare(name, CORE_PARAMS[name].default)
        known = list(known_params(*(str(self.value(n)) for n in ("recognizer.backend", "segmenter.backend"))))
        unknown = sorted(self._explicit - set(known))
        if unknown:
            raise ValueError(f"unknown parameter {unknown[0]!r}{unknown_hint(unknown[0], known)}")
        self.declare_pipeline_params()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.factory = MessageFactory()
        self.counters = FrameCounters()
        self.pipeline: Pipeline | None = None
        self.processor: FrameProcessor | None = None
        self.worker: FrameWorker | None = None
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._timers: list[Any] = []
        self._det_pending: OrderedDict[int, None] = OrderedDict()  # detection stamps not matched yet
        self._image_stamps: OrderedDict[int, None] = OrderedDict()  # recent image stamps
        self._lock = threading.Lock()
        self._warns = Throttle()
        self._det_type = AEROTRACK_DETECTIONS
        self._det_tol_ns = 0
        self._activated_mono = 0.0
        self.last_error = ""  # why configure / activate failed (diagnostics)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # steady timers: with use_sim_time the node keeps reporting (and its watchdog keeps watching)
        # while /clock is paused or gone; the diagnostics stamps are the node clock's (sim time then)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(float(self.value("diagnostics_period")), self._on_diagnostics,
                                             clock=steady)
        self._watchdog = self.create_timer(1.0, self._on_watchdog, clock=steady)
        self.create_service(SetQuery, "~/set_query", self._on_set_query)
        change_state = self._service_change_state
        inner = change_state.callback
        change_state.callback = lambda req, resp: self._safe_change_state(inner, req, resp)
        if self.value("auto_start"):
            self.start()

    # -- helpers ----------------------------------------------------------------------------------
    def warn_throttled(self, key: str, text: str, error: bool = False) -> None:
        if self._warns.ready(key):
            if error:  # rclpy refuses two severities from one call site
                self.get_logger().error(text)
            else:
                self.get_logger().warn(text)

    def start(self) -> bool:
        """Configure and activate (auto_start); a failure leaves the node unconfigured / inactive, logged."""
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error(f"auto_start: configure failed, node stays unconfigured: {self.last_error}")
            return False
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error(f"auto_start: activate failed, node stays inactive: {self.last_error}")
            return False
        return True

    def _safe_change_state(self, inner: Any, req: Any, resp: Any) -> Any:
        """The change_state service: an invalid transition gets the standard failure reply, not a crash."""
        try:
            return inner(req, resp)
        except Exception as exc:  # noqa: BLE001 - rclpy raises RCLError for a transition invalid in this state
            state = self._state_machine.current_state[1]
            self.get_logger().warn(f"transition {req.transition.label or req.transition.id} refused in state "
                                   f"{state!r}: {_bad_reason(exc)}")
            resp.success = False
            return resp

    # -- lifecycle --------------------------------------------------------------------------------
    def _build(self, recognizer: Recognizer | None = None, segmenter: Segmenter | None = None) -> Pipeline:
        """The pipeline from the parameters as they are now; ``live``: the Recognizer never runs inline unless
        ``recognizer.threaded:=false`` (``core/detections_calls.py``: a late detector must not stall frames)."""
        return build_pipeline(resolve(self.settings_params()), recognizer=recognizer or self._recognizer_override,
                              segmenter=segmenter or self._segmenter_override, live=True)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Apply the structural parameters as they are now: a back-end changed while unconfigured gets its
        fields declared (those of the back-end it replaces go), then the pipeline is built."""
        try:
            self.declare_pipeline_params()
            self.pipeline = self._build()
            geo_config(self.pipeline.settings.values)  # a bad geo.* set fails here, with its reason
            # the base profiles; rclpy's qos_overrides.<topic>.* parameters override them per topic
            out_qos = profile(self.value("output_qos.reliability"), self.value("output_qos.depth"))
            self._image_qos = profile(self.value("image_qos.reliability"), self.value("image_qos.depth"))
        except (ValueError, RuntimeError, OSError, ImportError, ParameterException) as exc:
            self.last_error = _bad_reason(exc)
            self.get_logger().error(f"configure failed: {self.last_error}")
            self.pipeline = None
            return TransitionCallbackReturn.FAILURE
        self.last_error = ""
        for text in self.deprecated_warnings():
            self.get_logger().warn(text)
        period = float(self.value("diagnostics_period"))
        if self._diag_timer.timer_period_ns != round(period * 1e9):
            self._diag_timer.timer_period_ns = round(period * 1e9)
        self._create_output_publishers(out_qos)
        self._pubs.update(geo_publishers(self, self.pipeline.settings.values, out_qos))
        s = self.pipeline.settings
        self.get_logger().info(
            f"configured: recognizer {s.recognizer_backend}, segmenter {s.segmenter_backend}, "
            f"query {s.engine.query!r}, keyframe_interval {s.engine.keyframe_interval}, "
            f"score_threshold {s.recognizer.score_threshold}")
        return TransitionCallbackReturn.SUCCESS

    def _create_output_publishers(self, qos: Any) -> None:
        """``~/KEY`` for every output of the frame path (``frames.OUTPUTS`` but /diagnostics) whose interface
        package is installed (vision_msgs, foxglove_msgs: built by scripts/setup.sh or a ROS install); and
        the ``camera_info_topic`` subscription whose messages ``~/camera_info`` re-publishes."""
        self._pubs = {}
        for key, msgtype in OUTPUTS.items():
            if key == "diagnostics":  # absolute /diagnostics, created with the node
                continue
            cls = rclpy_class(msgtype)
            if cls is None:
                self.get_logger().warn(f"~/{key} not published: {msgtype} is not installed for rclpy "
                                       "(scripts/build_vision_msgs.sh builds it)")
                continue
            self._pubs[key] = self.create_lifecycle_publisher(cls, f"~/{key}", qos,
                                                              qos_overriding_options=QOS_OVERRIDES)
        topic = str(self.value("camera_info_topic"))
        if topic and not getattr(self, "_camera_info_sub", None):
            # the image QoS (best effort by default) also matches reliable publishers
            self._camera_info_sub = self.create_subscription(CameraInfo, topic, self._on_camera_info,
                                                             self._image_qos, raw=True)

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

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self.pipeline is not None
        if self.pipeline.engine.stats.frames or self.worker is not None:
            # a fresh stream per activation, from the parameters as they are now (runtime changes kept);
            # the loaded models are reused
            self.pipeline = self._build(self.pipeline.recognizer, self.pipeline.segmenter)
        image_topic, msg_cls, msgtype = self._image_input()
        self.processor = FrameProcessor(self.pipeline, RclpySink(self._pubs), FrameOptions.from_settings(
            self.pipeline.settings.node), self.factory, self.counters)
        if getattr(self, "_camera_info_raw", None):  # a one-shot / latched CameraInfo outlives re-activation
            self.processor.stage(camera_info=self._camera_info_raw)
        self.worker = FrameWorker(self.processor, msgtype, self.value("queue_size"))
        calls = self.pipeline.engine.calls
        if isinstance(calls, DetectionsCalls):  # a keyframe waits for its detections only while no frame is queued
            calls.more_input = self.worker.has_input
            self.worker.wake = calls.nudge
        self.worker.start()
        self._image_msgtype = msgtype
        self._subs = []
        if self.pipeline.settings.recognizer_backend == "detections":
            # created first: rclpy's executor serves ready subscriptions in creation order, so a keyframe's
            # detections waiting beside the next image are stored before that image can end the
            # keyframe's wait for them (core/detections_calls.py)
            self._subscribe_detections()
            self._subscribe_label_info()
        self._subs[0:0] = [  # _subs[0] is the image subscription
            self.create_subscription(msg_cls, image_topic, self._on_image, self._image_qos, raw=True,
                                     qos_overriding_options=QOS_OVERRIDES),
            self.create_subscription(String, self.value("query_topic"), self._on_query, 10),
        ]
        self._subs += attach_geo(self, self.processor, self.pipeline.settings.values, self._detections_qos())
        self._activated_mono = time.monotonic()
        self.get_logger().info(f"active: {self._subs[0].topic_name} [{msgtype}] -> "
                               f"{self._pubs['instances'].topic_name}")
        return super().on_activate(state)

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

    def _stop_processing(self) -> None:
        for s in self._subs:
            self.destroy_subscription(s)
        self._subs = []
        if self.worker is not None:
            self.worker.stop()
            self.worker = None

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_processing()
        self.get_logger().info("inactive: processing stopped, stream ended")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        for p in self._pubs.values():
            self.destroy_lifecycle_publisher(p)
        self._pubs = {}
        if getattr(self, "_camera_info_sub", None) is not None:  # camera_info_topic may change before configure
            self.destroy_subscription(self._camera_info_sub)
            self._camera_info_sub = None
        self.pipeline = self.processor = None  # the models go with it
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_processing()
        return TransitionCallbackReturn.SUCCESS

    def shutdown(self) -> None:
        """Finish the frame in progress and stop (SIGINT/SIGTERM)."""
        self._stop_processing()

    # -- callbacks (executor thread): cheap, never wait on processing -----------------------------------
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
            self.warn_throttled("det", f"detections message skipped: {_bad_reason(exc)}")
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

    def _on_query(self, msg: String) -> None:
        ok, reason = self.apply_query(msg.data)
        if not ok:
            self.counters.skip_input("bad_query")
            self.warn_throttled("query", f"query message ignored: {reason}")

    def _on_set_query(self, request: Any, response: Any) -> Any:
        ok, reason = self.apply_query(request.query)
        response.success = ok
        response.message = reason if not ok else "applied from the next keyframe"
        response.phrases = parse_query(request.query) if ok else []
        return response

    def apply_query(self, query: str) -> tuple[bool, str]:
        """Validate and stage a new query (through the ``query`` parameter, so both stay in sync)."""
        try:
            parse_query(query)
        except (ValueError, TypeError) as exc:
            return False, _bad_reason(exc)
        result = self.set_parameters([Parameter("query", value=query)])[0]
        return bool(result.successful), result.reason

    def _check_undeclared_parameters(self, parameter_list: list[Parameter]) -> None:
        """rclpy's own check names no parameter (its generator is spent by ``any``): name each, with a hint."""
        names = [p.name for p in parameter_list if p.name not in self._parameters]
        if names and not self._allow_undeclared_parameters:
            raise ParameterNotDeclaredException([n + unknown_hint(n, list(self._known)) for n in names])

    # -- timers -----------------------------------------------------------------------------------
    def _on_watchdog(self) -> None:
        if self.worker is None:
            return
        self._follow_image_type()
        limit = float(self.value("no_image_warn_s"))
        last = self.counters.last_image_mono or self._activated_mono
        if limit > 0 and time.monotonic() - last > limit:
            topic = self._subs[0].topic_name if self._subs else self.value("image_topic")
            hint = silent_topic_hint(self, topic, self._image_qos, self._image_msgtype)
            self.warn_throttled("noimage", f"no image on {topic} for {time.monotonic() - last:.0f} s: {hint}")
        if self.pipeline is not None and self.pipeline.settings.recognizer_backend == "detections":
            self._follow_detections_type()
            if self._det_type == AEROTRACK_DETECTIONS:
                advertised = dict(self.get_topic_names_and_types()).get(self._det_topic, [])
                if VISION_DETECTIONS in advertised:
                    self.warn_throttled("vision", (
                        f"{self._det_topic} is published as {VISION_DETECTIONS}, but the vision_msgs interface "
                        f"package is not installed, so this node cannot subscribe to it; publish "
                        f"{AEROTRACK_DETECTIONS} instead (aerotrack-play converts), or install vision_msgs"))

    def diagnostics_values(self) -> dict[str, object]:
        with self._lock:
            # images come in stamp order: a detection stamp older than the newest image never matches
            newest = max(self._image_stamps) if self._image_stamps else None
            stale = [s for s in self._det_pending if newest is not None and s + self._det_tol_ns < newest]
            for s in stale:
                del self._det_pending[s]
        for _ in stale:
            self.counters.skip_input("detections_unknown_stamp")
        proc = self.processor
        vals = proc.diagnostic_values() if proc is not None else self.counters.totals()
        vals.update(self.counters.rates())
        w = self.worker
        eng = proc.engine if proc is not None else None
        vals.update({
            "state": "active" if w is not None else ("inactive" if self.pipeline is not None else "unconfigured"),
            "queue_depth": w.queue_depth if w else 0,
            "queue_size": int(self.value("queue_size")),
            "rss_mb": round(rss_bytes() / 2**20, 1),
        })
        if eng is not None:
            vals["recognizer_latency_ms"] = round(1e3 * eng.stats.last_recognizer_latency_s, 2)
        if self.last_error:
            vals["error"] = self.last_error
        return vals

    def _on_diagnostics(self) -> None:
        vals = self.diagnostics_values()
        new = int(vals["new_problems"])  # since the previous report (FrameCounters.rates)
        name = f"{self.get_fully_qualified_name()}: pipeline"
        hw = str(self.value("hardware_id")) or self.get_fully_qualified_name()
        stamp = self.get_clock().now().nanoseconds
        if self.processor is not None:
            data = self.processor.diagnostics_message(stamp, name, hw, vals, new)
            level, message = self.processor.health(new)
        else:
            level, message = (2, f"not configured: {self.last_error}") if self.last_error else (0, "not active")
            data = self.factory.serialize(self.factory.diagnostics(stamp, name, level, message, vals, hw),
                                          DIAGNOSTICS_TYPE)
        if level >= 2:
            self.warn_throttled("health", f"diagnostics ERROR: {message}", error=True)
        self._diag_pub.publish(data)


def run_node(params: Mapping[str, Any] | None = None, *, recognizer: Recognizer | None = None,
             segmenter: Segmenter | None = None, stop: threading.Event | None = None,
             context: Any = None, args: list[str] | None = None, explicit: Iterable[str] = ()) -> int:
    """Run the node until ``stop`` is set (or SIGINT/SIGTERM in the main thread); for tests and scripts.

    Returns 0, or 2 with a one-line reason on stderr when the parameters are refused.
    """
    own = context is None
    if own:
        context = rclpy.Context()
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    try:
        node = AeroTrackNode(params, recognizer=recognizer, segmenter=segmenter, context=context, explicit=explicit)
    except (ValueError, RuntimeError) as exc:
        print(f"aerotrack-node: error: {_bad_reason(exc)}", file=sys.stderr)
        if own:
            rclpy.shutdown(context=context)
        return 2
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:  # the context was shut down from outside
        pass
    finally:
        node.shutdown()
        executor.shutdown()
        node.destroy_node()
        if own:
            rclpy.shutdown(context=context)
    return 0


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="[%(levelname)s] [%(name)s]: %(message)s")
    args = sys.argv[1:] if argv is None else list(argv)
    if wants_help(args):
        print(usage(__doc__ or ""))
        return 0
    try:
        ros = parse_ros_args(args)
        check_params(with_node_defaults(ros.params))
    except (ArgsError, ValueError) as exc:
        print(f"aerotrack-node: error: {_bad_reason(exc)}", file=sys.stderr)
        return 2
    return run_node(args=["aerotrack-node", *args], explicit=own_params(ros.params))


if __name__ == "__main__":
    sys.exit(main())
