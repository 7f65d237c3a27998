"""ROS-free closed loop of Section IV: A -> B -> C with friction, payload and funnel bounds.

Run ``python -m sim_node.offline --help``.  The controller is sampled at ``--rate-hz`` with a
zero-order hold of its torque; the plant (58) is integrated with RK4 at ``--plant-step-s``.
``--delay-ms``/``--jitter-ms`` delay every torque as a drive's fieldbus does, and the controller
compensates it by prediction unless ``--no-delay-compensation`` (:mod:`sim_node.loops.delay`,
``docs/timing.md``).
The same core classes run inside the ROS nodes: ``WaypointSequencer`` (manager),
``BoundArbiter`` and ``ConstrainedController`` (controller), ``TwoLinkPlant`` (simulator).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Protocol, Sequence, Tuple

from constrained_smc_ros.analysis.trace import Trace
from constrained_smc_ros.core.bounds import BoundArbiter
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.paper import (
    DEG,
    GRAVITY_M_S2,
    PAPER_FUNNEL_A_C,
    PAPER_FUNNEL_B_C,
    PAPER_MARGIN_RAD_S,
    PAPER_SWITCH_DISTANCE_M,
    PAPER_WAYPOINTS,
)
from constrained_smc_ros.core.sequencers import WaypointSequencer, make_waypoints
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, forward_kinematics
from sim_node.loops.delay import (
    DelayedActuation,
    DelaySettings,
    add_delay_arguments,
    control_step,
    delay_from_args,
    delay_metrics,
)
from sim_node.loops.report import finish, progress_metrics, timing_metrics
from sim_node.plants.two_link import FrictionParams, TwoLinkPlant, computed_torque_uncertainty


@dataclass
class ScenarioConfig:
    """Everything that defines one offline run; defaults reproduce the paper."""

    rate_hz: float = 1000.0
    plant_step_s: float = 1e-4
    smc: SmcParams = field(default_factory=lambda: SmcParams(**DEFAULT_EPS))
    payload_kg: float = 80.0
    payload_at: Optional[str] = "B"
    friction_scale: float = 1.0
    duration_s: float = 30.0
    margin_rad_s: float = PAPER_MARGIN_RAD_S
    funnel_a_c: float = PAPER_FUNNEL_A_C
    funnel_b_c: float = PAPER_FUNNEL_B_C
    waypoints: Sequence[Tuple[str, float, float]] = PAPER_WAYPOINTS
    switch_distance_m: float = PAPER_SWITCH_DISTANCE_M
    record: bool = False
    #: the controller's nominal model from a URDF of the robot (Pinocchio) instead of eqs. (68)-(70);
    #: ``nominal_armature`` per joint (kg m^2), e.g. ``config/two_link_table2.urdf`` with (0, 99)
    nominal_urdf: Optional[str] = None
    nominal_armature: Tuple[float, float] = (0.0, 0.0)
    #: the drive's actuation delay and its compensation (default none: the paper's lock-step loop)
    delay: DelaySettings = field(default_factory=DelaySettings)

    def validate(self) -> int:
        """Check the values; return the number of plant steps per controller period."""
        for name in ("rate_hz", "plant_step_s", "duration_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if self.plant_step_s > 1e-4 + 1e-15:
            raise ValueError(f"plant_step_s must be <= 1e-4 s, got {self.plant_step_s!r}")
        for name in ("payload_kg", "friction_scale"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be >= 0, got {v!r}")
        self.delay.validate()
        ratio = 1.0 / (self.rate_hz * self.plant_step_s)
        n_sub = int(round(ratio))
        if n_sub < 1 or abs(ratio - n_sub) > 1e-6 * ratio:
            raise ValueError(
                f"the controller period 1/rate_hz = {1.0 / self.rate_hz!r} s must be a whole number of "
                f"plant steps ({self.plant_step_s!r} s)"
            )
        return n_sub


class Controller(Protocol):
    """What :func:`run_scenario` needs of a controller (``ConstrainedController`` is one).

    ``step`` gets the state, the set-points and the effective bounds and returns the torques;
    ``last`` (two ``LawOutput``) and ``last_eta`` are read only when the run is recorded.
    """

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float],
             lower_dot: Sequence[float]) -> Tuple[float, float]: ...


#: Builds the controller of a run from its config and the nominal model.
ControllerFactory = Callable[[ScenarioConfig, TwoLinkParams], Controller]


def run_scenario(
    cfg: ScenarioConfig,
    controller_factory: Optional[ControllerFactory] = None,
    measure_psi: bool = False,
) -> Tuple[Dict[str, object], Optional[Trace]]:
    """Run the closed loop; return the metrics and, if ``cfg.record``, the trace at the controller rate.

    Args:
        cfg: the scenario.
        controller_factory: builds another controller to run through the same loop and monitor
            (baselines); default the paper's :class:`ConstrainedController`.
        measure_psi: also record ``max_abs_psi``, the largest ``|Psi_j|`` of eqs. (64)-(65)
            (:func:`sim_node.plants.two_link.computed_torque_uncertainty`) over every plant step.
    """
    n_sub = cfg.validate()
    model = TwoLinkParams()
    waypoints = make_waypoints(cfg.waypoints, model)
    seq = WaypointSequencer(waypoints, model, cfg.switch_distance_m, cfg.payload_at)
    friction = FrictionParams().scaled(cfg.friction_scale)
    plant = TwoLinkPlant(waypoints[0].q, model, friction)
    plant.brake_engaged = False  # the offline controller commands from t = 0
    if controller_factory is None:
        if cfg.nominal_urdf is not None:
            from constrained_smc_ros.models.urdf import UrdfModel  # Pinocchio, only here

            nominal = UrdfModel(cfg.nominal_urdf, ["joint1", "joint2"], armature=cfg.nominal_armature)
        else:
            nominal = TwoLinkModel(model)
        ctrl: Controller = ConstrainedController(cfg.smc, nominal, cfg.margin_rad_s)
    else:
        ctrl = controller_factory(cfg, model)
    arbiter = BoundArbiter(2, [100.0, 100.0], cfg.smc.eta_dot_max, {"velocity_bounds": 0.0}, fallback=1.0)
    # the drive's delay (None: none, the undelayed loop) and the controller's prediction over it
    actuation = DelayedActuation(cfg.delay, cfg.plant_step_s) if cfg.delay.active else None
    known = getattr(ctrl, "model", None)  # the controller's nominal model (a baseline's may have none)
    predictor = cfg.delay.predictor(known if isinstance(known, RobotModel) else TwoLinkModel(model), 1.0 / cfg.rate_hz)
    if actuation is not None:
        plant.brake_engaged = True  # until the first command takes effect
    trace = Trace.empty([w.name for w in waypoints], [(w.x, w.y) for w in waypoints]) if cfg.record else None

    h = cfg.plant_step_s
    period = 1.0 / cfg.rate_hz
    duration_end = cfg.duration_s + 1e-12
    a_c, b_c = cfg.funnel_a_c, cfg.funnel_b_c
    deg = DEG
    mr1 = mr2 = 0.0  # max |qdot_j| / l_j
    max_violation = 0.0
    violation_steps = 0
    peak1 = peak2 = 0.0
    psi1 = psi2 = 0.0  # max |Psi_j|
    sum_dtau2 = 0.0
    n_steps = 0
    prev1 = prev2 = 0.0
    t_payload: Optional[float] = None
    payload_at = cfg.payload_at
    payload_force = cfg.payload_kg * GRAVITY_M_S2 if cfg.payload_kg > 0.0 else 0.0
    isfinite = math.isfinite
    seq_update = seq.update
    seq_funnel = seq.funnel
    arb_update = arbiter.update
    arb_effective = arbiter.effective
    ctrl_step = ctrl.step
    advance = plant.advance
    states: List[Tuple[float, float, float, float]] = []
    clear = states.clear
    k = 0
    wall0 = time.perf_counter()
    while True:
        t = k * period
        if t > duration_end:
            break
        q1, q2, v1, v2 = plant.q1, plant.q2, plant.qd1, plant.qd2
        reached = seq_update(t, (q1, q2))  # manager: switch at 5 mm (Section IV)
        if reached is not None and reached == payload_at and cfg.payload_kg > 0.0:
            plant.payload_force_n = payload_force  # eq. (71), F_y at WP-B
            t_payload = t
        if seq.done:
            break
        w1, w2 = seq.target.q
        bounds, rates = seq_funnel((q1, q2), (v1, v2), a_c, b_c)  # eq. (61)
        arb_update("velocity_bounds", t, bounds + bounds + rates + rates)
        up, lo, upd, lod = arb_effective(t)
        tau1, tau2 = control_step(ctrl_step, predictor, t, (q1, q2), (v1, v2), (w1, w2), up, lo, upd, lod)
        if not (isfinite(tau1) and isfinite(tau2)):
            raise FloatingPointError(f"non-finite torque at t={t:.4f} s: ({tau1}, {tau2})")
        if n_steps:
            sum_dtau2 += (tau1 - prev1) ** 2 + (tau2 - prev2) ** 2
        prev1 = tau1
        prev2 = tau2
        n_steps += 1
        a1 = abs(tau1)
        if a1 > peak1:
            peak1 = a1
        a2 = abs(tau2)
        if a2 > peak2:
            peak2 = a2
        if trace is not None:
            r1, r2 = ctrl.last  # type: ignore[attr-defined]
            e = ctrl.last_eta  # type: ignore[attr-defined]
            x, y = forward_kinematics(q1, q2, model)
            trace.append(t, (q1, q2), (v1, v2), (w1, w2), up, lo, (e[0], e[2]), (e[1], e[3]), (tau1, tau2),
                         (r1.mode, r2.mode), (r1.sigma_r, r2.sigma_r), (r1.sigma_c1, r2.sigma_c1),
                         (r1.sigma_c2, r2.sigma_c2), (x, y))
        clear()
        if actuation is None:
            advance(tau1, tau2, h, n_sub, states)
        else:  # the command takes effect when due; the plant holds the previous one until then
            actuation.send(t, (tau1, tau2))
            for tau, n in actuation.chunks(k * n_sub, n_sub):
                plant.brake_engaged = tau is None
                if tau is None:
                    advance(0.0, 0.0, h, n, states)
                else:
                    advance(tau[0], tau[1], h, n, states)
        # monitor |qdot_j| / l_j at every plant step with the active waypoint's bound (eq. 61)
        for s1, s2, s3, s4 in states:
            e1 = w1 - s1
            e2 = w2 - s2
            l1 = (a_c * e1 * e1 + b_c) * deg
            l2 = (a_c * e2 * e2 + b_c) * deg
            a1 = abs(s3)
            a2 = abs(s4)
            if a1 > mr1 * l1:
                mr1 = a1 / l1
            if a2 > mr2 * l2:
                mr2 = a2 / l2
            if a1 >= l1 or a2 >= l2:
                violation_steps += 1
                max_violation = max(max_violation, a1 - l1, a2 - l2)
        if measure_psi:
            fy = plant.payload_force_n * plant.payload_sign
            for s1, s2, s3, s4 in states:
                p1, p2 = computed_torque_uncertainty(s1, s2, s3, s4, fy, model, friction)
                if abs(p1) > psi1:
                    psi1 = abs(p1)
                if abs(p2) > psi2:
                    psi2 = abs(p2)
        k += 1
    max_ratio = [mr1, mr2]
    peak_tau = [peak1, peak2]
    wall = time.perf_counter() - wall0
    t_end = k * period
    metrics: Dict[str, object] = {
        **progress_metrics(seq.reached, seq.done, [w.name for w in waypoints], violation_steps, t_payload),
        "max_velocity_ratio": [round(r, 6) for r in max_ratio],
        "max_violation_deg_s": round(max_violation / DEG, 6),
        "violation_plant_steps": violation_steps,
        "peak_torque_nm": [round(v, 3) for v in peak_tau],
        "chattering_rms_dtau_nm": round(math.sqrt(sum_dtau2 / max(1, n_steps - 1)), 4),
        **timing_metrics(t_end, wall),
        "rate_hz": cfg.rate_hz,
        "plant_step_s": cfg.plant_step_s,
        "eps": {n: getattr(cfg.smc, n) for n in ("eps_r", "eps_b", "eps_c", "eps_q")},
        "payload_kg": cfg.payload_kg,
        "friction_scale": cfg.friction_scale,
        "delay": delay_metrics(cfg.delay, actuation, predictor),
    }
    if measure_psi:
        metrics["max_abs_psi"] = [round(psi1, 6), round(psi2, 6)]
    if trace is not None:
        trace.t_payload = t_payload
        trace.t_waypoints = dict(seq.reached)
    return metrics, trace


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m sim_node.offline``."""
    d = SmcParams()
    ap = argparse.ArgumentParser(
        prog="python -m sim_node.offline",
        description="Offline closed loop of the paper's Section IV (no ROS).",
    )
    ap.add_argument("--rate-hz", type=float, default=1000.0, help="controller rate (Hz), default 1000")
    ap.add_argument("--plant-step-s", type=float, default=1e-4, help="RK4 step (s), <= 1e-4")
    for name, value in DEFAULT_EPS.items():
        ap.add_argument("--" + name.replace("_", "-"), type=float, default=value,
                        help=f"boundary layer {name} (default {value})")
    for name in ("mu_r", "mu_c", "psi_max", "gamma_min", "gamma_max", "eta_dot_max", "eta_min", "mu_a"):
        ap.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(d, name),
                        help=f"Algorithm 1 parameter (default {getattr(d, name)})")
    ap.add_argument("--a0", type=float, default=None, help="tracking slope 1/s (default etadot_M/eta_m + mu_a)")
    ap.add_argument("--payload-kg", type=float, default=80.0, help="payload picked up at B (kg)")
    ap.add_argument("--friction-scale", type=float, default=1.0, help="scale of f_v and f_s of Table II")
    ap.add_argument("--margin-deg-s", type=float, default=4.0, help="l - eta of eq. (66), deg/s")
    ap.add_argument("--duration-s", type=float, default=30.0, help="cap on simulated time (s)")
    ap.add_argument("--nominal-urdf", metavar="FILE",
                    help="controller's model from this URDF (Pinocchio), e.g. config/two_link_table2.urdf")
    ap.add_argument("--armature", default="0,0", help="with --nominal-urdf: armature per joint, kg m^2 "
                    "(config/two_link_table2.urdf needs 0,99)")
    add_delay_arguments(ap)
    ap.add_argument("--json", action="store_true", help="print the metrics as one JSON line (last line)")
    ap.add_argument("--plot", metavar="FILE", help="write the Fig. 2 figure (PNG, SVG or PDF by extension)")
    ap.add_argument("--plot-modes", metavar="FILE", help="write the sliding-variable / mode figure")
    return ap


def config_from_args(args: argparse.Namespace) -> ScenarioConfig:
    """Turn parsed arguments into a validated :class:`ScenarioConfig` (ValueError on bad values)."""
    smc = SmcParams(
        mu_r=args.mu_r, mu_c=args.mu_c, psi_max=args.psi_max, gamma_min=args.gamma_min,
        gamma_max=args.gamma_max, eta_dot_max=args.eta_dot_max, eta_min=args.eta_min, mu_a=args.mu_a,
        a0=args.a0, eps_r=args.eps_r, eps_b=args.eps_b, eps_c=args.eps_c, eps_q=args.eps_q,
    )
    cfg = ScenarioConfig(
        rate_hz=args.rate_hz, plant_step_s=args.plant_step_s, smc=smc, payload_kg=args.payload_kg,
        friction_scale=args.friction_scale, duration_s=args.duration_s,
        margin_rad_s=args.margin_deg_s * DEG, record=bool(args.plot or args.plot_modes),
        delay=delay_from_args(args),
    )
    if args.nominal_urdf:
        armature = [float(v) for v in str(args.armature).split(",")]
        if len(armature) != 2:
            raise ValueError(f"--armature needs two values, got {args.armature!r}")
        with open(args.nominal_urdf, encoding="utf-8") as f:
            cfg.nominal_urdf = f.read()
        cfg.nominal_armature = (armature[0], armature[1])
    cfg.validate()
    return cfg


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point; exit status 0 only if every waypoint was reached with no bound violation."""
    args = build_parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    metrics, trace = run_scenario(cfg)
    if trace is not None:
        from constrained_smc_ros.analysis import plotting

        if args.plot:
            plotting.plot_fig2(trace, args.plot)
        if args.plot_modes:
            plotting.plot_modes(trace, args.plot_modes)
    ratio = metrics["max_velocity_ratio"]
    return finish(metrics, f"max |qdot|/l = {ratio[0]:.4f}, {ratio[1]:.4f}; violation "
                           f"{metrics['max_violation_deg_s']} deg/s", args.json)


if __name__ == "__main__":
    sys.exit(main())
