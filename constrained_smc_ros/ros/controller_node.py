"""``controller_node``: Algorithm 1 with computed torque, as a ROS 2 lifecycle node.

Node name ``constrained_smc_controller``.  Subscribes ``joint_states``, ``joint_reference``,
``velocity_bounds`` and ``velocity_bounds_override``; publishes torques on
``effort_controller/commands`` (Float64MultiArray in ``joints`` order, as ros2_control's effort
forward controllers expect) from a timer at ``rate_hz`` using the newest state, its internal
state on ``controller_state`` and health on ``/diagnostics``.

Joints: ``joints`` (any number, the command order).  ``joint_states`` is read by name, so it
may carry other joints too (a gripper's); a controlled joint that is missing, non-finite or
named twice rejects the message.  Model: ``model: two_link`` (Appendix I, ``model.*``
parameters) or ``model: urdf`` (Pinocchio, from the ``robot_description`` parameter or, when it
is empty, the latched ``robot_description`` topic); joints that are not controlled are locked in
the model at their first measured positions.  A URDF's ``<limit velocity>`` is a ceiling always
obeyed (with ``max_velocity`` and the bound topics, by min); ``<limit effort>`` is checked
(peak commanded torque in diagnostics) and, with ``effort_limits: urdf``, saturates.

Inputs take publishers of any usual QoS (:class:`~constrained_smc_ros.ros.node_common.InputTopic`).
A bound topic named in ``required_bound_sources``, or with a publisher (the graph is read every
``GRAPH_PERIOD_S`` and before the first command of an activation), counts as
``fallback_velocity_bound`` until its first valid message: a bound not heard yet is never "no
bound".  Publishers of a wrong message type are reported as ERROR in ``/diagnostics``.

Lifecycle: configure reads and checks the parameters, activate starts commanding, deactivate
sends the safe command and stops; ``autostart`` (default true) goes to active by itself.

Safe command (deactivate, shutdown, no valid state for ``state_timeout``): gravity compensation
``tau = g(q_last)`` of the nominal model at the last valid pose.  Without feedback no velocity
can be controlled; zero torque would let the arm fall; a held gravity torque keeps it where it
is (up to the unknown payload and friction) while the drive's brake or command timeout engages.
"""

from __future__ import annotations

import math
import time
from array import array
from typing import Dict, List, Optional, Tuple

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import State, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from geometry_msgs.msg import Wrench
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from constrained_smc_ros.core import compiled
from constrained_smc_ros.core.bounds import BoundArbiter
from constrained_smc_ros.formats.cdr import JointState as CdrJointState
from constrained_smc_ros.formats.cdr import JointStateReader, MalformedMessage
from constrained_smc_ros.core.command_validity import command_hold_s
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.core.delay_compensation import DEFAULT_MAX_HORIZON_S, StatePredictor
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.ros.node_common import (
    QOS_COMMAND,
    QOS_STREAM,
    VALID_FOR_PREFIX,
    InputTopic,
    ParameterError,
    QosIncidents,
    check_joints,
    check_non_negative,
    check_per_joint,
    check_positive,
    declare,
    run_node,
)
from constrained_smc_ros.parameters.shared import (ARM_DEFAULTS, MODEL_DEFAULTS, SMC_DEFAULTS, SMC_DESCRIPTIONS, effort_saturation, model_from_values,
                     smc_from_values, uncertainty_from_values, velocity_ceiling)
from constrained_smc_ros.core.gain_check import gains_for_model
from constrained_smc_ros.core.robustness import nominal_terms, sample_configurations
from constrained_smc_ros.core.smc import MODE_NAMES
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S

SOURCES = ("velocity_bounds", "velocity_bounds_override")
#: how often the ROS graph is read for bound publishers and wrong-typed publishers (s)
GRAPH_PERIOD_S = 0.1
#: parameters that may change while running (validated, applied at the next control step);
#: the per-joint overrides ``gains.<joint>.<name>`` of these may change too
PER_JOINT = tuple(SMC_DEFAULTS) + ("bound_margin",)
RUNTIME = PER_JOINT + ("max_velocity", "fallback_velocity_bound")
MODELS = ("two_link", "urdf")


class ConstrainedSmcController(LifecycleNode):
    """Thin ROS shell around :class:`ConstrainedController` and :class:`BoundArbiter`."""

    def __init__(self) -> None:
        super().__init__("constrained_smc_controller")
        d = self._declare_all()
        self.executor_kind = str(d["executor"])
        if d["trigger"] not in ("timer", "state"):
            raise ParameterError(f"parameter 'trigger' must be 'timer' or 'state', got {d['trigger']!r}")
        self._trigger_state = d["trigger"] == "state"
        self.stop_requested = False
        self.exit_code = 0
        self.ctrl: Optional[ConstrainedController] = None
        self.cfg: Optional[Dict[str, object]] = None
        self.model: Optional[RobotModel] = None
        self._model_error = ""  # why the urdf model is not built yet (diagnostics)
        self._locks_pending = False  # lock the uncontrolled joints at their first measured positions
        self._pending_payload: Optional[Tuple[float, float, float]] = None  # a payload before the model
        self._terms = None  # (key, samples, NominalTerms) of the robustness check, cached
        self.arbiter: Optional[BoundArbiter] = None
        self._active = False
        self._timer = None
        self._diag_timer = None
        # newest accepted inputs
        self._q: Optional[List[float]] = None
        self._qd: List[float] = []
        self._t_state = -math.inf
        self._stamp_state = -math.inf
        self._state_tag = 0
        self._w: Optional[List[float]] = None
        self._stamp_ref = -math.inf
        self._name_cache: Dict[Tuple[str, ...], Optional[Tuple[int, ...]]] = {}
        self._state_reader = JointStateReader(derive=self._index)  # joint_states from its bytes
        self.rejected = {"joint_states": 0, "joint_reference": 0, "velocity_bounds": 0,
                         "velocity_bounds_override": 0, "robot_description": 0, "payload": 0}
        self._reject_logged: Dict[str, float] = {}
        self._inputs: Dict[str, InputTopic] = {}
        self._graph_timer = None
        self._first_pending = False  # the first command of an activation: read the graph, log the bounds
        self._wrong_types: Dict[str, List[str]] = {}  # input topic -> its wrong-typed publishers, now
        self._wrong_types_logged = set()
        self._stale = False
        self._steps_without_state = 0
        self._tick_count = 0
        self._ticks = array("d", [0.0] * 4096)
        self._pending_params = None
        self._eff = None  # newest effective (upper, lower, upper_dot, lower_dot), for diagnostics
        self._predictor: Optional[StatePredictor] = None  # delay compensation (configure builds it)
        self._stale_ages_logged = 0
        self._diag_prev = (0, 0, 0)  # (tick, saturation, clamp) counts at the previous report
        self._io = []  # publishers and subscriptions made by configure, destroyed by cleanup
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._starting = bool(d["autostart"])
        if d["autostart"]:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(self._config_error)
            self.trigger_activate()
        self._starting = False

    # -- parameters ---------------------------------------------------------------------------
    def _declare_all(self) -> Dict[str, object]:
        d: Dict[str, object] = {}
        d["joints"] = declare(self, "joints", ["joint1", "joint2"], "joint names, command order", True)
        d["model"] = declare(self, "model", "two_link",
                             "nominal model: two_link (Appendix I, model.* parameters) or urdf (Pinocchio)", True)
        d["robot_description"] = declare(self, "robot_description", "",
                                         "URDF string for model urdf; empty: the latched robot_description topic",
                                         True)
        d["armature"] = declare(self, "armature", ARM_DEFAULTS["armature"],
                                "model urdf: rotor inertia per joint, kg m^2 (one value or one per joint)", True)
        d["compensate_urdf_friction"] = declare(
            self, "compensate_urdf_friction", ARM_DEFAULTS["compensate_urdf_friction"],
            "model urdf: add the URDF's <dynamics damping friction> to the torque", True)
        d["payload_link"] = declare(self, "payload_link", ARM_DEFAULTS["payload_link"],
                                    "model urdf: a payload Wrench (world frame, N) on the payload topic acts at "
                                    "this link and is compensated; '' = none", True)
        d["uncertainty.derive"] = declare(
            self, "uncertainty.derive", ARM_DEFAULTS["uncertainty.derive"],
            "derive psi_max, gamma_min, gamma_max per joint from the uncertainty.* below and the model "
            "(docs/theory.md); a gains.<joint>.<name> override still wins", True)
        d["uncertainty.mass_error"] = declare(self, "uncertainty.mass_error", ARM_DEFAULTS["uncertainty.mass_error"],
                                              "relative error of the links' masses and inertias, in [0, 1)", True)
        d["uncertainty.joint_friction_nm"] = declare(
            self, "uncertainty.joint_friction_nm", ARM_DEFAULTS["uncertainty.joint_friction_nm"], "Coulomb friction the model does not know (N m), "
            "one value or one per joint", True)
        d["uncertainty.joint_damping_nm_s"] = declare(
            self, "uncertainty.joint_damping_nm_s", ARM_DEFAULTS["uncertainty.joint_damping_nm_s"], "viscous friction the model does not know "
            "(N m s/rad), one value or one per joint", True)
        d["uncertainty.payload_kg"] = declare(self, "uncertainty.payload_kg", ARM_DEFAULTS["uncertainty.payload_kg"],
                                              "a mass the tool may carry unannounced (kg)", True)
        d["uncertainty.payload_link"] = declare(self, "uncertainty.payload_link", ARM_DEFAULTS["uncertainty.payload_link"],
                                                "where that mass hangs; '' = the tool end", True)
        d["uncertainty.samples"] = declare(self, "uncertainty.samples", ARM_DEFAULTS["uncertainty.samples"],
                                           "configurations sampled inside the joint limits for the "
                                           "derivation and the start-up check", True)
        d["robustness_check"] = declare(
            self, "robustness_check", ARM_DEFAULTS["robustness_check"],
            "start-up check of k_r T against the margin and of the peak torque against the effort limits: "
            "refuse (an error stops the start), warn, or off", True)
        d["rate_hz"] = declare(self, "rate_hz", ARM_DEFAULTS["rate_hz"], "control rate (Hz), > 0", True)
        d["executor"] = declare(self, "executor", "events", "events (EventsExecutor) or single", True)
        d["autostart"] = declare(self, "autostart", True, "configure and activate at start-up", True)
        d["trigger"] = declare(self, "trigger", "timer",
                               "timer: a control step every 1/rate_hz on the newest state; state: a step on "
                               "every accepted joint state (least delay; the timer then only watches for "
                               "a lost state stream)", True)
        for name, default in SMC_DEFAULTS.items():
            d[name] = declare(self, name, default, SMC_DESCRIPTIONS[name])
        d["bound_margin"] = declare(self, "bound_margin", ARM_DEFAULTS["bound_margin"],
                                    "l - eta of eq. (66) (rad/s), > 0")
        d["max_velocity"] = declare(self, "max_velocity", ARM_DEFAULTS["max_velocity"],
                                    "always-active velocity ceiling (rad/s): one value or one per joint; "
                                    "a URDF velocity limit below it wins")
        d["fallback_velocity_bound"] = declare(self, "fallback_velocity_bound", 0.2,
                                               "bound a timed-out source counts as (rad/s), > 0")
        d["velocity_bounds_timeout"] = declare(self, "velocity_bounds_timeout", 0.1,
                                               "timeout of velocity_bounds (s); 0 = holds", True)
        d["required_bound_sources"] = declare(
            self, "required_bound_sources", ["velocity_bounds"],
            "bound topics that must deliver a first bound: until then each counts as "
            "fallback_velocity_bound (a topic with a publisher is waited for too); [] = none", True)
        d["velocity_bounds_override_timeout"] = declare(self, "velocity_bounds_override_timeout", 0.0,
                                                        "timeout of velocity_bounds_override (s); 0 = holds", True)
        d["state_timeout"] = declare(self, "state_timeout", 0.05, "no valid joint state for this long (s) -> safe hold", True)
        d["diagnostics_period"] = declare(self, "diagnostics_period", 1.0,
                                          "period of the /diagnostics status (s); its counts are per period", True)
        d["delay_compensation"] = declare(
            self, "delay_compensation", True,
            "predict the state to the instant the torque acts (age of the joint state by its stamp + "
            "actuation_delay) with the nominal model, and run the law on it; false with a lock-step "
            "simulator (its world waits; its stamps are simulated time)", True)
        d["actuation_delay"] = declare(self, "actuation_delay", 0.0,
                                       "from sending a command to its effect on the robot (s), an upper "
                                       "estimate (fieldbus, drive); with delay_compensation", True)
        d["actuation_delay_min"] = declare(self, "actuation_delay_min", 0.0,
                                           "the least time from sending a command to its effect (s, <= "
                                           "actuation_delay): a command's validity counts from there", True)
        d["command_validity_margin"] = declare(
            self, "command_validity_margin", 0.001,
            "each command carries its validity (layout.dim[0].label valid_for_us=): the age of its state "
            "+ actuation_delay_min + how long it may act before a joint could reach its bound, at most "
            "actuation_delay + one period + this margin (s); a drive that reads it brakes after that", True)
        d["max_prediction_horizon"] = declare(
            self, "max_prediction_horizon", DEFAULT_MAX_HORIZON_S,
            "bound on the prediction horizon (s); a joint state older than this predicts over "
            "actuation_delay only (its stamp is not on this clock)", True)
        d["effort_limits"] = declare(self, "effort_limits", ARM_DEFAULTS["effort_limits"],
                                     "torque saturation (N m): one value or one per joint, 0 = none; "
                                     "or 'urdf' for the URDF's <limit effort>", True)
        d["state_publish_divider"] = declare(self, "state_publish_divider", 10,
                                             "publish controller_state every n-th step", True)
        for name, default in MODEL_DEFAULTS.items():
            d["model." + name] = declare(self, "model." + name, default, f"nominal model {name}, Table II", True)
        # per-joint overrides gains.<joint>.<name>, declared only where the user gave one
        self._override_names: List[str] = []
        joints = [str(j) for j in (d["joints"] or [])]
        for full in sorted(getattr(self, "_parameter_overrides", {})):
            if not full.startswith("gains."):
                continue
            parts = full.split(".")
            if len(parts) != 3 or parts[1] not in joints or parts[2] not in PER_JOINT:
                raise ParameterError(
                    f"parameter '{full}': per-joint overrides are gains.<joint>.<name> with a joint of "
                    f"{joints} and a name of {list(PER_JOINT)}")
            default = SMC_DEFAULTS.get(parts[2], PAPER_MARGIN_RAD_S)
            d[full] = declare(self, full, default, f"{parts[2]} of joint {parts[1]} (overrides {parts[2]})")
            self._override_names.append(full)
        return d

    def _values(self, overrides: Optional[Dict[str, object]] = None) -> Dict[str, object]:
        values = {name: self.get_parameter_or(name).value for name in self._parameters}
        if overrides:
            values.update(overrides)
        return values

    def _check(self, v: Dict[str, object]):
        """Validate a complete parameter set; return the core objects or raise ParameterError.
        The urdf model itself is built by configure (or when robot_description arrives)."""
        kind = str(v["model"])
        if kind not in MODELS:
            raise ParameterError(f"parameter 'model' must be one of {list(MODELS)}, got {kind!r}")
        joints = check_joints("joints", v["joints"], expected=2 if kind == "two_link" else None)
        n = len(joints)
        rate = check_positive("rate_hz", v["rate_hz"])
        smc = []
        for joint in joints:  # shared values, then gains.<joint>.<name> where given
            values = dict(v)
            for name in PER_JOINT:
                values[name] = v.get(f"gains.{joint}.{name}", v[name])
            try:
                smc.append(smc_from_values(values))
            except ValueError as exc:
                where = f" (joint {joint})" if any(f"gains.{joint}." in k for k in self._override_names) else ""
                raise ParameterError(f"parameter '{str(exc).split()[0]}'{where}: {exc}") from None
        margin = [check_positive(f"gains.{j}.bound_margin", v.get(f"gains.{j}.bound_margin", v["bound_margin"]))
                  for j in joints]
        maxv = check_per_joint("max_velocity", v["max_velocity"], n)
        fallback = check_positive("fallback_velocity_bound", v["fallback_velocity_bound"])
        t_funnel = check_non_negative("velocity_bounds_timeout", v["velocity_bounds_timeout"])
        t_override = check_non_negative("velocity_bounds_override_timeout", v["velocity_bounds_override_timeout"])
        state_timeout = check_positive("state_timeout", v["state_timeout"])
        diag_period = check_positive("diagnostics_period", v["diagnostics_period"])
        required = [str(x) for x in (v["required_bound_sources"] or []) if str(x)]
        unknown = [x for x in required if x not in SOURCES]
        if unknown:
            raise ParameterError(f"parameter 'required_bound_sources' may name {list(SOURCES)}, got {unknown}")
        limits = v["effort_limits"]
        if isinstance(limits, str):
            if limits != "urdf" or kind != "urdf":
                raise ParameterError(f"parameter 'effort_limits' may be the string 'urdf' only with model urdf, "
                                     f"else numbers (0 = none), got {limits!r}")
        else:
            limits = check_per_joint("effort_limits", limits, n, strict=False)
            if any(x > 0.0 for x in limits) and not all(x > 0.0 for x in limits):
                raise ParameterError(f"parameter 'effort_limits' must be all > 0 or all 0, got {limits}")
        divider = int(v["state_publish_divider"])
        if divider < 1:
            raise ParameterError(f"parameter 'state_publish_divider' must be >= 1, got {divider}")
        armature = check_per_joint("armature", v["armature"], n, strict=False)
        payload_link = str(v["payload_link"])
        if kind == "two_link":
            if any(armature) or payload_link:
                raise ParameterError("parameters 'armature' and 'payload_link' need model urdf "
                                     "(the two-link model of Table II has neither)")
            try:
                two_link = model_from_values({k: v["model." + k] for k in MODEL_DEFAULTS})
            except ValueError as exc:
                raise ParameterError(f"parameter 'model.{str(exc).split()[0]}': {exc}") from None
        else:
            two_link = None
        check = str(v["robustness_check"])
        if check not in ("refuse", "warn", "off"):
            raise ParameterError(f"parameter 'robustness_check' must be refuse, warn or off, got {check!r}")
        try:
            unc = uncertainty_from_values(v, n)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        samples = int(v["uncertainty.samples"])
        if samples < 1:
            raise ParameterError(f"parameter 'uncertainty.samples' must be >= 1, got {samples}")
        overridden = {(j, name) for j in joints for name in PER_JOINT if f"gains.{j}.{name}" in v}
        # the timer: every control step (trigger timer), or only the watchdog (trigger state), which
        # needs no 1 kHz: every 5 ms or a fifth of state_timeout (a 1 kHz timer costs ~4 % of a core)
        watchdog = 1.0 / rate if not self._trigger_state else max(1.0 / rate, min(0.005, state_timeout / 5.0))
        stale_steps = max(1, int(math.ceil(state_timeout / watchdog - 1e-9)))
        actuation_delay = check_non_negative("actuation_delay", v["actuation_delay"])
        horizon = check_positive("max_prediction_horizon", v["max_prediction_horizon"])
        validity_margin = check_non_negative("command_validity_margin", v["command_validity_margin"])
        delay_min = check_non_negative("actuation_delay_min", v["actuation_delay_min"])
        if delay_min > actuation_delay:
            raise ParameterError(f"parameter 'actuation_delay_min' ({delay_min} s) must not exceed "
                                 f"'actuation_delay' ({actuation_delay} s)")
        if actuation_delay > horizon:
            raise ParameterError(f"parameter 'actuation_delay' ({actuation_delay} s) must not exceed "
                                 f"'max_prediction_horizon' ({horizon} s)")
        return dict(kind=kind, check=check, unc=unc, derive=bool(v["uncertainty.derive"]), samples=samples,
                    overridden=overridden, joints=joints, rate=rate, timer_period=watchdog, stale_steps=stale_steps,
                    smc=smc, margin=margin,
                    maxv=maxv, fallback=fallback, t_funnel=t_funnel, t_override=t_override,
                    state_timeout=state_timeout, diag_period=diag_period, limits=limits, divider=divider,
                    two_link=two_link,
                    armature=armature, payload_link=payload_link, description=str(v["robot_description"]),
                    compensate=bool(v["compensate_urdf_friction"]), required=tuple(required),
                    delay_compensation=bool(v["delay_compensation"]), actuation_delay=actuation_delay,
                    max_horizon=horizon, actuation_delay_min=delay_min,
                    validity_cap=actuation_delay - delay_min + 1.0 / rate + validity_margin)

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        if self.cfg is None:  # not configured yet: configure will check them
            return SetParametersResult(successful=True)
        bad = [n for n in changes if n not in RUNTIME and n not in self._override_names]
        if bad:
            return SetParametersResult(successful=False, reason=f"parameter(s) {bad} can only be set at start-up")
        try:
            cfg = self._check(self._values(changes))
            if self.model is not None:  # the same derivation and check as at start-up
                cfg["smc"], _ = self._robust_params(cfg, self.model)
        except (ParameterError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending_params = cfg  # applied at the next control step
        return SetParametersResult(successful=True)

    def _apply_runtime(self, cfg) -> None:
        if self.ctrl is not None:
            self.ctrl.set_params(cfg["smc"])
            self.ctrl.set_margin(cfg["margin"])
        a = self.arbiter
        ceiling, names = velocity_ceiling(cfg["maxv"], self.model)
        a.ceiling = ceiling + list(ceiling)
        a.ceiling_names = names + list(names)
        a.fallback = cfg["fallback"]
        a.eta_dot_max = min(p.eta_dot_max for p in cfg["smc"])
        a.rise_rate = a.eta_dot_max
        self._psi = tuple(p.psi_max for p in cfg["smc"])  # the commands' validity (command_validity.py)
        self.cfg = cfg

    def _fail(self, text: str) -> TransitionCallbackReturn:
        self._config_error = text
        if not self._starting:  # at start-up, run_node prints the one error line
            self.get_logger().error(text)
        return TransitionCallbackReturn.FAILURE

    def _build_model(self, cfg, description: str) -> RobotModel:
        """The nominal model (ValueError with the reason if the URDF does not fit ``joints``)."""
        if cfg["kind"] == "two_link":
            return TwoLinkModel(cfg["two_link"], cfg["joints"])
        from constrained_smc_ros.models.urdf import UrdfModel  # Pinocchio: only for model urdf

        return UrdfModel(description, cfg["joints"], armature=cfg["armature"],
                         compensate_friction=cfg["compensate"])

    def _robust_params(self, cfg, model: RobotModel):
        """Per-joint gains (derived from ``uncertainty.*`` if asked) and the start-up check of
        :mod:`constrained_smc_ros.core.gain_check`; ``ValueError`` if the check refuses them."""
        ceiling = tuple(velocity_ceiling(cfg["maxv"], model)[0])
        key = (ceiling, cfg["samples"], cfg["unc"].payload_link)
        if self._terms is None or self._terms[0] != key:
            include = [self._q] if self._q is not None else []
            samples = sample_configurations(model, cfg["samples"], include=include)
            self._terms = (key, samples, nominal_terms(model, ceiling, samples, cfg["unc"].payload_link))
        _, samples, terms = self._terms
        keep = [(j, k) for j, joint in enumerate(cfg["joints"]) for k in ("psi_max", "gamma_min", "gamma_max")
                if (joint, k) in cfg["overridden"]]
        return gains_for_model(model, cfg["smc"], cfg["unc"], cfg["derive"], cfg["margin"], 1.0 / cfg["rate"],
                               ceiling, samples, terms, effort_saturation(cfg["limits"], model), keep, cfg["check"])

    def _install_model(self, model: RobotModel) -> None:
        """Build the controller on ``model``; set ceilings and effort limits from it.
        ``ValueError`` if the robustness check refuses the gains."""
        cfg = self.cfg
        self._terms = None
        smc, checks = self._robust_params(cfg, model)
        cfg["smc"] = smc
        log = self.get_logger()
        for c in checks:
            if c.level != "ok":
                (log.error if c.level == "error" else log.warn)(c.message)
        if cfg["derive"]:
            log.info("gains from the stated uncertainty: " + ", ".join(
                f"{j} psi_max {p.psi_max:.3g}, gamma [{p.gamma_min:.3g}, {p.gamma_max:.3g}]"
                for j, p in zip(cfg["joints"], smc)))
        self.model = model
        effort = effort_saturation(cfg["limits"], model)
        if cfg["limits"] == "urdf" and not all(math.isfinite(x) for x in effort):
            missing = [j for j, x in zip(cfg["joints"], effort) if not math.isfinite(x)]
            log.warn(f"effort_limits urdf: no <limit effort> for {missing}: not saturated")
        if effort is not None and any(math.isfinite(x) for x in effort):
            log.warn(f"effort limits {[round(x, 3) for x in effort]} N m: the velocity guarantee holds only "
                     "while the law's torque demand stays inside them")
        else:
            effort = None
        self.ctrl = ConstrainedController(cfg["smc"], model, cfg["margin"], effort_limits_nm=effort)
        # issue 11: the state predicted to the instant the torque acts (docs/timing.md)
        self._predictor = (StatePredictor(model, cfg["actuation_delay"], cfg["max_horizon"], step_s=1.0 / cfg["rate"])
                           if cfg["delay_compensation"] else None)
        self._stale_ages_logged = 0
        self._apply_runtime(cfg)
        self._locks_pending = bool(getattr(model, "locked_joint_names", ()))
        if self._pending_payload is not None and cfg["payload_link"]:
            model.set_payload(cfg["payload_link"], self._pending_payload)
        ceiling, names = velocity_ceiling(cfg["maxv"], model)
        self.get_logger().info(
            f"model {cfg['kind']}: joints {cfg['joints']}, velocity ceiling "
            f"{[round(c, 4) for c in ceiling]} rad/s ({', '.join(sorted(set(names)))}), effort limits "
            f"{[round(x, 3) for x in model.effort_limits]} N m")

    # -- lifecycle ----------------------------------------------------------------------------
    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Read and check every parameter; build the controller, the bound arbiter and the I/O."""
        try:
            cfg = self._check(self._values())
        except ParameterError as exc:
            return self._fail(str(exc))
        self.cfg = cfg
        self.joints = cfg["joints"]
        n = len(self.joints)
        self.arbiter = BoundArbiter(n, cfg["maxv"], min(p.eta_dot_max for p in cfg["smc"]),
                                    {"velocity_bounds": cfg["t_funnel"], "velocity_bounds_override": cfg["t_override"]},
                                    fallback=cfg["fallback"])
        for name in cfg["required"]:
            self.arbiter.expect(name, True)
        self.model = self.ctrl = None
        self._model_error = ""
        if cfg["kind"] == "two_link" or cfg["description"]:
            try:
                self._install_model(self._build_model(cfg, cfg["description"]))
            except (ValueError, ImportError) as exc:
                return self._fail(f"model {cfg['kind']}: {exc}")
        else:
            self._model_error = "waiting for robot_description"
        self.incidents = QosIncidents(self.get_logger())
        self._cmd_pub = self.create_publisher(Float64MultiArray, "effort_controller/commands", QOS_COMMAND)
        self._state_pub = self.create_publisher(Float64MultiArray, "controller_state", QOS_STREAM)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", QOS_STREAM)
        # inputs take publishers of any usual QoS (docs/topics.md); a latched one reaches us late too
        inc = self.incidents
        self._inputs = {
            # the 1 kHz stream read from its bytes (cdr.py: a third of its cost is the
            # message objects rclpy would build)
            "joint_states": InputTopic(self, JointState, "joint_states", self._on_state, raw=True, incidents=inc),
            "joint_reference": InputTopic(self, JointState, "joint_reference", self._on_reference,
                                          latched=True, reliable=True, incidents=inc),
            # (a lost message of the manager's send-on-delta stream is replaced by its next
            # heartbeat, 20 ms; a reliable reader here broke the override's rejection counting
            # under load, test_faults, not yet understood)
            "velocity_bounds": InputTopic(self, Float64MultiArray, "velocity_bounds",
                                          lambda m: self._on_bounds("velocity_bounds", m),
                                          latched=True, incidents=inc),
            "velocity_bounds_override": InputTopic(self, Float64MultiArray, "velocity_bounds_override",
                                                   lambda m: self._on_bounds("velocity_bounds_override", m),
                                                   latched=True, reliable=True, incidents=inc),
        }
        if self.model is None:
            self._inputs["robot_description"] = InputTopic(self, String, "robot_description", self._on_description,
                                                           latched=True, reliable=True, incidents=inc)
        if cfg["payload_link"]:
            self._inputs["payload"] = InputTopic(self, Wrench, "payload", self._on_payload,
                                                 latched=True, reliable=True, incidents=inc)
        self._io = [self._cmd_pub, self._state_pub, self._diag_pub]
        for topic in self._inputs.values():
            self._io += topic.subscriptions
        self._cmd = Float64MultiArray()
        # the command's validity travels in its layout: ros2_control's forward controllers read only data
        self._valid_dim = MultiArrayDimension(label=VALID_FOR_PREFIX + "0", size=n, stride=n)
        self._cmd.layout.dim = [self._valid_dim]
        self._state_msg = Float64MultiArray()
        k = len(STATE_FIELDS)
        self._state_msg.layout.dim = [MultiArrayDimension(label="joint", size=n, stride=n * k),
                                      MultiArrayDimension(label=",".join(STATE_FIELDS), size=k, stride=1)]
        self._state_buf = [0.0] * (n * k)
        self.get_logger().info(
            f"configured: joints {self.joints}, {cfg['rate']:g} Hz, a0 = "
            f"{', '.join(f'{p.a0:.4g}' for p in cfg['smc'][:1])} 1/s, margin "
            f"{', '.join(f'{m:.4f}' for m in sorted(set(cfg['margin'])))} rad/s; Algorithm 1 "
            + ("compiled" if compiled.ALGORITHM1 is not None else
               "in its Python reference (constrained_smc_ros/core/_algorithm1.c not built: see compiled.py)")
            + ("" if self.model is not None else "; waiting for robot_description"))
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Start the control timer and diagnostics."""
        self._active = True
        self._first_pending = True
        if self._predictor is not None:  # the drive braked meanwhile: no command is in flight
            self._predictor.reset()
        self._timer = self.create_timer(self.cfg["timer_period"], self._tick)
        self._diag_timer = self.create_timer(self.cfg["diag_period"], self._publish_diagnostics)
        self._graph_timer = self.create_timer(GRAPH_PERIOD_S, self._poll_graph)
        self.get_logger().info("active: commanding torques")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Stop commanding; send the safe command once."""
        self._stop_timers()
        self.send_safe_command()
        self.get_logger().info("inactive: safe command sent")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Forget the configuration: destroy the I/O and the core objects (configure builds them again)."""
        for entity in self._io:
            if hasattr(entity, "publish"):
                self.destroy_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self._io = []
        self._inputs = {}
        self.ctrl = self.arbiter = self.model = self.cfg = self._predictor = None
        self._q, self._w, self._eff = None, None, None
        self._t_state = self._stamp_state = self._stamp_ref = -math.inf
        self._stale = False
        self._steps_without_state = 0
        self.get_logger().info("unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def _stop_timers(self) -> None:
        self._active = False
        for t in (self._timer, self._diag_timer, self._graph_timer):
            if t is not None:
                self.destroy_timer(t)
        self._timer = self._diag_timer = self._graph_timer = None

    def on_exit(self) -> None:
        """Shutdown: a last safe command while the context is still valid."""
        if self._active:
            self._stop_timers()
            self.send_safe_command()
            # the process exits next: give reliable readers (a ros2_control effort controller)
            # the chance to acknowledge it, else a lost sample could not be repaired
            self._cmd_pub.wait_for_all_acked(Duration(seconds=0.2))

    def send_safe_command(self) -> None:
        """Gravity compensation at the last valid pose (nothing if no state was ever received)."""
        if self._q is None or self.ctrl is None:
            return
        tau = self.model.gravity(self._q)
        self._cmd.data = tau
        self._cmd.layout.data_offset = 0  # not built from a state
        self._cmd_pub.publish(self._cmd)
        if self._predictor is not None:  # it acts like any other command
            self._predictor.record(time.time(), tau)

    # -- inputs -------------------------------------------------------------------------------
    def _index(self, names) -> Optional[Tuple[int, ...]]:
        """Where each controlled joint is in a message's ``name`` list; ``None`` if one is
        missing or named twice (other joints may be there)."""
        key = tuple(names)
        if key in self._name_cache:
            return self._name_cache[key]
        idx: Optional[Tuple[int, ...]] = None
        if all(key.count(j) == 1 for j in self.joints):
            idx = tuple(key.index(j) for j in self.joints)
        if len(self._name_cache) < 16:
            self._name_cache[key] = idx
        return idx

    def _names_problem(self, names) -> str:
        missing = [j for j in self.joints if j not in names]
        twice = sorted({j for j in self.joints if list(names).count(j) > 1})
        return (f"missing {missing}" if missing else f"named twice {twice}") + f" of joints {self.joints}"

    def _reject(self, topic: str, why: str) -> None:
        """Count a rejected message; log at most one line per second per topic (rclpy's own
        throttling is per call site, so one topic's burst would hide another topic's rejections)."""
        self.rejected[topic] += 1
        now = time.monotonic()
        if now - self._reject_logged.get(topic, -math.inf) >= 1.0:
            self._reject_logged[topic] = now
            self.get_logger().warn(f"rejected {topic}: {why} ({self.rejected[topic]} so far)")

    def _on_state(self, raw: bytes) -> None:
        try:
            msg = self._state_reader.read(raw)
        except MalformedMessage as exc:
            return self._reject("joint_states", str(exc))
        idx = msg.derived  # self._index(msg.name), cached per name list
        if idx is None:
            return self._reject("joint_states", self._names_problem(msg.name))
        n = len(msg.name)
        pos, vel = msg.position, msg.velocity
        if len(pos) != n or len(vel) != n:
            return self._reject("joint_states", f"{n} names but {len(pos)} positions, {len(vel)} velocities")
        q = [pos[i] for i in idx]
        qd = [vel[i] for i in idx]
        if not math.isfinite(math.fsum(q) + math.fsum(qd)):  # NaN or inf anywhere in a controlled joint
            return self._reject("joint_states", "non-finite position or velocity")
        sec, nanosec = msg.sec, msg.nanosec
        stamp = sec + 1e-9 * nanosec
        if stamp < self._stamp_state:
            return self._reject("joint_states", f"stamp {stamp:.6f} older than the last accepted one")
        if self._locks_pending:
            self._lock_joints(msg)
        self._stamp_state = stamp
        # tag of the state a command is built from (low 32 bits of its stamp in us), sent in the
        # command's layout.data_offset: lets a simulator pair each command with its state
        # (ros2_control's forward controllers read only `data`)
        self._state_tag = ((sec * 1_000_000 + nanosec // 1000) & 0xFFFFFFFF) or 1
        self._q = q
        self._qd = qd
        self._t_state = time.monotonic()
        self._steps_without_state = 0
        if self._trigger_state and self._active and self._w is not None:
            if self._stale:
                self._stale = False
                self.get_logger().info("joint states are back: control resumed")
            self._control(self._t_state)

    def _lock_joints(self, msg: CdrJointState) -> None:
        """Once: lock the joints the model does not control at their measured positions."""
        self._locks_pending = False
        names = self.model.locked_joint_names
        measured = {n: p for n, p in zip(msg.name, msg.position) if n in names and math.isfinite(p)}
        try:
            self.model.set_locked_positions(measured)
        except ValueError as exc:
            self.get_logger().error(f"could not lock the uncontrolled joints: {exc}")
            return
        missing = [n for n in names if n not in measured]
        self.get_logger().info(
            f"uncontrolled joints locked in the model at {({n: round(p, 4) for n, p in measured.items()})} rad"
            + (f"; not in joint_states, locked at 0: {missing}" if missing else ""))

    def _on_reference(self, msg: JointState) -> None:
        idx = self._index(msg.name)
        if idx is None:
            return self._reject("joint_reference", self._names_problem(msg.name))
        if len(msg.position) != len(msg.name):
            return self._reject("joint_reference", f"{len(msg.name)} names but {len(msg.position)} positions")
        w = [msg.position[i] for i in idx]
        if not math.isfinite(math.fsum(w)):
            return self._reject("joint_reference", "non-finite set-point")
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if stamp < self._stamp_ref:
            return self._reject("joint_reference", "stamp older than the last accepted one")
        self._stamp_ref = stamp
        self._w = w

    def _on_bounds(self, source: str, msg: Float64MultiArray) -> None:
        try:
            self.arbiter.update(source, time.monotonic(), msg.data, self._stamp_state)
        except ValueError as exc:
            self._reject(source, str(exc))

    def _on_description(self, msg: String) -> None:
        """The latched URDF: build the model once (a later change needs cleanup + configure)."""
        if self.model is not None:
            if msg.data != getattr(self, "_description", None):
                self.get_logger().warn("robot_description changed: ignored until cleanup and configure",
                                       throttle_duration_sec=10.0)
            return
        try:
            model = self._build_model(self.cfg, msg.data)
        except (ValueError, ImportError) as exc:
            self._model_error = f"robot_description rejected: {exc}"
            return self._reject("robot_description", str(exc))
        try:
            self._install_model(model)
        except ValueError as exc:
            self._model_error = f"robot_description rejected: {exc}"
            return self._reject("robot_description", str(exc))
        self._description = msg.data
        self._model_error = ""
        self._first_pending = True

    def _on_payload(self, msg: Wrench) -> None:
        """An announced payload: a world-frame force (N) at ``payload_link``, compensated."""
        f = (msg.force.x, msg.force.y, msg.force.z)
        if not all(math.isfinite(x) for x in f):
            return self._reject("payload", "non-finite force")
        if self.model is None:
            self._pending_payload = f
            return
        try:
            self.model.set_payload(self.cfg["payload_link"], f)
        except ValueError as exc:
            return self._reject("payload", str(exc))
        self.get_logger().info(f"payload {[round(x, 3) for x in f]} N at {self.cfg['payload_link']}: compensated")

    # -- control loop (hot path) --------------------------------------------------------------
    def _tick(self) -> None:
        """Timer at rate_hz: the control step (trigger 'timer'); or only the watchdog ('state'),
        every 5 ms (or a fifth of state_timeout)."""
        if not self._active:  # a tick queued before deactivate destroyed the timer
            return
        now = time.monotonic()
        if self._pending_params is not None:
            self._apply_runtime(self._pending_params)
            self._pending_params = None
        if self._q is None or self._w is None or self.ctrl is None:
            return
        # Staleness counts timer ticks, so a pause of the whole machine (which also pauses the
        # publisher) is not mistaken for lost feedback.
        self._steps_without_state += 1
        if self._steps_without_state > self.cfg["stale_steps"]:
            if not self._stale:
                self._stale = True
                self.get_logger().error(
                    f"no valid joint state for {self.cfg['state_timeout']} s: holding gravity compensation")
            self.send_safe_command()
            return
        if self._stale:
            self._stale = False
            self.get_logger().info("joint states are back: control resumed")
        if not self._trigger_state:
            self._control(now)

    def _control(self, now: float) -> None:
        """One control step from the newest state, reference and bounds; publish the torque."""
        ctrl = self.ctrl
        if ctrl is None:
            return
        first = self._first_pending
        if first:  # the first command of an activation: know who publishes bounds right now
            self._first_pending = False
            self._poll_graph(everything=True)
        self._ticks[self._tick_count & 4095] = now
        self._tick_count += 1
        pred = self._predictor
        t_wall = time.time()  # ROS time of the stamps: the system clock (synchronised across hosts)
        if pred is None:
            q, qd = self._q, self._qd
            t_bound = self._stamp_state
        else:
            q, qd = pred.predict(self._q, self._qd, self._stamp_state, t_wall)
            # the bound at the instant the law's state is predicted for: a falling bound is
            # followed along its rate that far (only ever lowers it)
            t_bound = self._stamp_state + pred.last_horizon_s
        eff = self.arbiter.effective(now, t_bound)
        self._eff = eff
        up, lo, upd, lod = eff
        if first:
            self.get_logger().info(
                f"first command: bounds upper {[round(v, 4) for v in up]}, lower {[round(v, 4) for v in lo]} "
                f"rad/s, set by {self.arbiter.limiting}")
        tau = ctrl.step(q, qd, self._w, up, lo, upd, lod)
        if not math.isfinite(math.fsum(tau)):  # cannot happen with finite inputs
            self.get_logger().error("non-finite torque computed: safe command instead",
                                    throttle_duration_sec=1.0)
            self.send_safe_command()
            return
        self._cmd.data = tau
        self._cmd.layout.data_offset = self._state_tag
        # its validity, from its state's sample time: the earliest it can act (age +
        # actuation_delay_min) plus how long it may act from there before a joint could reach its
        # bound, from the nearer of the sampled and the predicted velocity (at most to the instant
        # the law's state is for + one period + command_validity_margin); then the drive brakes
        # (command_validity.py, docs/timing.md)
        age = t_wall - self._stamp_state
        cfg = self.cfg
        if pred is not None and age > pred.max_horizon_s:
            # a state older than the prediction horizon says nothing about the arm now (a starved
            # host, unsynchronised clocks): its command is sent expired, the drive keeps braking
            valid_us = 0
        else:
            end = command_hold_s(qd, ctrl.last_nu, up, lo, upd, lod, self._psi,
                                 pred.last_horizon_s if pred is not None else 0.0, cfg["validity_cap"],
                                 self._qd if qd is not self._qd else None)
            valid_us = int(((age if age > 0.0 else 0.0) + cfg["actuation_delay_min"] + end) * 1e6)
        self._valid_dim.label = f"{VALID_FOR_PREFIX}{valid_us}"
        self._cmd_pub.publish(self._cmd)
        if pred is not None:
            pred.record(t_wall, tau)
        if self._tick_count % self.cfg["divider"] == 0:
            buf = self._state_buf
            e = ctrl.last_eta
            k = 0
            for j, r in enumerate(ctrl.last):
                buf[k:k + 10] = (float(r.mode), r.sigma_r, r.sigma_c1, r.sigma_c2, up[j], lo[j], e[2 * j],
                                 e[2 * j + 1], r.u, tau[j])
                k += 10
            self._state_msg.data = buf
            self._state_pub.publish(self._state_msg)

    def _poll_graph(self, everything: bool = False) -> None:
        """Who publishes on the bound topics (every GRAPH_PERIOD_S, and before the first command;
        on every input with ``everything``, at the diagnostics rate): a bound topic with a
        publisher is expected (its fallback until its first bound arrives), and a publisher of
        the wrong message type is an incident.  About 60 us per topic."""
        if self.arbiter is None:
            return
        required = self.cfg["required"]
        for topic, inp in self._inputs.items():
            if not everything and topic not in SOURCES:
                continue
            count, wrong = inp.publishers(self)
            if topic in SOURCES:
                self.arbiter.expect(topic, topic in required or count > 0)
            texts = [f"{topic}: publisher of type {t}, not {inp.msg_type.__name__}" for t in wrong]
            for text in texts:
                if text not in self._wrong_types_logged:  # once per topic and type
                    self._wrong_types_logged.add(text)
                    self.get_logger().error(text + ": its messages are not received")
            self._wrong_types[topic] = texts

    # -- diagnostics --------------------------------------------------------------------------
    def _loop_stats(self) -> Tuple[float, float, int]:
        n = min(self._tick_count, 4096)
        if n < 3:
            return math.nan, math.nan, 0
        last = (self._tick_count - 1) & 4095
        now = self._ticks[last]
        times = sorted(self._ticks[i] for i in range(4096) if i < n and now - self._ticks[i] <= 1.0)
        periods = sorted(b - a for a, b in zip(times, times[1:]))
        if not periods:
            return math.nan, math.nan, 0
        return periods[len(periods) // 2], periods[-1], len(periods)

    def _publish_diagnostics(self) -> None:
        self._poll_graph(everything=True)
        now = time.monotonic()
        level = DiagnosticStatus.OK
        messages: List[str] = []
        if self._q is None:
            level = DiagnosticStatus.WARN
            messages.append("waiting for joint_states")
        elif self._stale:
            level = DiagnosticStatus.ERROR
            messages.append("joint_states stale: safe hold")
        if self._w is None:
            level = max(level, DiagnosticStatus.WARN)
            messages.append("waiting for joint_reference")
        for name in SOURCES:
            if self.arbiter.waiting(name):
                level = max(level, DiagnosticStatus.WARN)
                messages.append(f"{name}: waiting for its first bound, fallback "
                                f"{self.arbiter.fallback:g} rad/s meanwhile")
            elif self.arbiter.timed_out(name, now):
                level = max(level, DiagnosticStatus.WARN)
                messages.append(f"{name} timed out: fallback bound")
        incidents = [t for texts in self._wrong_types.values() for t in texts] + self.incidents.summary()
        if incidents:
            level = DiagnosticStatus.ERROR
            messages += incidents
        ctrl = self.ctrl
        if ctrl is None:
            level = max(level, DiagnosticStatus.ERROR if "rejected" in self._model_error else DiagnosticStatus.WARN)
            messages.append(self._model_error + ": no command")
            sat = clamp = 0
        else:
            sat, clamp = ctrl.saturation_count, ctrl.clamp_count
        ticks = self._tick_count
        t0, s0, c0 = self._diag_prev
        self._diag_prev = (ticks, sat, clamp)
        if sat > s0:
            level = max(level, DiagnosticStatus.WARN)
            messages.append(f"effort saturated in {sat - s0} of {ticks - t0} steps: guarantee void meanwhile")
        if clamp > c0:
            level = max(level, DiagnosticStatus.WARN)
            messages.append(f"bound too small for the margin: eta clamped in {clamp - c0} steps")
            self.get_logger().warn(
                f"eta clamped in {clamp - c0} steps: l - bound_margin <= eta_min; the manifold is held "
                "above eta_min (eq. 10)")
        median, worst, n = self._loop_stats()
        pred = self._predictor
        if pred is not None and pred.stale_age_count > self._stale_ages_logged:
            level = max(level, DiagnosticStatus.WARN)
            messages.append(f"{pred.stale_age_count - self._stale_ages_logged} joint states older than "
                            f"max_prediction_horizon: predicted over actuation_delay only")
            self.get_logger().warn(
                f"{pred.stale_age_count - self._stale_ages_logged} joint states were older than "
                f"max_prediction_horizon {pred.max_horizon_s} s by their stamps (last {pred.last_age_s * 1e3:.1f} "
                "ms): their age is not used. A lock-step simulator stamps simulated time (run the controller "
                "with delay_compensation false); across hosts, synchronise the clocks (chrony, PTP)")
            self._stale_ages_logged = pred.stale_age_count
        values = [
            KeyValue(key="state_age_s", value=f"{now - self._t_state:.4f}"),
            KeyValue(key="loop_period_median_ms", value=f"{median * 1e3:.4f}"),
            KeyValue(key="loop_period_max_ms", value=f"{worst * 1e3:.4f}"),
            KeyValue(key="loop_steps_last_s", value=str(n)),
            KeyValue(key="saturation_count", value=str(sat)),
            KeyValue(key="saturation_steps_last_period", value=str(sat - s0)),
            KeyValue(key="eta_clamp_count", value=str(clamp)),
            KeyValue(key="delay_compensation", value=str(pred is not None).lower()),
        ]
        if pred is not None:
            ages = pred.age_stats()
            values += [KeyValue(key="state_stamp_age_median_ms", value=f"{ages[0] * 1e3:.4f}" if ages else "nan"),
                       KeyValue(key="state_stamp_age_max_ms", value=f"{ages[1] * 1e3:.4f}" if ages else "nan"),
                       KeyValue(key="prediction_horizon_ms", value=f"{pred.last_horizon_s * 1e3:.4f}"),
                       KeyValue(key="actuation_delay_ms", value=f"{pred.actuation_delay_s * 1e3:.4f}"),
                       KeyValue(key="stale_stamp_count", value=str(pred.stale_age_count))]
        if ctrl is not None:
            over = []
            for joint, law, peak, limit in zip(self.joints, ctrl.last, ctrl.peak_torque, self.model.effort_limits):
                values += [KeyValue(key=f"mode.{joint}", value=MODE_NAMES[law.mode]),
                           KeyValue(key=f"peak_torque.{joint}", value=f"{peak:.6g}"),
                           KeyValue(key=f"effort_limit.{joint}", value=f"{limit:.6g}")]
                if peak > limit:
                    over.append(f"{joint} {peak:.4g} > {limit:.4g} N m")
            if over:  # the URDF's <limit effort>: the drive cannot give what the law asked
                level = max(level, DiagnosticStatus.WARN)
                messages.append("peak torque above the effort limit: " + ", ".join(over))
        if self._eff is not None and ctrl is not None:  # effective bounds and their rates (rad/s, rad/s^2)
            e = ctrl.last_eta
            for j, joint in enumerate(self.joints):
                values += [KeyValue(key=f"bound.{joint}.upper", value=f"{self._eff[0][j]:.6g}"),
                           KeyValue(key=f"bound.{joint}.lower", value=f"{self._eff[1][j]:.6g}"),
                           KeyValue(key=f"bound.{joint}.upper_dot", value=f"{self._eff[2][j]:.6g}"),
                           KeyValue(key=f"bound.{joint}.lower_dot", value=f"{self._eff[3][j]:.6g}"),
                           KeyValue(key=f"eta.{joint}.upper", value=f"{e[2 * j]:.6g}"),
                           KeyValue(key=f"eta.{joint}.lower", value=f"{e[2 * j + 1]:.6g}")]
            values.append(KeyValue(key="bound.limiting", value=",".join(self.arbiter.limiting)))
        for name in SOURCES:
            values.append(KeyValue(key=f"{name}.age_s", value=f"{self.arbiter.age_s(name, now):.4f}"))
            values.append(KeyValue(key=f"{name}.waiting", value=str(self.arbiter.waiting(name)).lower()))
        for k, text in enumerate(incidents):
            values.append(KeyValue(key=f"incident.{k}", value=text))
        for topic, count in self.rejected.items():
            values.append(KeyValue(key=f"rejected.{topic}", value=str(count)))
        status = DiagnosticStatus(level=level, name=f"{self.get_name()}: constrained SMC",
                                  hardware_id=self.get_namespace(),
                                  message="; ".join(messages) or "ok", values=values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)


def main(args: Optional[List[str]] = None) -> int:
    """``ros2 run constrained_smc_ros controller_node``."""
    return run_node(ConstrainedSmcController, args)


if __name__ == "__main__":
    raise SystemExit(main())
