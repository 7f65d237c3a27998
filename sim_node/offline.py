"""ROS-free closed loop of Section IV: A -> B -> C with friction, payload and funnel bounds.

Run ``python -m sim_node.offline --help``.  The controller is sampled at ``--rate-hz`` with a
zero-order hold of its torque; the plant (58) is integrated with RK4 at ``--plant-step-s``.
The same core classes run inside the ROS nodes: ``WaypointSequencer`` (manager),
``BoundArbiter`` and ``TwoLinkConstrainedController`` (controller), ``TwoLinkPlant`` (simulator).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

from constrained_smc_ros.bounds import BoundArbiter
from constrained_smc_ros.controller import TwoLinkConstrainedController
from constrained_smc_ros.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.trace import Trace
from constrained_smc_ros.two_link import TwoLinkParams, forward_kinematics
from constrained_smc_ros.waypoints import (
    DEG,
    PAPER_FUNNEL_A_C,
    PAPER_FUNNEL_B_C,
    PAPER_MARGIN_RAD_S,
    PAPER_SWITCH_DISTANCE_M,
    PAPER_WAYPOINTS,
    WaypointSequencer,
    make_waypoints,
)
from sim_node.plant import FrictionParams, TwoLinkPlant

GRAVITY_M_S2 = 9.81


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
        ratio = 1.0 / (self.rate_hz * self.plant_step_s)
        n_sub = int(round(ratio))
        if n_sub < 1 or abs(ratio - n_sub) > 1e-6 * ratio:
            raise ValueError(
                f"the controller period 1/rate_hz = {1.0 / self.rate_hz!r} s must be a whole number of "
                f"plant steps ({self.plant_step_s!r} s)"
            )
        return n_sub


def run_scenario(cfg: ScenarioConfig) -> Tuple[Dict[str, object], Optional[Trace]]:
    """Run the closed loop; return the metrics and, if ``cfg.record``, the trace at the controller rate."""
    n_sub = cfg.validate()
    model = TwoLinkParams()
    waypoints = make_waypoints(cfg.waypoints, model)
    seq = WaypointSequencer(waypoints, model, cfg.switch_distance_m, cfg.payload_at)
    plant = TwoLinkPlant(waypoints[0].q, model, FrictionParams().scaled(cfg.friction_scale))
    plant.brake_engaged = False  # the offline controller commands from t = 0
    ctrl = TwoLinkConstrainedController(cfg.smc, model, cfg.margin_rad_s)
    arbiter = BoundArbiter(2, [100.0, 100.0], cfg.smc.eta_dot_max, {"velocity_bounds": 0.0}, fallback=1.0)
    trace = Trace.empty([w.name for w in waypoints], [(w.x, w.y) for w in waypoints]) if cfg.record else None

    h = cfg.plant_step_s
    period = 1.0 / cfg.rate_hz
    a_c, b_c = cfg.funnel_a_c, cfg.funnel_b_c
    max_ratio = [0.0, 0.0]
    max_violation = 0.0
    violation_steps = 0
    peak_tau = [0.0, 0.0]
    sum_dtau2 = 0.0
    n_steps = 0
    prev_tau: Optional[Tuple[float, float]] = None
    t_payload: Optional[float] = None
    k = 0
    wall0 = time.perf_counter()
    while True:
        t = k * period
        if t > cfg.duration_s + 1e-12:
            break
        q1, q2, v1, v2 = plant.state
        reached = seq.update(t, (q1, q2))  # manager: switch at 5 mm (Section IV)
        if reached is not None and reached == cfg.payload_at and cfg.payload_kg > 0.0:
            plant.payload_force_n = cfg.payload_kg * GRAVITY_M_S2  # eq. (71), F_y at WP-B
            t_payload = t
        if seq.done:
            break
        w1, w2 = seq.target.q
        bounds, rates = seq.funnel((q1, q2), (v1, v2), a_c, b_c)  # eq. (61)
        arbiter.update("velocity_bounds", t, bounds + bounds + rates + rates)
        up, lo, upd, lod = arbiter.effective(t)
        tau1, tau2 = ctrl.step((q1, q2), (v1, v2), (w1, w2), up, lo, upd, lod)
        if not (math.isfinite(tau1) and math.isfinite(tau2)):
            raise FloatingPointError(f"non-finite torque at t={t:.4f} s: ({tau1}, {tau2})")
        if prev_tau is not None:
            sum_dtau2 += (tau1 - prev_tau[0]) ** 2 + (tau2 - prev_tau[1]) ** 2
        prev_tau = (tau1, tau2)
        n_steps += 1
        peak_tau[0] = max(peak_tau[0], abs(tau1))
        peak_tau[1] = max(peak_tau[1], abs(tau2))
        if trace is not None:
            r1, r2 = ctrl.last
            e = ctrl.last_eta
            x, y = forward_kinematics(q1, q2, model)
            trace.append(t, (q1, q2), (v1, v2), (w1, w2), up, lo, (e[0], e[2]), (e[1], e[3]), (tau1, tau2),
                         (r1.mode, r2.mode), (r1.sigma_r, r2.sigma_r), (r1.sigma_c1, r2.sigma_c1),
                         (r1.sigma_c2, r2.sigma_c2), (x, y))
        for _ in range(n_sub):
            plant.step(tau1, tau2, h)
            # monitor |qdot_j| / l_j at every plant step with the active waypoint's bound (eq. 61)
            e1 = w1 - plant.q1
            e2 = w2 - plant.q2
            l1 = (a_c * e1 * e1 + b_c) * DEG
            l2 = (a_c * e2 * e2 + b_c) * DEG
            a1 = abs(plant.qd1)
            a2 = abs(plant.qd2)
            if a1 > max_ratio[0] * l1:
                max_ratio[0] = a1 / l1
            if a2 > max_ratio[1] * l2:
                max_ratio[1] = a2 / l2
            if a1 >= l1 or a2 >= l2:
                violation_steps += 1
                max_violation = max(max_violation, a1 - l1, a2 - l2)
        k += 1
    wall = time.perf_counter() - wall0
    names = [w.name for w in waypoints]
    reached_names = [n for n, _ in seq.reached]
    t_end = k * period
    metrics: Dict[str, object] = {
        "completed": seq.done and violation_steps == 0,
        "reached": reached_names,
        "waypoints": names[1:],
        "t_waypoints": {n: round(tw, 6) for n, tw in seq.reached},
        "t_payload_s": t_payload,
        "max_velocity_ratio": [round(r, 6) for r in max_ratio],
        "max_violation_deg_s": round(max_violation / DEG, 6),
        "violation_plant_steps": violation_steps,
        "peak_torque_nm": [round(v, 3) for v in peak_tau],
        "chattering_rms_dtau_nm": round(math.sqrt(sum_dtau2 / max(1, n_steps - 1)), 4),
        "sim_time_s": round(t_end, 6),
        "wall_time_s": round(wall, 4),
        "real_time_factor": round(t_end / wall, 3) if wall > 0 else None,
        "rate_hz": cfg.rate_hz,
        "plant_step_s": cfg.plant_step_s,
        "eps": {n: getattr(cfg.smc, n) for n in ("eps_r", "eps_b", "eps_c", "eps_q")},
        "payload_kg": cfg.payload_kg,
        "friction_scale": cfg.friction_scale,
    }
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
    )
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
        from constrained_smc_ros import plotting

        if args.plot:
            plotting.plot_fig2(trace, args.plot)
        if args.plot_modes:
            plotting.plot_modes(trace, args.plot_modes)
    ratio = metrics["max_velocity_ratio"]
    print(f"reached {metrics['reached']} at {metrics['t_waypoints']} s; max |qdot|/l = "
          f"{ratio[0]:.4f}, {ratio[1]:.4f}; violation {metrics['max_violation_deg_s']} deg/s; "
          f"wall {metrics['wall_time_s']} s (x{metrics['real_time_factor']} real time)")
    if args.json:
        print(json.dumps(metrics, sort_keys=True))
    return 0 if metrics["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
