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
The node's parts: parameters ``ros/node_params.py``, inputs (subscriptions, callbacks) ``ros/node_inputs.py``,
/diagnostics and the watchdog ``ros/diagnostics.py``, the processing thread ``ros/worker.py``.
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
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import String

from aerotrack_ros.core.detections_calls import DetectionsCalls
from aerotrack_ros.core.protocols import Recognizer, Segmenter
from aerotrack_ros.core.recognizer import parse_query
from aerotrack_ros.frame_counters import FrameCounters
from aerotrack_ros.frames import OUTPUTS, FrameOptions, FrameProcessor
from aerotrack_ros.messages import MessageFactory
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
from aerotrack_ros.ros.diagnostics import NodeDiagnostics
from aerotrack_ros.ros.geo_node import attach_geo, geo_config, geo_publishers
from aerotrack_ros.ros.msgtypes import (
    AEROTRACK_DETECTIONS,
    rclpy_class,
)
from aerotrack_ros.ros.node_inputs import QOS_OVERRIDES, NodeInputs
from aerotrack_ros.ros.node_params import (
    NodeParams,
    bad_reason,
    override,
)
from aerotrack_ros.ros.qos import profile
from aerotrack_ros.ros.worker import FrameWorker, RclpySink
from aerotrack_ros.throttle import Throttle

_bad_reason = bad_reason


class AeroTrackNode(NodeInputs, NodeDiagnostics, NodeParams, LifecycleNode):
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
        check_params(params)  # accepts use_sim_time & co., which rclpy declares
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
        check_params(ros.params)
    except (ArgsError, ValueError) as exc:
        print(f"aerotrack-node: error: {_bad_reason(exc)}", file=sys.stderr)
        return 2
    return run_node(args=["aerotrack-node", *args], explicit=own_params(ros.params))


if __name__ == "__main__":
    sys.exit(main())
