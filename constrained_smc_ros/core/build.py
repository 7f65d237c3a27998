"""From a checked controller configuration to the ready core objects (no rclpy).

What the controller node's configure does: the nominal model (:func:`build_model`), the
per-joint gains with the start-up robustness check (:class:`GainDerivation`), the controller and
its delay compensation (:func:`build_controller`), the bound arbiter (:func:`build_arbiter`) and
the runtime-changeable values applied to them (:func:`apply_runtime`).  ``cfg`` is a
:class:`~constrained_smc_ros.parameters.controller.ControllerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, List, Optional, Sequence, Tuple

from constrained_smc_ros.core.bounds import BoundArbiter
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.delay_compensation import StatePredictor
from constrained_smc_ros.core.gain_check import gains_for_model
from constrained_smc_ros.core.position_limits import PositionLimitBounds, decelerations, law_floor
from constrained_smc_ros.core.robustness import nominal_terms, sample_configurations
from constrained_smc_ros.core.smc import SmcParams
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.parameters.shared import effort_saturation, velocity_ceiling

if TYPE_CHECKING:
    from constrained_smc_ros.parameters.controller import ControllerConfig

#: a log line for the node: (level ``info``, ``warn`` or ``error``, text)
LogLine = Tuple[str, str]


def build_model(cfg: "ControllerConfig", description: str) -> RobotModel:
    """The nominal model (``ValueError`` with the reason if the URDF does not fit ``joints``;
    ``ImportError`` without Pinocchio)."""
    if cfg.kind == "two_link":
        return TwoLinkModel(cfg.two_link, list(cfg.joints))
    from constrained_smc_ros.models.urdf import UrdfModel  # Pinocchio: only for model urdf

    return UrdfModel(description, list(cfg.joints), armature=list(cfg.armature), compensate_friction=cfg.compensate)


class GainDerivation:
    """Per-joint gains for a configuration on a model: derived from ``uncertainty.*`` if asked,
    then checked (:func:`~constrained_smc_ros.core.robustness.gains_for_model`).  The sampled
    configurations and their nominal terms are kept while the velocity ceiling, the sample count
    and the payload link stay the same."""

    def __init__(self) -> None:
        self._terms = None  # (key, samples, NominalTerms)

    def reset(self) -> None:
        self._terms = None

    def gains(self, cfg: "ControllerConfig", model: RobotModel, q: Optional[Sequence[float]] = None):
        """``(smc, checks)``; ``ValueError`` if the check refuses them.  ``q``: a measured pose
        (rad) to include in the samples."""
        ceiling = tuple(velocity_ceiling(cfg.maxv, model)[0])
        key = (ceiling, cfg.samples, cfg.unc.payload_link)
        if self._terms is None or self._terms[0] != key:
            samples = sample_configurations(model, cfg.samples, include=[q] if q is not None else [])
            self._terms = (key, samples, nominal_terms(model, ceiling, samples, cfg.unc.payload_link))
        _, samples, terms = self._terms
        keep = [(j, k) for j, joint in enumerate(cfg.joints) for k in ("psi_max", "gamma_min", "gamma_max")
                if (joint, k) in cfg.overridden]
        return gains_for_model(model, list(cfg.smc), cfg.unc, cfg.derive, list(cfg.margin), 1.0 / cfg.rate,
                               ceiling, samples, terms, effort_saturation(cfg.limits, model), keep, cfg.check)


@dataclass
class ControllerParts:
    """What :func:`build_controller` makes: the controller, its state predictor (None without
    delay compensation) and the lines to log about them."""

    controller: ConstrainedController
    predictor: Optional[StatePredictor]
    log: List[LogLine] = field(default_factory=list)


def build_controller(cfg: "ControllerConfig", model: RobotModel, smc: Sequence[SmcParams],
                     checks=()) -> ControllerParts:
    """The controller on ``model`` with the gains ``smc`` and the effort saturation of
    ``effort_limits``; the predictor of the state at the instant the torque acts (docs/timing.md)."""
    log: List[LogLine] = [("error" if c.level == "error" else "warn", c.message) for c in checks if c.level != "ok"]
    if cfg.derive:
        log.append(("info", "gains from the stated uncertainty: " + ", ".join(
            f"{j} psi_max {p.psi_max:.3g}, gamma [{p.gamma_min:.3g}, {p.gamma_max:.3g}]"
            for j, p in zip(cfg.joints, smc))))
    effort = effort_saturation(cfg.limits, model)
    if cfg.limits == "urdf" and not all(math.isfinite(x) for x in effort):
        missing = [j for j, x in zip(cfg.joints, effort) if not math.isfinite(x)]
        log.append(("warn", f"effort_limits urdf: no <limit effort> for {missing}: not saturated"))
    if effort is not None and any(math.isfinite(x) for x in effort):
        log.append(("warn", f"effort limits {[round(x, 3) for x in effort]} N m: the velocity guarantee holds only "
                            "while the law's torque demand stays inside them"))
    else:
        effort = None
    ctrl = ConstrainedController(list(smc), model, list(cfg.margin), effort_limits_nm=effort)
    predictor = (StatePredictor(model, cfg.actuation_delay, cfg.max_horizon, step_s=1.0 / cfg.rate)
                 if cfg.delay_compensation else None)
    return ControllerParts(ctrl, predictor, log)


#: the arbiter's name of the position-limit bound (core/position_limits.py)
POSITION_SOURCE = "position_limits"


def build_position_limits(enabled: bool, margin_rad: float, deceleration: float, model: RobotModel,
                          smc: Sequence[SmcParams], bound_margin: Sequence[float],
                          two_link_range: Optional[Tuple[Sequence[float], Sequence[float]]] = None
                          ) -> Optional[PositionLimitBounds]:
    """The position-limit bound of ``model``'s joints (its :attr:`~RobotModel.position_range`, or
    ``two_link_range`` where given), on the law's gains ``smc`` and ``bound_margin`` (rad/s);
    None when off or no joint has a finite limit.  ``ValueError`` for a bad deceleration or a
    range no wider than twice the margin."""
    if not enabled:
        return None
    lower, upper = two_link_range if two_link_range is not None else model.position_range
    limits = PositionLimitBounds(model.joint_names, lower, upper, margin_rad,
                                 decelerations(deceleration, [p.eta_dot_max for p in smc]),
                                 law_floor(bound_margin, [p.eta_min for p in smc]))
    return limits if limits.active else None


def build_arbiter(cfg: "ControllerConfig") -> BoundArbiter:
    """The bound arbiter of the two bound topics, each required one expected from the start, and
    of the position limits (a bound of the state, set every step)."""
    arbiter = BoundArbiter(len(cfg.joints), list(cfg.maxv), min(p.eta_dot_max for p in cfg.smc),
                           {"velocity_bounds": cfg.t_funnel, "velocity_bounds_override": cfg.t_override,
                            "velocity_bounds_separation": cfg.t_separation,
                            POSITION_SOURCE: 0.0},
                           fallback=cfg.fallback)
    for name in cfg.required:
        arbiter.expect(name, True)
    return arbiter


def apply_runtime(cfg: "ControllerConfig", ctrl: Optional[ConstrainedController], arbiter: BoundArbiter,
                  model: Optional[RobotModel]) -> Tuple[float, ...]:
    """Put the runtime-changeable values of ``cfg`` into the controller and the arbiter (the
    velocity ceiling as ``min(max_velocity, the model's limit)``); returns ``psi_max`` per joint
    (rad/s^2), which bounds the commands' validity (command_validity.py)."""
    if ctrl is not None:
        ctrl.set_params(list(cfg.smc))
        ctrl.set_margin(list(cfg.margin))
    ceiling, names = velocity_ceiling(cfg.maxv, model)
    arbiter.ceiling = ceiling + list(ceiling)
    arbiter.ceiling_names = names + list(names)
    arbiter.fallback = cfg.fallback
    arbiter.eta_dot_max = min(p.eta_dot_max for p in cfg.smc)
    arbiter.rise_rate = arbiter.eta_dot_max
    return tuple(p.psi_max for p in cfg.smc)


def lock_uncontrolled(model: RobotModel, names: Sequence[str], positions: Sequence[float]) -> LogLine:
    """Lock the joints ``model`` does not control at their measured positions (rad; a joint not
    among ``names`` at 0); the line to log."""
    locked = model.locked_joint_names
    measured = {n: p for n, p in zip(names, positions) if n in locked and math.isfinite(p)}
    try:
        model.set_locked_positions(measured)
    except ValueError as exc:
        return ("error", f"could not lock the uncontrolled joints: {exc}")
    missing = [n for n in locked if n not in measured]
    return ("info", f"uncontrolled joints locked in the model at {({n: round(p, 4) for n, p in measured.items()})} rad"
            + (f"; not in joint_states, locked at 0: {missing}" if missing else ""))
