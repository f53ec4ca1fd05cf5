"""The node's ROS parameters: declaration, descriptors, the set-parameters rules and the reconfigure cycle.

Runtime parameters (``RUNTIME_PARAMS``) apply from the next frame / keyframe in any state. Every other
parameter is *structural* (topics, back-ends, models, keyframe interval, ...): settable while the node
is unconfigured and applied at ``configure``; while inactive or active a change is refused with a
reason naming the cycle (deactivate, cleanup, set, configure). None is ``read_only``: rclpy refuses a
read-only parameter in every state, which would make the cycle impossible. rclpy's own
``qos_overrides.*`` parameters (QoSOverridingOptions) are start-up only by rclpy's design.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter

from aerotrack_ros.core.lia import LIA, LIAConfig
from aerotrack_ros.core.recognizer import RecognizerConfig, parse_query
from aerotrack_ros.params import (
    CORE_PARAMS,
    NODE_PARAMS,
    RETIRED,
    Param,
    Retired,
    backend_class,
    known_params,
    resolve,
    retired_doc,
    retired_params,
    unknown_hint,
)
from aerotrack_ros.ros.cli_args import is_ros_param

# Parameters that may change in any state; they apply from the next frame / keyframe.
RUNTIME_PARAMS = ({"query", "publish_overlay", "overlay_max_rate", "no_image_warn_s",
                   "recognizer.score_threshold", "recognizer.nms_iou", "recognizer.max_detections",
                   "recognizer.budget", "recognizer.class_names", "recognizer.label_aliases"}
                  | {f"lia.{f.name}" for f in dataclasses.fields(LIAConfig) if f.name not in LIA.STRUCTURAL})
STRUCTURAL_NOTE = "structural: settable while unconfigured, applies at configure"
RUNTIME_NOTE = "runtime: settable in any state, applies from the next frame"
BACKENDS = ("recognizer.backend", "segmenter.backend")
_TABLE: dict[str, Param] = {**CORE_PARAMS, **NODE_PARAMS}


def _known_for(params: Mapping[str, Any]) -> dict[str, Any]:
    return known_params(*(str(params.get(n, CORE_PARAMS[n].default)) for n in BACKENDS))


def check_backend_fields(settings: Any, kinds: set[str]) -> None:
    """The back-ends' own checks of their fields (their config dataclasses), without building them;
    ``kinds``: which of 'recognizer' / 'segmenter' to check."""
    from aerotrack_ros.backends import config_class, config_from_params

    for kind, name, fields in (("recognizer", settings.recognizer_backend, settings.recognizer_params),
                               ("segmenter", settings.segmenter_backend, settings.segmenter_params)):
        if kind in kinds:
            config_from_params(config_class(backend_class(kind, name)), dict(fields))


def bad_reason(exc: BaseException) -> str:
    return " ".join(str(exc).split()) if str(exc) else type(exc).__name__


def descriptor(name: str, default: Any, retired: Mapping[str, Retired] = RETIRED) -> ParameterDescriptor:
    """Description (with when the parameter applies; a retired one says so), ranges and choices; never
    ``read_only``. ``retired``: the retired parameters of the chosen back-ends."""
    p = _TABLE.get(name)
    doc = p.doc if p else f"{name.split('.')[0]} back-end field"
    retired = retired.get(name)
    if retired is not None:
        doc = f"{doc} ({retired_doc(retired)})" if p else retired_doc(retired)
    note = RUNTIME_NOTE if name in RUNTIME_PARAMS else STRUCTURAL_NOTE
    string_list = is_string_list(default)  # recognizer.class_names: a typed (string array) parameter
    d = ParameterDescriptor(description=f"{doc} [{note}]", dynamic_typing=not string_list)
    if string_list:
        d.type = Parameter.Type.STRING_ARRAY.value
    if p is not None and p.lo is not None and p.hi is not None and not isinstance(default, bool):
        if isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi), step=0.0)]
    if p is not None and p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    return d


def is_string_list(value: Any) -> bool:
    """A list of strings, the empty list too (``recognizer.class_names``); not ``geo.mount_rpy``'s numbers."""
    return isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)


def override(name: str, value: Any) -> Parameter:
    """A Python value as a parameter override (a list of strings, empty too, is a string array)."""
    if is_string_list(value):
        return Parameter(name, Parameter.Type.STRING_ARRAY, list(value))
    return Parameter(name, value=value)


class NodeParams:
    """Mixin of ``AeroTrackNode``: its parameters. Needs ``self._known`` (name → default of the declared
    pipeline parameters), ``self._explicit`` (names set on the command line or later), ``self.processor``."""

    _known: dict[str, Any]
    _explicit: set[str]
    _retired: Mapping[str, Retired] = RETIRED
    _declaring = False

    def value(self, name: str) -> Any:
        return self.get_parameter(name).value  # type: ignore[attr-defined]

    def lifecycle_state(self) -> str:
        return str(self._state_machine.current_state[1])  # type: ignore[attr-defined]

    def _declare(self, name: str, default: Any) -> Any:
        self._declaring = True
        try:
            if is_string_list(default):  # typed string array: an empty default has no type of its own
                value = self.declare_parameter(name, Parameter.Type.STRING_ARRAY,  # type: ignore[attr-defined]
                                               descriptor(name, default, self._retired)).value
                if value is None:
                    self.set_parameters([Parameter(name, Parameter.Type.STRING_ARRAY, list(default))])  # type: ignore[attr-defined]
                    value = list(default)
                return value
            return self.declare_parameter(name, default, descriptor(name, default, self._retired)).value  # type: ignore[attr-defined]
        finally:
            self._declaring = False

    def declare_pipeline_params(self) -> None:
        """Declare the parameters of the back-ends named by ``recognizer.backend`` / ``segmenter.backend``
        (their fields); at configure, the fields of back-ends no longer chosen are undeclared."""
        backends = [str(self.value(n)) for n in BACKENDS]
        known = known_params(*backends)
        self._retired = retired_params(*backends)
        for gone in set(getattr(self, "_known", {})) - set(known):
            self.undeclare_parameter(gone)  # type: ignore[attr-defined]
        self._known = known
        self._explicit &= set(known)
        for name, default in known.items():
            # a command-line override of a re-declared field counts as set
            if not self.has_parameter(name) and self._declare(name, default) != default:  # type: ignore[attr-defined]
                self._explicit.add(name)

    def settings_params(self, extra: Mapping[str, Any] | None = None,
                        known: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The explicitly set parameters (command line, params file, runtime changes; ``known``: the names
        in force, default the declared ones)."""
        known = self._known if known is None else known
        out = {k: self.value(k) for k in self._explicit if k in known}
        out.update(extra or {})
        return out

    def _refuse_structural(self, names: list[str]) -> SetParametersResult | None:
        state = self.lifecycle_state()
        structural = [n for n in names if n not in RUNTIME_PARAMS]
        if not structural or state == "unconfigured" or self._declaring:
            return None
        fq = self.get_fully_qualified_name()  # type: ignore[attr-defined]
        steps = "".join(f"ros2 lifecycle set {fq} {s}; "
                        for s in (("deactivate", "cleanup") if state == "active" else ("cleanup",)))
        return SetParametersResult(successful=False, reason=(
            f"{structural[0]} is structural: settable while unconfigured, applied at configure; the node is "
            f"{state}. Reconfigure cycle: {steps}ros2 param set {fq} {structural[0]} VALUE; "
            f"ros2 lifecycle set {fq} configure (then activate)"))

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        if self._declaring:  # this node declaring its own parameters (a back-end's fields at configure)
            return SetParametersResult(successful=True)
        changes = {}
        params = [p for p in params if not is_ros_param(p.name)]  # rclpy's own (use_sim_time, ...)
        for p in params:
            if p.name not in self._known:
                return SetParametersResult(successful=False, reason=f"unknown parameter {p.name!r}"
                                           + unknown_hint(p.name, list(self._known)))
            if p.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False, reason=f"parameter {p.name} cannot be unset "
                                           f"(set it to a value; default {self._known[p.name]!r})")
            if isinstance(self._known[p.name], str) and p.type_ != Parameter.Type.STRING:
                return SetParametersResult(successful=False, reason=f"parameter {p.name} must be a string, got "
                                           f"{p.type_.name.lower()} {p.value!r}")
            changes[p.name] = p.value
        refused = self._refuse_structural(list(changes))
        if refused is not None:
            return refused
        # the back-ends set now (their fields are declared at configure): validate against their fields
        known = _known_for({**{n: self.value(n) for n in BACKENDS}, **changes})
        try:
            if "query" in changes and getattr(self, "pipeline", None) is not None:
                parse_query(str(changes["query"]))
            settings = resolve(self.settings_params(changes, known))
            check_backend_fields(settings, {n.split(".")[0] for n in changes})
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=bad_reason(exc))
        self._explicit.update(changes)
        self._stage(changes, settings)
        return SetParametersResult(successful=True)

    def _stage(self, changes: Mapping[str, Any], settings: Any) -> None:
        """Runtime changes to the running frame path (inactive / unconfigured: the next activation builds
        from the parameters)."""
        staged: dict[str, Any] = {}
        if "query" in changes:
            staged["query"] = str(changes["query"])
        if any(n.startswith("recognizer.") for n in changes):
            staged["recognizer"] = RecognizerConfig(**dataclasses.asdict(settings.recognizer))
            staged["recognizer_fields"] = dict(settings.recognizer_params)  # the back-end's threshold follows
        if any(n.startswith("lia.") for n in changes):
            staged["lia"] = settings.lia
        for key in ("overlay_max_rate", "publish_overlay"):
            if key in changes:
                staged[key] = changes[key]
        processor = getattr(self, "processor", None)
        if processor is not None:
            processor.stage(**staged)
