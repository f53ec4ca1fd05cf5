"""``aerotrack-node``: the live AeroTrack ROS 2 node (managed lifecycle node ``aerotrack``).

    aerotrack-node --ros-args --params-file config/aerotrack.yaml -p query:="car, person"

Subscribes to ``image_topic`` (Image, or CompressedImage on ``.../compressed`` or with
``image_transport:=compressed``), ``query_topic`` (std_msgs/String) and, for
``recognizer.backend: detections``, ``recognizer.detections_topic`` (aerotrack_msgs/DetectionArray;
vision_msgs/Detection2DArray when the vision_msgs interface package is installed). Publishes
``~/instances``, ``~/label_image`` (mono16), ``~/overlay`` (rgb8, rate-limited), ``/diagnostics``;
serves ``~/set_query``. Lifecycle: configure builds the pipeline (loads models), activate starts
processing, deactivate stops it and ends the stream, cleanup frees the models; ``auto_start``
(default true) configures and activates at start-up.
"""

from __future__ import annotations

import dataclasses
import difflib
import logging
import signal
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import rclpy
from aerotrack_msgs.srv import SetQuery
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String

from aerotrack_ros.bag import detections_from_msg
from aerotrack_ros.core.lia import LIA, LIAConfig
from aerotrack_ros.core.protocols import Recognizer, Segmenter
from aerotrack_ros.core.recognizer import RecognizerConfig, parse_query
from aerotrack_ros.messages import DIAGNOSTICS_TYPE, MessageFactory
from aerotrack_ros.params import CORE_PARAMS, NODE_NAME, NODE_PARAMS, known_params, resolve
from aerotrack_ros.pipeline import Pipeline, build_pipeline
from aerotrack_ros.ros.diagnostics import NodeCounters, rss_bytes
from aerotrack_ros.ros.msgtypes import AEROTRACK_DETECTIONS, VISION_DETECTIONS, cdr_stamp_ns, rclpy_class
from aerotrack_ros.ros.qos import profile, silent_topic_hint
from aerotrack_ros.ros.worker import FrameWorker

log = logging.getLogger("aerotrack_ros.node")

# Node defaults that differ from the offline ones: detections may arrive just after their image.
NODE_DEFAULTS: dict[str, Any] = {"recognizer.wait_s": 0.5}
# Parameters that may change while configured; they apply from the next keyframe / segment.
RUNTIME_PARAMS = ({"query", "publish_overlay", "overlay_max_rate", "no_image_warn_s",
                   "recognizer.score_threshold", "recognizer.nms_iou", "recognizer.max_detections",
                   "recognizer.budget"}
                  | {f"lia.{f.name}" for f in dataclasses.fields(LIAConfig) if f.name not in LIA.STRUCTURAL})
WARN_PERIOD_S = 5.0


def _bad_reason(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


class AeroTrackNode(LifecycleNode):
    """The AeroTrack pipeline as a managed ROS 2 node.

    ``recognizer``/``segmenter`` replace the configured backends (test doubles, Python API);
    ``params`` are parameter overrides on top of the command line's.
    """

    def __init__(self, params: Mapping[str, Any] | None = None, *, recognizer: Recognizer | None = None,
                 segmenter: Segmenter | None = None, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        overrides = [Parameter(k, value=v) for k, v in (params or {}).items()]
        super().__init__(node_name, parameter_overrides=overrides, **kwargs)
        self._recognizer_override = recognizer
        self._segmenter_override = segmenter
        given = {k: p.value for k, p in getattr(self, "_parameter_overrides", {}).items()}
        rec = str(given.get("recognizer.backend", CORE_PARAMS["recognizer.backend"][0]))
        seg = str(given.get("segmenter.backend", CORE_PARAMS["segmenter.backend"][0]))
        try:
            self._known = known_params(rec, seg)
        except (ValueError, KeyError) as exc:
            raise ValueError(f"cannot set up the node: {_bad_reason(exc)}") from None
        self._known.update({k: v for k, v in NODE_DEFAULTS.items() if k in self._known})
        unknown = [k for k in given if k not in self._known]
        for k in unknown:
            close = difflib.get_close_matches(k, list(self._known), n=3)
            self.get_logger().warn(f"unknown parameter {k!r} ignored" + (f"; did you mean {', '.join(close)}?"
                                                                         if close else ""))
        self._explicit: dict[str, Any] = {k: v for k, v in NODE_DEFAULTS.items() if k in self._known}
        self._explicit.update({k: v for k, v in given.items() if k in self._known})
        descs = {**CORE_PARAMS, **NODE_PARAMS}
        for name, default in self._known.items():
            desc = descs.get(name, (None, f"{name.split('.')[0]} backend field"))[1]
            self.declare_parameter(name, default, ParameterDescriptor(
                description=desc, dynamic_typing=True, read_only=False))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.factory = MessageFactory()
        self.counters = NodeCounters()
        self.pipeline: Pipeline | None = None
        self.worker: FrameWorker | None = None
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._timers: list[Any] = []
        self._det_pending: OrderedDict[int, None] = OrderedDict()  # detection stamps not matched yet
        self._image_stamps: OrderedDict[int, None] = OrderedDict()  # recent image stamps
        self._lock = threading.Lock()
        self._last_warn: dict[str, float] = {}
        self._det_type = AEROTRACK_DETECTIONS
        self._activated_mono = 0.0
        self.create_service(SetQuery, "~/set_query", self._on_set_query)
        if self.get_parameter("auto_start").value:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError("configure failed (see the log above)")
            if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError("activate failed (see the log above)")

    # -- helpers ----------------------------------------------------------------------------------
    def warn_throttled(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warn.get(key, -1e9) >= WARN_PERIOD_S:
            self._last_warn[key] = now
            self.get_logger().warn(text)

    def value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def settings_params(self, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        return {**self._explicit, **(extra or {})}

    # -- lifecycle --------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            settings = resolve(self.settings_params())
            self.pipeline = build_pipeline(settings, recognizer=self._recognizer_override,
                                           segmenter=self._segmenter_override)
            out_qos = profile(self.value("output_qos.reliability"), self.value("output_qos.depth"))
            profile(self.value("image_qos.reliability"), self.value("image_qos.depth"))
        except (ValueError, RuntimeError, OSError, ImportError) as exc:
            self.get_logger().error(f"configure failed: {_bad_reason(exc)}")
            self.pipeline = None
            return TransitionCallbackReturn.FAILURE
        self._pubs = {
            "instances": self.create_publisher(rclpy_class("aerotrack_msgs/msg/InstanceArray"), "~/instances", out_qos),
            "label_image": self.create_publisher(Image, "~/label_image", out_qos),
            "overlay": self.create_publisher(Image, "~/overlay", out_qos),
            "diagnostics": self.create_publisher(DiagnosticArray, "/diagnostics", 10),
        }
        self.get_logger().info(
            f"configured: recognizer {settings.recognizer_backend}, segmenter {settings.segmenter_backend}, "
            f"query {settings.engine.query!r}, keyframe_interval {settings.engine.keyframe_interval}")
        return TransitionCallbackReturn.SUCCESS

    def _image_type(self) -> tuple[type, str]:
        topic, transport = self.value("image_topic"), str(self.value("image_transport")).lower()
        advertised = dict(self.get_topic_names_and_types()).get(topic, [])
        compressed = (transport == "compressed" or (transport == "auto" and (
            topic.endswith("/compressed") or "sensor_msgs/msg/CompressedImage" in advertised)))
        return (CompressedImage, "sensor_msgs/msg/CompressedImage") if compressed else (Image, "sensor_msgs/msg/Image")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self.pipeline is not None
        if self.worker is not None or self.pipeline.engine.stats.frames:  # a fresh stream per activation
            self.pipeline = build_pipeline(self.pipeline.settings, recognizer=self.pipeline.recognizer,
                                           segmenter=self.pipeline.segmenter)
        msg_cls, msgtype = self._image_type()
        self.worker = FrameWorker(
            self.pipeline, self.factory, self.counters, self._publish, msgtype, self.value("queue_size"),
            self.value("max_image_pixels"), float(self.value("overlay_max_rate")),
            lambda: bool(self.value("publish_overlay")) and self._pubs["overlay"].get_subscription_count() > 0)
        self.worker.start()
        self._image_qos = profile(self.value("image_qos.reliability"), self.value("image_qos.depth"))
        self._image_msgtype = msgtype
        self._subs = [
            self.create_subscription(msg_cls, self.value("image_topic"), self._on_image, self._image_qos, raw=True),
            self.create_subscription(String, self.value("query_topic"), self._on_query, 10),
        ]
        if self.pipeline.settings.recognizer_backend == "detections":
            self._subscribe_detections()
        self._timers = [self.create_timer(float(self.value("diagnostics_period")), self._on_diagnostics),
                        self.create_timer(1.0, self._on_watchdog)]
        self._activated_mono = time.monotonic()
        self.get_logger().info(f"active: {self.value('image_topic')} [{msgtype}] -> {self.get_name()}/instances")
        return TransitionCallbackReturn.SUCCESS

    def _subscribe_detections(self, msgtype: str | None = None) -> None:
        topic = self.pipeline.settings.recognizer_params["detections_topic"]  # type: ignore[union-attr]
        advertised = dict(self.get_topic_names_and_types()).get(topic, [])
        vision = rclpy_class(VISION_DETECTIONS)
        # vision_msgs (the common detector output) when it is installed, unless the topic already
        # carries the project's own DetectionArray; DDS matches by type, so one type per topic
        if msgtype is None:
            msgtype = VISION_DETECTIONS if (vision is not None and AEROTRACK_DETECTIONS not in advertised) \
                else AEROTRACK_DETECTIONS
        self._det_type = msgtype
        self._det_topic = topic
        self._det_sub = self.create_subscription(rclpy_class(msgtype), topic, self._on_detections,
                                                 self._detections_qos(), raw=True)
        self._subs.append(self._det_sub)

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
        for t in self._timers:
            self.destroy_timer(t)
        self._subs, self._timers = [], []
        if self.worker is not None:
            self.worker.stop()
            self.worker = None

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_processing()
        self.get_logger().info("inactive: processing stopped, stream ended")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        for p in self._pubs.values():
            self.destroy_publisher(p)
        self._pubs = {}
        self.pipeline = None  # the models go with it
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_processing()
        return TransitionCallbackReturn.SUCCESS

    def shutdown(self) -> None:
        """Finish the frame in progress and stop (SIGINT/SIGTERM)."""
        self._stop_processing()

    # -- callbacks (executor thread): cheap, never wait on processing -----------------------------------
    def _publish(self, key: str, data: bytes) -> None:
        pub = self._pubs.get(key)
        if pub is not None:
            pub.publish(data)

    def _on_image(self, raw: bytes) -> None:
        self.counters.image_in()
        stamp = cdr_stamp_ns(raw)
        if stamp is not None:
            with self._lock:
                self._image_stamps[stamp] = None
                self._det_pending.pop(stamp, None)
                while len(self._image_stamps) > 1024:
                    self._image_stamps.popitem(last=False)
        worker = self.worker
        if worker is not None:
            worker.put(raw, time.monotonic_ns())

    def _on_detections(self, raw: bytes) -> None:
        rec = self.pipeline.recognizer if self.pipeline else None
        try:
            msg = self.factory.store.deserialize_cdr(raw, self._det_type)
            stamp, dets = detections_from_msg(msg)
        except Exception as exc:  # noqa: BLE001 - a bad message is skipped, not fatal
            self.counters.skip("bad_detections")
            self.warn_throttled("det", f"detections message skipped: {_bad_reason(exc)}")
            return
        if rec is not None and hasattr(rec, "add"):
            rec.add(stamp, dets)
        with self._lock:
            if stamp not in self._image_stamps:
                self._det_pending[stamp] = None
                while len(self._det_pending) > 1024:
                    self._det_pending.popitem(last=False)
                    self.counters.skip("detections_unknown_stamp")

    def _on_query(self, msg: String) -> None:
        ok, reason = self.apply_query(msg.data)
        if not ok:
            self.counters.skip("bad_query")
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

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        configured = self.pipeline is not None
        for name in changes:
            if name not in self._known:
                return SetParametersResult(successful=False, reason=f"unknown parameter {name!r}")
            if configured and name not in RUNTIME_PARAMS:
                return SetParametersResult(successful=False, reason=(
                    f"{name} cannot change while configured; deactivate, cleanup, set it, configure"))
        try:
            if "query" in changes and configured:
                parse_query(str(changes["query"]))
            settings = resolve(self.settings_params(changes))
            if "overlay_max_rate" in changes and float(changes["overlay_max_rate"]) < 0:
                raise ValueError(f"overlay_max_rate must be >= 0, got {changes['overlay_max_rate']!r}")
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=_bad_reason(exc))
        self._explicit.update(changes)
        if self.worker is not None:
            staged: dict[str, Any] = {}
            if "query" in changes:
                staged["query"] = str(changes["query"])
            if any(n.startswith("recognizer.") for n in changes):
                staged["recognizer"] = RecognizerConfig(**dataclasses.asdict(settings.recognizer))
            if any(n.startswith("lia.") for n in changes):
                staged["lia"] = settings.lia
            if "overlay_max_rate" in changes:
                staged["overlay_max_rate"] = changes["overlay_max_rate"]
            self.worker.stage(**staged)
        elif configured and self.pipeline is not None:  # inactive: change the pipeline's configs directly
            eng = self.pipeline.engine
            if "query" in changes:
                eng.set_query(str(changes["query"]))
            eng.reconfigure(settings.recognizer, settings.lia)
        return SetParametersResult(successful=True)

    # -- timers -----------------------------------------------------------------------------------
    def _on_watchdog(self) -> None:
        limit = float(self.value("no_image_warn_s"))
        last = self.counters.last_image_mono or self._activated_mono
        if limit > 0 and time.monotonic() - last > limit:
            hint = silent_topic_hint(self, self.value("image_topic"), self._image_qos, self._image_msgtype)
            self.warn_throttled("noimage", f"no image on {self.value('image_topic')} for "
                                           f"{time.monotonic() - last:.0f} s: {hint}")
        if self.pipeline is not None and self.pipeline.settings.recognizer_backend == "detections":
            self._follow_detections_type()
        if self.pipeline is not None and self.pipeline.settings.recognizer_backend == "detections" \
                and self._det_type == AEROTRACK_DETECTIONS:
            advertised = dict(self.get_topic_names_and_types()).get(self._det_topic, [])
            if VISION_DETECTIONS in advertised:
                self.warn_throttled("vision", (
                    f"{self._det_topic} is published as {VISION_DETECTIONS}, but the vision_msgs interface "
                    f"package is not installed, so this node cannot subscribe to it; publish "
                    f"{AEROTRACK_DETECTIONS} instead (aerotrack-play converts), or install vision_msgs"))

    def diagnostics_values(self) -> dict[str, object]:
        vals = self.counters.snapshot()
        with self._lock:
            # images come in stamp order: a detection stamp older than the newest image never matches
            newest = max(self._image_stamps) if self._image_stamps else None
            stale = [s for s in self._det_pending if newest is not None and s < newest]
            for s in stale:
                del self._det_pending[s]
        for _ in stale:
            self.counters.skip("detections_unknown_stamp")
        if stale:
            vals["skipped.detections_unknown_stamp"] = self.counters.skipped["detections_unknown_stamp"]
            vals["skipped_inputs"] = int(vals["skipped_inputs"]) + len(stale)
        w = self.worker
        eng = w.engine if w is not None else None
        vals.update({
            "state": "active" if w is not None else ("inactive" if self.pipeline is not None else "unconfigured"),
            "queue_depth": w.queue_depth if w else 0,
            "queue_size": int(self.value("queue_size")),
            "active_tracks": w.last.active_tracks if w else 0,
            "lost_tracks": w.last.lost_tracks if w else 0,
            "rss_mb": round(rss_bytes() / 2**20, 1),
            "query": ", ".join(eng.phrases) if eng else "",
        })
        if eng is not None:
            st = eng.stats
            vals.update({
                "recognizer_latency_ms": round(1e3 * st.last_recognizer_latency_s, 2),
                "segments": st.segments, "keyframes": st.keyframes, "late_results": st.late_results,
                "late_results_discarded": st.late_results_discarded,
                "keyframes_skipped_busy": st.keyframes_skipped_busy,
                "recognizer_errors": st.recognizer_errors, "segmenter_errors": st.segmenter_errors,
                "invalid_detections": st.invalid_detections,
            })
            rec = w.pipeline.recognizer
            if hasattr(rec, "missing_stamps"):
                vals["keyframes_without_detections"] = rec.missing_stamps
        return vals

    def _on_diagnostics(self) -> None:
        vals = self.diagnostics_values()
        level, message = 0, "ok"
        if vals["new_problems"] or vals.get("recognizer_errors"):
            level, message = 1, f"{vals['dropped_frames']} dropped, {vals['skipped_inputs']} skipped in total"
        msg = self.factory.diagnostics(self.get_clock().now().nanoseconds, f"{self.get_name()}: pipeline",
                                       level, message, vals)
        self._publish("diagnostics", self.factory.serialize(msg, DIAGNOSTICS_TYPE))


def run_node(params: Mapping[str, Any] | None = None, *, recognizer: Recognizer | None = None,
             segmenter: Segmenter | None = None, stop: threading.Event | None = None,
             context: Any = None, args: list[str] | None = None) -> int:
    """Run the node until ``stop`` is set (or SIGINT/SIGTERM in the main thread); for tests and scripts."""
    own = context is None
    if own:
        context = rclpy.Context()
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    try:
        node = AeroTrackNode(params, recognizer=recognizer, segmenter=segmenter, context=context)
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
    args = sys.argv if argv is None else ["aerotrack-node", *argv]
    if any(a in ("-h", "--help") for a in args[1:args.index("--ros-args")] if "--ros-args" in args) or \
            ("--ros-args" not in args and any(a in ("-h", "--help") for a in args[1:])):
        print(__doc__)
        return 0
    return run_node(args=args)


if __name__ == "__main__":
    sys.exit(main())
