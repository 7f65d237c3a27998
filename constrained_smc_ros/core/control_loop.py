"""The controller node's core between its ROS callbacks (no rclpy): one control step from the
newest accepted inputs, and the model, gains and bounds it runs on.

:class:`ControlLoop` holds what configure builds (:mod:`constrained_smc_ros.core.build`): the
bound arbiter at once, the nominal model, the controller and the state predictor once a model is
installed.  :meth:`ControlLoop.step` is the hot path: prediction to the instant the torque acts
(docs/timing.md), the effective bounds, Algorithm 1 with computed torque (eq. 62) and the
command's validity (command_validity.py).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, List, Optional, Sequence, Tuple

from constrained_smc_ros.core import compiled
from constrained_smc_ros.core.build import (
    POSITION_SOURCE,
    GainDerivation,
    LogLine,
    apply_runtime,
    build_arbiter,
    build_controller,
    build_position_limits,
    lock_uncontrolled,
)
from constrained_smc_ros.core.command_validity import command_hold_s
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.controller_health import LawHealth, PredictionHealth, SourceHealth
from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.core.delay_compensation import StatePredictor
from constrained_smc_ros.core.joint_inputs import JointInputs
from constrained_smc_ros.core.position_limits import PositionLimitBounds, law_floor
from constrained_smc_ros.core.smc import MODE_NAMES
from constrained_smc_ros.core.stop_hold import StopHold
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.parameters.shared import velocity_ceiling

if TYPE_CHECKING:
    from constrained_smc_ros.parameters.controller import ControllerConfig

#: values per joint in a controller_state row
ROW = len(STATE_FIELDS)


class ControlLoop:
    """A configured controller: ``cfg``, the inputs it reads, its arbiter, and (after
    :meth:`install_model`) ``model``, ``ctrl`` and ``predictor`` (None without delay compensation)."""

    def __init__(self, cfg: "ControllerConfig", inputs: JointInputs) -> None:
        self.cfg = cfg
        self.inputs = inputs
        self.arbiter = build_arbiter(cfg)
        self.model: Optional[RobotModel] = None
        self.ctrl: Optional[ConstrainedController] = None
        self.predictor: Optional[StatePredictor] = None
        self.gains = GainDerivation()
        self.psi: Tuple[float, ...] = ()  # psi_max per joint (rad/s^2), for the commands' validity
        self.eff = None  # newest effective (upper, lower, upper_dot, lower_dot)
        self.valid_us = 0  # the validity of the newest command (us past its state's sample time)
        self.locks_pending = False  # lock the uncontrolled joints at their first measured positions
        self.pending_payload: Optional[Tuple[float, float, float]] = None  # a payload before the model
        self.stale_logged = 0  # the predictor's stale stamps already reported
        self.position_limits: Optional[PositionLimitBounds] = None  # after install_model, if any joint has limits
        self.hold: Optional[StopHold] = None  # after install_model: stopped joints hold their position
        self.clamped: Tuple[int, ...] = ()  # joints of the set-point in force clamped to their position range

    def install_model(self, model: RobotModel) -> List[LogLine]:
        """Derive and check the gains on ``model``, build the controller and its predictor; the
        lines to log.  ``ValueError`` if the robustness check refuses the gains."""
        self.gains.reset()
        smc, checks = self.gains.gains(self.cfg, model, self.inputs.q)
        cfg = replace(self.cfg, smc=tuple(smc))
        parts = build_controller(cfg, model, smc, checks)
        self.model, self.ctrl, self.predictor = model, parts.controller, parts.predictor
        self.stale_logged = 0
        self.apply(cfg)
        self.clamp_reference()  # a set-point that came before the model
        self.locks_pending = bool(getattr(model, "locked_joint_names", ()))
        if self.pending_payload is not None and cfg.payload_link:
            model.set_payload(cfg.payload_link, self.pending_payload)
        ceiling, names = velocity_ceiling(cfg.maxv, model)
        return parts.log + [("info", (
            f"model {cfg.kind}: joints {list(cfg.joints)}, velocity ceiling {[round(c, 4) for c in ceiling]} rad/s "
            f"({', '.join(sorted(set(names)))}), effort limits {[round(x, 3) for x in model.effort_limits]} N m"))]

    def describe(self) -> str:
        """One line: joints, rate, a0, margin, how Algorithm 1 runs, and whether the model waits."""
        cfg = self.cfg
        return (f"joints {list(cfg.joints)}, {cfg.rate:g} Hz, a0 = {', '.join(f'{p.a0:.4g}' for p in cfg.smc[:1])} "
                f"1/s, margin {', '.join(f'{m:.4f}' for m in sorted(set(cfg.margin)))} rad/s; Algorithm 1 "
                + ("compiled" if compiled.ALGORITHM1 is not None else
                   "in its Python reference (constrained_smc_ros/core/_algorithm1.c not built: see compiled.py)")
                + ("" if self.model is not None else "; waiting for robot_description"))

    def describe_bounds(self) -> str:
        """The newest effective bounds (rad/s) and what set them."""
        up, lo = self.eff[0], self.eff[1]
        return (f"bounds upper {[round(v, 4) for v in up]}, lower {[round(v, 4) for v in lo]} rad/s, "
                f"set by {self.arbiter.limiting}")

    def activate(self) -> None:
        """Commanding starts (again): no command is in flight (the drive braked meanwhile)."""
        if self.predictor is not None:
            self.predictor.reset()
        if self.hold is not None:  # a stop is held from where the arm is when it comes
            self.hold.reset()

    def runtime_config(self, cfg: "ControllerConfig") -> "ControllerConfig":
        """``cfg`` with the gains derived and checked as at start-up (once a model is installed);
        ``ValueError`` if the check refuses them."""
        if self.model is None:
            return cfg
        return replace(cfg, smc=tuple(self.gains.gains(cfg, self.model, self.inputs.q)[0]))

    def apply(self, cfg: "ControllerConfig") -> None:
        """Make ``cfg`` the configuration; its runtime values act from the next step.
        ``ValueError`` if the position limits refuse them (a deceleration above eta_dot_max)."""
        if self.model is not None:
            floor = law_floor(cfg.margin, [p.eta_min for p in cfg.smc])
            decel = tuple(p.eta_dot_max for p in cfg.smc)
            if self.hold is None or self.hold.floor != tuple(floor) or self.hold.decel != decel:
                self.hold = StopHold(floor, decel)
            limits = build_position_limits(cfg.position_limits, cfg.position_margin, cfg.position_decel, self.model,
                                           cfg.smc, cfg.margin, cfg.position_range)
            if limits is not None and self.position_limits is not None:
                limits.clamps = self.position_limits.clamps
            self.position_limits = limits
        self.psi = apply_runtime(cfg, self.ctrl, self.arbiter, self.model)
        self.cfg = cfg

    def clamp_reference(self) -> None:
        """Clamp the newest set-point to the position ranges less the margin (in place);
        :attr:`clamped` says which joints were."""
        if self.position_limits is None or self.inputs.w is None:
            self.clamped = ()
        else:
            self.clamped = tuple(self.position_limits.clamp(self.inputs.w))

    def lock_joints(self, names: Sequence[str], positions: Sequence[float]) -> LogLine:
        """Once: lock the uncontrolled joints at the positions of the first joint state."""
        self.locks_pending = False
        return lock_uncontrolled(self.model, names, positions)

    def set_payload(self, force_n: Tuple[float, float, float]) -> bool:
        """An announced payload force (world frame, N) at ``payload_link``; False if it waits for
        the model.  ``ValueError`` if the model refuses it."""
        if self.model is None:
            self.pending_payload = force_n
            return False
        self.model.set_payload(self.cfg.payload_link, force_n)
        return True

    def safe_torque(self) -> Optional[List[float]]:
        """Gravity compensation ``g(q)`` (N m) of the nominal model at the last valid pose; None
        without a state or model.  Without feedback no velocity can be controlled; zero torque
        would let the arm fall; a held gravity torque keeps it where it is (up to the unknown
        payload and friction) while the drive's brake or command timeout engages."""
        if self.inputs.q is None or self.ctrl is None:
            return None
        return self.model.gravity(self.inputs.q)

    def step(self, now: float, t_wall: float) -> List[float]:
        """One control step at monotonic time ``now`` and system time ``t_wall`` (s): the torque
        (N m, possibly non-finite: the caller checks), with :attr:`eff` and :attr:`valid_us` set."""
        ctrl, pred, inp = self.ctrl, self.predictor, self.inputs
        stamp, q_sampled, qd_sampled = inp.stamp_state, inp.q, inp.qd
        if pred is None:
            q, qd = q_sampled, qd_sampled
            t_bound = stamp
        else:
            q, qd = pred.predict(q_sampled, qd_sampled, stamp, t_wall)
            # the bound at the instant the law's state is predicted for: a falling bound is
            # followed along its rate that far (only ever lowers it)
            t_bound = stamp + pred.last_horizon_s
        limits = self.position_limits
        if limits is not None:  # a bound of the state the law runs on
            b, r = limits.bounds(q, qd)
            self.arbiter.set_state_bounds(POSITION_SOURCE, now, b, r)
        # a joint whose bound is 0 (a stop) holds its position under the law's smallest bound
        w, eff = self.hold.apply(self.arbiter.effective(now, t_bound), q, qd, inp.w)
        self.eff = eff
        up, lo, upd, lod = eff
        tau = ctrl.step(q, qd, w, up, lo, upd, lod)
        # its validity, from its state's sample time: the earliest it can act (age +
        # actuation_delay_min) plus how long it may act from there before a joint could reach its
        # bound, from the nearer of the sampled and the predicted velocity (at most to the instant
        # the law's state is for + one period + command_validity_margin); then the drive brakes
        age = t_wall - stamp
        cfg = self.cfg
        if pred is not None and age > pred.max_horizon_s:
            # a state older than the prediction horizon says nothing about the arm now (a starved
            # host, unsynchronised clocks): its command is sent expired, the drive keeps braking
            self.valid_us = 0
        else:
            end = command_hold_s(qd, ctrl.last_nu, up, lo, upd, lod, self.psi,
                                 pred.last_horizon_s if pred is not None else 0.0, cfg.validity_cap,
                                 qd_sampled if qd is not qd_sampled else None)
            self.valid_us = int(((age if age > 0.0 else 0.0) + cfg.actuation_delay_min + end) * 1e6)
        return tau

    def record(self, t_wall: float, tau: Sequence[float]) -> None:
        """A torque sent at system time ``t_wall`` (s): the predictor accounts for it in flight."""
        if self.predictor is not None:
            self.predictor.record(t_wall, tau)

    def position_clamps(self) -> Tuple[Tuple[str, int], ...]:
        """(joint, set-points clamped so far) of each joint with a position limit."""
        p = self.position_limits
        if p is None:
            return ()
        return tuple((p.names[j], p.clamps[j]) for j in p.limited)

    def law_health(self) -> Optional[LawHealth]:
        """The law's part of the health status; None without a controller."""
        ctrl = self.ctrl
        if ctrl is None:
            return None
        return LawHealth(tuple(MODE_NAMES[r.mode] for r in ctrl.last), tuple(ctrl.peak_torque),
                         tuple(self.model.effort_limits), self.eff, tuple(ctrl.last_eta), tuple(self.arbiter.limiting))

    def prediction_health(self) -> Optional[PredictionHealth]:
        """The delay compensation's part of the health status; None without it."""
        p = self.predictor
        if p is None:
            return None
        return PredictionHealth(p.stale_age_count, self.stale_logged, p.max_horizon_s, p.last_age_s, p.age_stats(),
                                p.last_horizon_s, p.actuation_delay_s)

    def source_health(self, sources: Sequence[str], now: float) -> Tuple[SourceHealth, ...]:
        """Each bound topic's state at monotonic time ``now`` (s)."""
        a = self.arbiter
        return tuple(SourceHealth(n, a.waiting(n), a.timed_out(n, now), a.age_s(n, now)) for n in sources)

    def pack_state(self, buf: List[float], tau: Sequence[float]) -> None:
        """The newest step as ``controller_state`` rows, one of :data:`ROW` values per joint in
        :data:`~constrained_smc_ros.core.controller_state.STATE_FIELDS` order."""
        ctrl = self.ctrl
        up, lo = self.eff[0], self.eff[1]
        e = ctrl.last_eta
        who = self.arbiter.limiting if self.position_limits is not None else None
        nj = len(up)
        k, n = 0, ROW
        for j, r in enumerate(ctrl.last):
            flags = 0.0 if who is None else float((who[j] == POSITION_SOURCE) + 2 * (who[nj + j] == POSITION_SOURCE))
            buf[k:k + n] = (float(r.mode), r.sigma_r, r.sigma_c1, r.sigma_c2, up[j], lo[j], e[2 * j], e[2 * j + 1],
                            r.u, tau[j], flags)
            k += n

