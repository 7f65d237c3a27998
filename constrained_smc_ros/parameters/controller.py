"""Parameters of the controller node (``constrained_smc_controller``) and their checked form.

:data:`CONTROLLER` is the spec (declared by :mod:`constrained_smc_ros.ros.controller_node`);
:func:`controller_config` checks a complete set of values into a :class:`ControllerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, FrozenSet, Mapping, Optional, Sequence, Tuple, Union

from constrained_smc_ros.core.delay_compensation import DEFAULT_MAX_HORIZON_S
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S
from constrained_smc_ros.core.robustness import Uncertainty
from constrained_smc_ros.core.smc import SmcParams
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from constrained_smc_ros.parameters.checks import (
    AT_LEAST_ONE,
    NON_NEGATIVE,
    POSITIVE,
    ParameterError,
    check_joints,
    check_per_joint,
    choice,
)
from constrained_smc_ros.parameters.shared import (
    ARM_DEFAULTS,
    MODEL_DEFAULTS,
    MODEL_RULES,
    SMC_DEFAULTS,
    SMC_DESCRIPTIONS,
    model_from_values,
    smc_from_values,
    uncertainty_from_values,
)
from constrained_smc_ros.parameters.spec import NodeSpec, Param, ParamPattern

#: the bound topics the controller reads
SOURCES = ("velocity_bounds", "velocity_bounds_override", "velocity_bounds_separation")
#: the parameters that a ``gains.<joint>.<name>`` override may set
PER_JOINT = tuple(SMC_DEFAULTS) + ("bound_margin",)
MODELS = ("two_link", "urdf")

_SMC_UNITS = {"psi_max": "rad/s^2", "eta_dot_max": "rad/s^2", "eta_min": "rad/s", "mu_a": "1/s", "a0": "1/s",
              "mu_r": "1/s", "mu_c": "1/s"}
_SMC_RULES = {"psi_max": ">= 0", "gamma_max": "> 0, >= gamma_min", "a0": "0 or >= eta_dot_max/eta_min + mu_a",
              "eps_r": ">= 0", "eps_b": ">= 0", "eps_c": ">= 0", "eps_q": ">= 0"}
_PER_JOINT_RULE = "one value or one per joint"

CONTROLLER = NodeSpec("constrained_smc_controller", "constrained_smc_ros.controller_node", (
    Param("joints", "string_array", ["joint1", "joint2"], "joint names, command order",
          rule="non-empty, unique; 2 with model two_link"),
    Param("model", "string", "two_link",
          "nominal model: two_link (Appendix I, model.* parameters) or urdf (Pinocchio)",
          check=choice(f"one of {list(MODELS)}", *MODELS)),
    Param("robot_description", "string", "", "URDF string for model urdf; empty: the latched robot_description topic"),
    Param("armature", "double_array", ARM_DEFAULTS["armature"],
          "model urdf: rotor inertia per joint, kg m^2 (one value or one per joint)", unit="kg m^2",
          rule=_PER_JOINT_RULE + ", >= 0; 0 with model two_link"),
    Param("compensate_urdf_friction", "bool", ARM_DEFAULTS["compensate_urdf_friction"],
          "model urdf: add the URDF's <dynamics damping friction> to the torque"),
    Param("payload_link", "string", ARM_DEFAULTS["payload_link"],
          "model urdf: a payload Wrench (world frame, N) on the payload topic acts at this link and is "
          "compensated; '' = none", rule="'' with model two_link"),
    Param("uncertainty.derive", "bool", ARM_DEFAULTS["uncertainty.derive"],
          "derive psi_max, gamma_min, gamma_max per joint from the uncertainty.* below and the model "
          "(docs/theory.md); a gains.<joint>.<name> override still wins"),
    Param("uncertainty.mass_error", "double", ARM_DEFAULTS["uncertainty.mass_error"],
          "relative error of the links' masses and inertias, in [0, 1)", rule="[0, 1)"),
    Param("uncertainty.joint_friction_nm", "double_array", ARM_DEFAULTS["uncertainty.joint_friction_nm"],
          "Coulomb friction the model does not know (N m), one value or one per joint", unit="N m",
          rule=_PER_JOINT_RULE + ", >= 0"),
    Param("uncertainty.joint_damping_nm_s", "double_array", ARM_DEFAULTS["uncertainty.joint_damping_nm_s"],
          "viscous friction the model does not know (N m s/rad), one value or one per joint", unit="N m s/rad",
          rule=_PER_JOINT_RULE + ", >= 0"),
    Param("uncertainty.payload_kg", "double", ARM_DEFAULTS["uncertainty.payload_kg"],
          "a mass the tool may carry unannounced (kg)", unit="kg", rule=">= 0"),
    Param("uncertainty.payload_link", "string", ARM_DEFAULTS["uncertainty.payload_link"],
          "where that mass hangs; '' = the tool end"),
    Param("uncertainty.samples", "integer", ARM_DEFAULTS["uncertainty.samples"],
          "configurations sampled inside the joint limits for the derivation and the start-up check",
          check=AT_LEAST_ONE),
    Param("robustness_check", "string", ARM_DEFAULTS["robustness_check"],
          "start-up check of k_r T against the margin and of the peak torque against the effort limits: "
          "refuse (an error stops the start), warn, or off",
          check=choice("refuse, warn or off", "refuse", "warn", "off")),
    Param("rate_hz", "double", ARM_DEFAULTS["rate_hz"], "control rate (Hz), > 0", unit="Hz", check=POSITIVE),
    Param("executor", "string", "events", "events (EventsExecutor) or single", rule="events or single"),
    Param("autostart", "bool", True, "configure and activate at start-up"),
    Param("trigger", "string", "timer",
          "timer: a control step every 1/rate_hz on the newest state; state: a step on every accepted joint "
          "state (least delay; the timer then only watches for a lost state stream)",
          check=choice("'timer' or 'state'", "timer", "state")),
    *(Param(name, "double", default, SMC_DESCRIPTIONS[name], unit=_SMC_UNITS.get(name, ""),
            rule=_SMC_RULES.get(name, "> 0"), runtime=True) for name, default in SMC_DEFAULTS.items()),
    Param("bound_margin", "double", ARM_DEFAULTS["bound_margin"], "l - eta of eq. (66) (rad/s), > 0", unit="rad/s",
          rule="> 0", runtime=True),
    Param("max_velocity", "double_array", ARM_DEFAULTS["max_velocity"],
          "always-active velocity ceiling (rad/s): one value or one per joint; a URDF velocity limit below it wins",
          unit="rad/s", rule=_PER_JOINT_RULE + ", > 0", runtime=True),
    Param("fallback_velocity_bound", "double", 0.2, "bound a timed-out source counts as (rad/s), > 0", unit="rad/s",
          check=POSITIVE, runtime=True),
    Param("velocity_bounds_timeout", "double", 0.1, "timeout of velocity_bounds (s); 0 = holds", unit="s",
          check=NON_NEGATIVE),
    Param("required_bound_sources", "string_array", ["velocity_bounds"],
          "bound topics that must deliver a first bound: until then each counts as fallback_velocity_bound "
          "(a topic with a publisher is waited for too); [] = none", rule=f"names of {list(SOURCES)}"),
    Param("velocity_bounds_separation_timeout", "double", 0.25,
          "timeout of velocity_bounds_separation, the separation monitor's bounds (s); 0 = holds",
          unit="s", check=NON_NEGATIVE),
    Param("velocity_bounds_override_timeout", "double", 0.0, "timeout of velocity_bounds_override (s); 0 = holds",
          unit="s", check=NON_NEGATIVE),
    Param("state_timeout", "double", 0.05, "no valid joint state for this long (s) -> safe hold", unit="s",
          check=POSITIVE),
    Param("diagnostics_period", "double", 1.0, "period of the /diagnostics status (s); its counts are per period",
          unit="s", check=POSITIVE),
    Param("delay_compensation", "bool", True,
          "predict the state to the instant the torque acts (age of the joint state by its stamp + "
          "actuation_delay) with the nominal model, and run the law on it; false with a lock-step simulator "
          "(its world waits; its stamps are simulated time)"),
    Param("actuation_delay", "double", 0.0,
          "from sending a command to its effect on the robot (s), an upper estimate (fieldbus, drive); with "
          "delay_compensation", unit="s", check=NON_NEGATIVE, rule=">= 0, <= max_prediction_horizon"),
    Param("actuation_delay_min", "double", 0.0,
          "the least time from sending a command to its effect (s, <= actuation_delay): a command's validity "
          "counts from there", unit="s", check=NON_NEGATIVE),
    Param("command_validity_margin", "double", 0.001,
          "each command carries its validity (layout.dim[0].label valid_for_us=): the age of its state + "
          "actuation_delay_min + how long it may act before a joint could reach its bound, at most "
          "actuation_delay + one period + this margin (s); a drive that reads it brakes after that", unit="s",
          check=NON_NEGATIVE),
    Param("max_prediction_horizon", "double", DEFAULT_MAX_HORIZON_S,
          "bound on the prediction horizon (s); a joint state older than this predicts over actuation_delay "
          "only (its stamp is not on this clock)", unit="s", check=POSITIVE),
    Param("effort_limits", "double_array", ARM_DEFAULTS["effort_limits"],
          "torque saturation (N m): one value or one per joint, 0 = none; or 'urdf' for the URDF's "
          "<limit effort>", unit="N m", rule=_PER_JOINT_RULE + ", all > 0 or all 0; or 'urdf' with model urdf"),
    Param("position_limits.enabled", "bool", True,
          "keep each joint inside its position range by a velocity bound that closes toward each limit "
          "and a set-point clamped to the range less the margin (docs/position_limits.md); the range: the "
          "URDF's (its <safety_controller> soft limits where given) or, model two_link, "
          "position_limits.lower/upper"),
    Param("position_limits.margin", "double", 0.005, "the stop points' distance inside each limit (rad)",
          unit="rad", check=NON_NEGATIVE),
    Param("position_limits.deceleration", "double", 0.0,
          "deceleration a of the bound sqrt(l_f^2 + 2 a d) toward a limit (rad/s^2); 0 = eta_dot_max",
          unit="rad/s^2", check=NON_NEGATIVE, rule=">= 0, <= eta_dot_max"),
    Param("position_limits.lower", "double_array", None,
          "model two_link: lower position limit per joint (rad); unset = none (the paper's model has none)",
          unit="rad", rule="2 values, each < the upper; model two_link only"),
    Param("position_limits.upper", "double_array", None,
          "model two_link: upper position limit per joint (rad); unset = none", unit="rad",
          rule="2 values; model two_link only"),
    Param("state_publish_divider", "integer", 10, "publish controller_state every n-th step", check=AT_LEAST_ONE),
    *(Param("model." + name, "double", default, f"nominal model {name}, Table II",
            rule="model two_link: " + MODEL_RULES[name]) for name, default in MODEL_DEFAULTS.items()),
), patterns=(
    ParamPattern("gains", "joint", "double", {**SMC_DEFAULTS, "bound_margin": PAPER_MARGIN_RAD_S},
                 "{name} of joint {group} (overrides {name})", runtime=True),
), notes="Declared only where given: `gains.<joint>.<name>` overrides one joint's value of a runtime "
         "gain (any of the runtime parameters above except max_velocity and fallback_velocity_bound).")

#: the per-joint override pattern ``gains.<joint>.<name>``
GAINS = CONTROLLER.patterns[0]


@dataclass(frozen=True)
class ControllerConfig:
    """The controller's checked parameters.  Units: rad/s, s, Hz, N m, kg m^2.

    ``smc`` and ``margin`` are per joint (``gains.<joint>.<name>`` applied); ``overridden`` holds
    the (joint, name) pairs an override set; ``timer_period`` (s) is the control period (trigger
    timer) or the watchdog's, ``stale_steps`` the timer ticks without a state before the safe hold;
    ``validity_cap`` (s) bounds how long a command may act (command_validity.py).
    """

    kind: str
    check: str
    unc: Uncertainty
    derive: bool
    samples: int
    overridden: FrozenSet[Tuple[str, str]]
    joints: Tuple[str, ...]
    rate: float
    trigger_state: bool
    timer_period: float
    stale_steps: int
    smc: Tuple[SmcParams, ...]
    margin: Tuple[float, ...]
    maxv: Tuple[float, ...]
    fallback: float
    t_funnel: float
    t_override: float
    state_timeout: float
    diag_period: float
    limits: Union[str, Tuple[float, ...]]
    divider: int
    two_link: Optional[TwoLinkParams]
    armature: Tuple[float, ...]
    payload_link: str
    description: str
    compensate: bool
    required: Tuple[str, ...]
    delay_compensation: bool
    actuation_delay: float
    max_horizon: float
    actuation_delay_min: float
    validity_cap: float
    t_separation: float = 0.25
    position_limits: bool = True
    position_margin: float = 0.005
    position_decel: float = 0.0
    position_range: Optional[Tuple[Tuple[float, ...], Tuple[float, ...]]] = None  # two_link: (lower, upper)


def _positions(name: str, value: Any, n: int) -> Tuple[float, ...]:
    """``n`` finite positions (rad), or :class:`ParameterError`."""
    try:
        out = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        out = ()
    if len(out) != n or not all(math.isfinite(x) for x in out):
        raise ParameterError(f"parameter '{name}' must be {n} finite positions (rad), got {value!r}")
    return out


def controller_config(values: Mapping[str, Any], override_names: Sequence[str] = ()) -> ControllerConfig:
    """Check a complete set of controller parameter values (``override_names``: the declared
    ``gains.<joint>.<name>``); :class:`ParameterError` naming the first bad parameter.  The urdf
    model itself is built later (:mod:`constrained_smc_ros.core.build`)."""
    v: Dict[str, Any] = CONTROLLER.checked(values)
    kind = v["model"]
    joints = check_joints("joints", v["joints"], expected=2 if kind == "two_link" else None)
    n = len(joints)
    rate = v["rate_hz"]
    smc = []
    for joint in joints:  # shared values, then gains.<joint>.<name> where given
        per = dict(v)
        for name in PER_JOINT:
            per[name] = v.get(f"gains.{joint}.{name}", v[name])
        try:
            smc.append(smc_from_values(per))
        except ValueError as exc:
            where = f" (joint {joint})" if any(f"gains.{joint}." in k for k in override_names) else ""
            raise ParameterError(f"parameter '{str(exc).split()[0]}'{where}: {exc}") from None
    margin = [POSITIVE(f"gains.{j}.bound_margin", v.get(f"gains.{j}.bound_margin", v["bound_margin"]))
              for j in joints]
    maxv = check_per_joint("max_velocity", v["max_velocity"], n)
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
        limits = tuple(limits)
    armature = check_per_joint("armature", v["armature"], n, strict=False)
    payload_link = str(v["payload_link"])
    two_link = None
    if kind == "two_link":
        if any(armature) or payload_link:
            raise ParameterError("parameters 'armature' and 'payload_link' need model urdf "
                                 "(the two-link model of Table II has neither)")
        try:
            two_link = model_from_values({k: v["model." + k] for k in MODEL_DEFAULTS})
        except ValueError as exc:
            raise ParameterError(f"parameter 'model.{str(exc).split()[0]}': {exc}") from None
    try:
        unc = uncertainty_from_values(v, n)
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    overridden = frozenset((j, name) for j in joints for name in PER_JOINT if f"gains.{j}.{name}" in v)
    # the timer: every control step (trigger timer), or only the watchdog (trigger state), which
    # needs no 1 kHz: every 5 ms or a fifth of state_timeout
    trigger_state = v["trigger"] == "state"
    state_timeout = v["state_timeout"]
    watchdog = 1.0 / rate if not trigger_state else max(1.0 / rate, min(0.005, state_timeout / 5.0))
    stale_steps = max(1, int(math.ceil(state_timeout / watchdog - 1e-9)))
    actuation_delay, horizon = v["actuation_delay"], v["max_prediction_horizon"]
    delay_min = v["actuation_delay_min"]
    if delay_min > actuation_delay:
        raise ParameterError(f"parameter 'actuation_delay_min' ({delay_min} s) must not exceed "
                             f"'actuation_delay' ({actuation_delay} s)")
    if actuation_delay > horizon:
        raise ParameterError(f"parameter 'actuation_delay' ({actuation_delay} s) must not exceed "
                             f"'max_prediction_horizon' ({horizon} s)")
    lo, hi = v["position_limits.lower"], v["position_limits.upper"]
    position_range = None
    if lo is not None or hi is not None:
        if kind != "two_link":
            raise ParameterError("parameters 'position_limits.lower/upper' are for model two_link; model urdf "
                                 "takes the URDF's limits")
        if lo is None or hi is None:
            raise ParameterError("parameters 'position_limits.lower' and 'position_limits.upper' go together")
        lo, hi = _positions("position_limits.lower", lo, n), _positions("position_limits.upper", hi, n)
        if not all(a < b for a, b in zip(lo, hi)):
            raise ParameterError(f"parameter 'position_limits.lower' {list(lo)} must be below "
                                 f"'position_limits.upper' {list(hi)} for every joint")
        position_range = (tuple(lo), tuple(hi))
    return ControllerConfig(
        position_limits=bool(v["position_limits.enabled"]), position_margin=v["position_limits.margin"],
        position_decel=v["position_limits.deceleration"], position_range=position_range,
        kind=kind, check=v["robustness_check"], unc=unc, derive=bool(v["uncertainty.derive"]),
        samples=v["uncertainty.samples"], overridden=overridden, joints=tuple(joints), rate=rate,
        trigger_state=trigger_state, timer_period=watchdog, stale_steps=stale_steps, smc=tuple(smc),
        margin=tuple(margin), maxv=tuple(maxv), fallback=v["fallback_velocity_bound"],
        t_funnel=v["velocity_bounds_timeout"], t_override=v["velocity_bounds_override_timeout"],
        t_separation=v["velocity_bounds_separation_timeout"],
        state_timeout=state_timeout, diag_period=v["diagnostics_period"], limits=limits,
        divider=v["state_publish_divider"], two_link=two_link, armature=tuple(armature), payload_link=payload_link,
        description=str(v["robot_description"]), compensate=bool(v["compensate_urdf_friction"]),
        required=tuple(required), delay_compensation=bool(v["delay_compensation"]),
        actuation_delay=actuation_delay, max_horizon=horizon, actuation_delay_min=delay_min,
        validity_cap=actuation_delay - delay_min + 1.0 / rate + v["command_validity_margin"])
