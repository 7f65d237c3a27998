"""ROS-free closed loop for any arm from its URDF: the Pinocchio nominal model against a MuJoCo plant.

Run ``python -m sim_node.offline_arm --help``.  The same core runs inside the ROS nodes:
``JointSpaceSequencer`` (manager), ``BoundArbiter``, ``UrdfModel``, ``ConstrainedController`` and
``robustness.gains_for_model`` (controller), ``MujocoPlant`` (mujoco_sim).  The parameters come
from the preset's (or ``--params``) ROS parameter file, so an offline run and a launch run of a
preset use the same values.  The controller is sampled at ``rate_hz`` with a zero-order hold of
its torque; the plant takes whole MuJoCo steps; ``|qdot_j|`` is monitored at every step against
``min(l_j, URDF limit_j)``, with ``l_j`` the funnel of eq. (61) of the active waypoint.
``--delay-ms``/``--jitter-ms`` delay every torque as the two-link offline run does, on the grid of
the MuJoCo timestep (``--timestep-s``), compensated by prediction unless
``--no-delay-compensation`` (:mod:`sim_node.loops.delay`, ``docs/timing.md``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from constrained_smc_ros.analysis.trace import Trace
from constrained_smc_ros.core.bounds import BoundArbiter
from constrained_smc_ros.core.build import POSITION_SOURCE, build_position_limits
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.gain_check import gains_for_model
from constrained_smc_ros.core.paper import DEG, GRAVITY_M_S2
from constrained_smc_ros.core.position_limits import law_floor
from constrained_smc_ros.core.robustness import nominal_terms, sample_configurations
from constrained_smc_ros.core.separation import SeparationParams
from constrained_smc_ros.core.sequencers import JointSpaceSequencer, JointSpaceTask
from constrained_smc_ros.core.stop_hold import StopHold
from constrained_smc_ros.formats.people_file import PeopleTrack, load_people
from constrained_smc_ros.formats.waypoint_file import load_joint_waypoints
from constrained_smc_ros.models.presets import PRESET_URDFS, preset_urdf
from constrained_smc_ros.parameters.controller import CONTROLLER
from constrained_smc_ros.parameters.shared import (
    ARM_DEFAULTS,
    SMC_DEFAULTS,
    effort_saturation,
    per_joint_values,
    smc_from_values,
    uncertainty_from_values,
    velocity_ceiling,
)
from sim_node.loops.delay import (
    DelayedActuation,
    DelaySettings,
    add_delay_arguments,
    control_step,
    delay_from_args,
    delay_metrics,
)
from sim_node.loops.report import finish, progress_metrics, timing_metrics
from sim_node.loops.separation import SEPARATION_SOURCE, SeparationLoop

CONFIG = Path(__file__).resolve().parents[2] / "config"
CONTROLLER_NODE = "constrained_smc_controller"
SIM_NODE = "mujoco_sim"


def _flatten(prefix: str, value: Any, out: Dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = value


def ros_parameters(path: "str | Path", node: str) -> Dict[str, Any]:
    """The ``ros__parameters`` of ``node`` in a ROS 2 parameter file (keys ``node``, ``/node``,
    ``/**/node``), nested names joined by dots as ROS does."""
    import yaml

    with open(path, encoding="utf-8") as f:
        doc = yaml.safe_load(f) or {}
    out: Dict[str, Any] = {}
    for key, section in doc.items():
        if str(key).split("/")[-1] == node and isinstance(section, Mapping):
            _flatten("", section.get("ros__parameters", {}), out)
    return out


@dataclass
class ArmScenario:
    """One offline arm run: the robot, the task, the parameters of both sides."""

    urdf: str
    task: JointSpaceTask
    controller: Dict[str, Any] = field(default_factory=dict)  # controller node parameters
    sim: Dict[str, Any] = field(default_factory=dict)  # mujoco_sim parameters
    duration_s: float = 60.0
    record: bool = False
    announce_payload: bool = True  # False: the plant carries the payload, the model is not told
    delay: DelaySettings = field(default_factory=DelaySettings)  # the drive's delay, its compensation
    #: (t_s, rad/s, rad/s^2): from t_s on every joint's bound falls at this rate (0: at once) to
    #: this value, sent with its rate (4N) as velocity_bounds_override carries it
    bound_cut: Optional[Tuple[float, float, float]] = None
    people: Optional[PeopleTrack] = None  # people around the arm (a people file)
    separation_monitor: bool = True  # with people: bound the joints by their separation (core/separation.py)
    separation: SeparationParams = field(default_factory=SeparationParams)
    separation_series: bool = False  # keep the separation's per-step series (metrics["separation_series"])


def build_controller(sc: ArmScenario, locked: Mapping[str, float]):
    """The controller side exactly as the node builds it: model, gains (derived and checked),
    ceilings, effort limits, position limits (the goals checked against them).  Returns
    ``(model, ctrl, ceiling, checks, limits)``, ``limits`` None without a finite position limit."""
    from constrained_smc_ros.models.urdf import UrdfModel

    p = {**SMC_DEFAULTS, **ARM_DEFAULTS, **sc.controller}  # the node's defaults, then the file's values
    joints = list(sc.task.joints)
    n = len(joints)
    if "joints" in sc.controller and list(sc.controller["joints"]) != joints:
        raise ValueError(f"the parameter file's joints {sc.controller['joints']} differ from the waypoint "
                         f"file's {joints}")
    model = UrdfModel(sc.urdf, joints, armature=per_joint_values("armature", p["armature"], n, strict=False),
                      locked_positions=locked, compensate_friction=bool(p["compensate_urdf_friction"]))
    ceiling, _ = velocity_ceiling(per_joint_values("max_velocity", p["max_velocity"], n), model)
    limits = p["effort_limits"]
    effort = effort_saturation(limits if limits == "urdf" else
                               per_joint_values("effort_limits", limits, n, strict=False), model)
    smc = [smc_from_values(p)] * n
    unc = uncertainty_from_values(p, n)
    samples = sample_configurations(model, int(p["uncertainty.samples"]), include=[list(sc.task.start)])
    terms = nominal_terms(model, ceiling, samples, unc.payload_link)
    margin = float(p["bound_margin"])
    smc, checks = gains_for_model(model, smc, unc, bool(p["uncertainty.derive"]), margin, 1.0 / float(p["rate_hz"]),
                                  ceiling, samples, terms, effort, (), str(p["robustness_check"]))
    ctrl = ConstrainedController(smc, model, margin, effort_limits_nm=effort)
    pos = {name: p.get(name, CONTROLLER[name].default) for name in
           ("position_limits.enabled", "position_limits.margin", "position_limits.deceleration")}
    limits = build_position_limits(bool(pos["position_limits.enabled"]), float(pos["position_limits.margin"]),
                                   float(pos["position_limits.deceleration"]), model, smc, [margin] * n)
    if limits is not None:  # the goals, as the manager checks them at load
        limits.check_waypoints([(w.name, w.q) for w in sc.task.goals])
    return model, ctrl, ceiling, checks, limits


def cut_bound(cut: Tuple[float, float, float], t_s: float, ceiling: Sequence[float]
              ) -> Tuple[List[float], List[float]]:
    """The bound cut ``(t_cut, value, rate)`` at ``t_s`` >= t_cut: per joint the bound (rad/s),
    falling from the ceiling at ``rate`` (rad/s^2; 0: at once) to ``value``, and its rate."""
    t_cut, value, rate = cut
    bounds, rates = [], []
    for c in ceiling:
        b = value if rate <= 0.0 else max(value, c - rate * (t_s - t_cut))
        bounds.append(b)
        rates.append(-rate if value < b else 0.0)
    return bounds, rates


def build_plant(sc: ArmScenario):
    """The true robot exactly as the mujoco_sim node builds it (``mismatch.*`` from the file)."""
    from sim_node.plants.mujoco_arm import Mismatch, MujocoPlant

    s = sc.sim
    joints = list(sc.task.joints)
    mismatch = Mismatch(damping=s.get("mismatch.damping", 0.0), friction_loss=s.get("mismatch.friction_loss", 0.0),
                        armature=s.get("mismatch.armature", 0.0), mass_scale=float(s.get("mismatch.mass_scale", 1.0)))
    link = sc.task.payload.link if sc.task.payload is not None else (s.get("payload_link") or None)
    plant = MujocoPlant.from_urdf(sc.urdf, joints, list(sc.task.start), timestep=float(s.get("timestep", 1e-3)),
                                  integrator=str(s.get("integrator", "rk4")), armature=s.get("armature", 0.0),
                                  mismatch=mismatch, payload_link=link)
    plant.brake_engaged = False  # the offline controller commands from t = 0
    return plant


def run_arm(sc: ArmScenario) -> "tuple[Dict[str, object], Optional[Trace]]":
    """Run the closed loop; the metrics (keys of the two-link offline run) and, if recorded, the trace."""
    plant = build_plant(sc)
    locked = {name: q for name, q in zip(plant.joint_names, plant.positions()) if name not in sc.task.joints}
    model, ctrl, ceiling, checks, limits = build_controller(sc, locked)
    n = model.nv
    rate = float(sc.controller.get("rate_hz", 1000.0))
    period = 1.0 / rate
    h = plant.timestep
    n_sub = int(round(period / h))
    if n_sub < 1 or abs(n_sub * h - period) > 1e-9:
        raise ValueError(f"the controller period {period} s must be a whole number of MuJoCo steps ({h} s)")
    seq = JointSpaceSequencer(sc.task)
    eta_dot_max = min(p.eta_dot_max for p in ctrl.params)
    arbiter = BoundArbiter(n, ceiling, eta_dot_max, {"velocity_bounds": 0.0, "velocity_bounds_override": 0.0,
                                                     POSITION_SOURCE: 0.0, SEPARATION_SOURCE: 0.0}, fallback=0.2)
    floor = law_floor([float(margin) for margin in ctrl.margin], [p.eta_min for p in ctrl.params])
    sep = SeparationLoop(sc.people, sc.separation, model, ceiling, floor, sc.separation_monitor,
                         [sc.task.payload.link] if sc.task.payload is not None and sc.task.payload.link else []
                         ) if sc.people else None
    if sep is not None and sc.separation_series:
        sep.record()
    cut = sc.bound_cut
    # a joint told to stop (a bound 0) comes to rest and holds, as in the controller node
    hold = StopHold(floor, [p.eta_dot_max for p in ctrl.params])
    margins = [math.inf] * n  # least distance of each joint to its limits (rad)
    pos_steps = [0] * n  # control steps in which a position limit's bound was in force, per joint
    payload = sc.task.payload
    a_c, b_c = sc.task.funnel_a, sc.task.funnel_b
    vel_limits = model.velocity_limits
    sc.delay.validate()
    actuation = DelayedActuation(sc.delay, h) if sc.delay.active else None
    predictor = sc.delay.predictor(model, period)
    if actuation is not None:
        plant.brake_engaged = True  # until the first command takes effect
    trace = Trace.empty([w.name for w in seq.waypoints], joint_names=sc.task.joints,
                        waypoint_q=[w.q for w in seq.waypoints]) if sc.record else None
    ratio = [0.0] * n
    violations = 0
    t_payload = None
    k = 0
    q, qd = plant.command_state()
    zeros = [0.0] * n
    advance = plant.advance_steps  # h is the plant's timestep (n_sub checked above)
    wall0 = time.perf_counter()
    while True:
        t = k * period
        if t > sc.duration_s + 1e-12:
            break
        reached = seq.update(t, q)
        if reached is not None and payload is not None and reached == payload.at:
            plant.set_payload(payload.force_n)  # picked up at arrival, world frame
            if sc.announce_payload:
                model.set_payload(payload.link, payload.force_n)  # the manager announces it
            t_payload = t
        if seq.done:
            break
        w = list(seq.target.q)
        bounds, rates = seq.funnel(q, qd)  # eq. (61) per joint
        arbiter.update("velocity_bounds", t, bounds + bounds + rates + rates)
        if cut is not None and t >= cut[0]:
            b_cut, r_cut = cut_bound(cut, t, ceiling)
            arbiter.update("velocity_bounds_override", t, b_cut + b_cut + r_cut + r_cut)
        if sep is not None:  # the separation monitor's bound (and the run's separation figures)
            sep_bound = sep.step(t, q, qd, period)
            if sep_bound is not None:
                arbiter.update(SEPARATION_SOURCE, t, sep_bound)
        if limits is not None:  # as the controller node: a bound of the state, the set-point clamped
            limits.clamp(w)
            arbiter.set_state_bounds(POSITION_SOURCE, t, *limits.bounds(q, qd))
        up, lo, upd, lod = arbiter.effective(t)
        if sep is not None:
            sep.note_limiting(arbiter.limiting, period)
        if limits is not None:
            who = arbiter.limiting
            flags = [(who[j] == POSITION_SOURCE) + 2 * (who[n + j] == POSITION_SOURCE) for j in range(n)]
            for j in limits.limited:
                if flags[j]:
                    pos_steps[j] += 1
            if trace is not None:
                trace.position_limited.append(tuple(flags))
        w_law, (up, lo, upd, lod) = hold.apply((up, lo, upd, lod), q, qd, w)
        tau = control_step(ctrl.step, predictor, t, q, qd, w_law, up, lo, upd, lod)
        if not math.isfinite(math.fsum(tau)):
            raise FloatingPointError(f"non-finite torque at t={t:.4f} s: {tau}")
        if trace is not None:
            e = ctrl.last_eta
            r = ctrl.last
            trace.append(t, q, qd, w, up, lo, e[0::2], e[1::2], tau, [x.mode for x in r], [x.sigma_r for x in r],
                         [x.sigma_c1 for x in r], [x.sigma_c2 for x in r])
        if actuation is None:
            runs: Sequence[Tuple[Optional[Sequence[float]], int]] = ((tau, n_sub),)
        else:  # the command takes effect when due; the plant holds the previous one until then
            actuation.send(t, tau)
            runs = actuation.chunks(k * n_sub, n_sub)
        cut_now = cut_bound(cut, t, ceiling) if cut is not None and t >= cut[0] else None
        # held until the next control step; a stopped joint's bound in force is l_f (core/stop_hold.py)
        sep_now = [max(b, f) for b, f in zip(sep.bound, floor + floor)] if sep is not None and sep.bound else None
        for applied, n_steps in runs:
            if actuation is not None:
                plant.brake_engaged = applied is None
            for _ in range(n_steps):
                advance(applied if applied is not None else zeros, h, 1)
                # monitor every step: |qdot_j| < min(l_j, URDF limit_j, the position limit's bound
                # on the side it moves to), l_j of the active waypoint (eq. 61)
                bad = False
                q, qd = plant.command_state()  # the state of the next control step too
                pos_b = None
                if limits is not None:
                    pos_b = limits.bounds(q, qd)[0]
                    margins = [min(a, b) for a, b in zip(margins, limits.margins(q))]
                for j, (x, v, wj, lj) in enumerate(zip(q, qd, w, vel_limits)):
                    e = wj - x
                    lim = (a_c * e * e + b_c) * DEG
                    if lim > lj:
                        lim = lj
                    if cut_now is not None and cut_now[0][j] < lim:
                        lim = cut_now[0][j]
                    if sep_now is not None:
                        ls = sep_now[j] if v > 0.0 else sep_now[n + j]
                        if ls < lim:
                            lim = ls
                    if pos_b is not None:
                        lp = pos_b[j] if v > 0.0 else pos_b[n + j]
                        if lp < lim:
                            lim = lp
                    if v < 0.0:
                        v = -v
                    if v > ratio[j] * lim:
                        ratio[j] = v / lim
                    if v >= lim:
                        bad = True
                violations += bad
        k += 1
    wall = time.perf_counter() - wall0
    t_end = k * period
    metrics: Dict[str, object] = {
        "robot": sc.task.source,
        "joints": list(sc.task.joints),
        **progress_metrics(seq.reached, seq.done, [w.name for w in seq.waypoints], violations, t_payload),
        "max_velocity_ratio": [round(r, 6) for r in ratio],
        "violation_plant_steps": violations,
        # least distance of each joint to its position limits over the run (rad, negative past one;
        # null without limits)
        "min_position_margin_rad": [round(m, 6) if math.isfinite(m) else None for m in margins],
        "position_limited_steps": pos_steps,
        "separation": sep.metrics() if sep is not None else None,
        **({"separation_series": sep.series} if sep is not None and sep.series is not None else {}),
        "peak_torque_nm": [round(v, 3) for v in ctrl.peak_torque],
        "effort_limits_nm": [v for v in model.effort_limits],
        "saturation_steps": ctrl.saturation_count,
        "robustness": {c.joint: {"level": c.level, "k_period_over_margin": round(c.k_period_over_margin, 4)}
                       for c in checks},
        "psi_max": [round(p.psi_max, 4) for p in ctrl.params],
        **timing_metrics(t_end, wall),
        "rate_hz": rate,
        "timestep_s": h,
        "delay": delay_metrics(sc.delay, actuation, predictor),
    }
    if trace is not None:
        trace.t_waypoints = dict(seq.reached)
        trace.t_payload = t_payload
        trace.payload_link = payload.link if payload is not None else None
    return metrics, trace


def scenario_from_args(args: argparse.Namespace) -> ArmScenario:
    """The robot, task and parameters from ``--robot`` or ``--urdf``/``--waypoints``/``--params``,
    and the mismatch flags (ValueError with the reason)."""
    if args.robot:
        if args.urdf or args.waypoints:
            raise ValueError("give --robot, or --urdf with --waypoints, not both")
        urdf = preset_urdf(args.robot)
        waypoints = CONFIG / f"{args.robot}_waypoints.yaml"
        params: Optional[Path] = Path(args.params) if args.params else CONFIG / f"{args.robot}.yaml"
    else:
        if not (args.urdf and args.waypoints):
            raise ValueError("give --robot NAME, or both --urdf FILE and --waypoints FILE")
        urdf = Path(args.urdf).read_text(encoding="utf-8")
        waypoints = Path(args.waypoints)
        params = Path(args.params) if args.params else CONFIG / "arm_defaults.yaml"
    task = load_joint_waypoints(waypoints)
    if args.payload_kg is not None:
        if task.payload is None or not (math.isfinite(args.payload_kg) and args.payload_kg >= 0.0):
            raise ValueError(f"--payload-kg needs a waypoint file with a payload and a mass >= 0 kg, got "
                             f"{args.payload_kg!r} for {task.source}")
        task = dataclasses.replace(task, payload=dataclasses.replace(
            task.payload, force_n=(0.0, 0.0, -args.payload_kg * GRAVITY_M_S2), mass_kg=args.payload_kg))
    controller = ros_parameters(params, CONTROLLER_NODE) if params else {}
    sim = ros_parameters(params, SIM_NODE) if params else {}
    if args.mass_scale is not None:
        sim["mismatch.mass_scale"] = args.mass_scale
    if args.joint_friction_nm is not None:
        sim["mismatch.friction_loss"] = [args.joint_friction_nm]
    if args.joint_damping is not None:
        sim["mismatch.damping"] = [args.joint_damping]
    if args.rate_hz is not None:
        controller["rate_hz"] = args.rate_hz
    if args.timestep_s is not None:
        sim["timestep"] = args.timestep_s
    bound_cut = None
    if args.bound_cut:
        try:
            values = [float(x) for x in args.bound_cut.split(",")]
        except ValueError:
            values = []
        if len(values) not in (2, 3):
            raise ValueError(f"--bound-cut must be T,BOUND[,RATE] (s, rad/s, rad/s^2), got {args.bound_cut!r}")
        t_cut, b_cut, r_cut = values[0], values[1], values[2] if len(values) == 3 else 0.0
        if not (all(math.isfinite(x) for x in values) and t_cut >= 0.0 and b_cut > 0.0 and r_cut >= 0.0):
            raise ValueError(f"--bound-cut needs T >= 0 s, BOUND > 0 rad/s, RATE >= 0 rad/s^2, got {args.bound_cut!r}")
        bound_cut = (t_cut, b_cut, r_cut)
    if (args.no_separation_monitor or args.separation_plot) and not args.people:
        raise ValueError("--no-separation-monitor and --separation-plot need --people FILE")
    people = load_people(args.people) if args.people else None
    return ArmScenario(urdf=urdf, task=task, controller=controller, sim=sim, duration_s=args.duration_s,
                       bound_cut=bound_cut, people=people, separation_monitor=not args.no_separation_monitor,
                       separation_series=bool(args.separation_plot),
                       record=bool(args.plot), announce_payload=not args.unannounced_payload,
                       delay=delay_from_args(args))


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m sim_node.offline_arm``."""
    ap = argparse.ArgumentParser(prog="python -m sim_node.offline_arm",
                                 description="Offline closed loop of any arm from its URDF (Pinocchio model, "
                                             "MuJoCo plant, no ROS).")
    ap.add_argument("--robot", choices=sorted(PRESET_URDFS), help="a preset: its URDF, config/<robot>.yaml "
                    "and config/<robot>_waypoints.yaml")
    ap.add_argument("--urdf", metavar="FILE", help="your robot's URDF")
    ap.add_argument("--waypoints", metavar="FILE", help="joint-space waypoints (YAML, docs/your_robot.md)")
    ap.add_argument("--params", metavar="FILE", help="ROS parameter file for the controller and mujoco_sim "
                    "(default: the preset's, or config/arm_defaults.yaml)")
    ap.add_argument("--mass-scale", type=float, help="true plant: every link's mass and inertia times S")
    ap.add_argument("--joint-friction-nm", type=float, help="true plant: dry friction per joint (N m)")
    ap.add_argument("--joint-damping", type=float, help="true plant: viscous friction per joint (N m s/rad)")
    ap.add_argument("--payload-kg", type=float, help="the waypoint file's payload mass instead (kg)")
    ap.add_argument("--unannounced-payload", action="store_true", help="the plant carries the payload, the "
                    "manager does not announce it to the model")
    ap.add_argument("--rate-hz", type=float, help="controller rate (Hz), default the file's (1000)")
    ap.add_argument("--timestep-s", type=float, help="the MuJoCo step instead of the file's (s, dividing the "
                    "control period; the grid a delayed command takes effect on)")
    ap.add_argument("--duration-s", type=float, default=60.0, help="cap on simulated time (s)")
    ap.add_argument("--bound-cut", metavar="T,BOUND[,RATE]", help="from T s on, every joint's bound falls to "
                    "BOUND rad/s at RATE rad/s^2 (default: at once), sent with its rate as velocity_bounds_override "
                    "carries it")
    add_delay_arguments(ap)
    ap.add_argument("--people", metavar="FILE", help="people around the arm (YAML, docs/separation.md): the "
                    "separation monitor bounds the joints")
    ap.add_argument("--separation-plot", metavar="FILE", help="with --people: write the separation figure "
                    "(S and S_p, the approach speed and the allowed speed; PNG, SVG, PDF)")
    ap.add_argument("--no-separation-monitor", action="store_true", help="with --people: the people move, "
                    "nothing bounds the arm by them (the separation figures are still reported)")
    ap.add_argument("--json", action="store_true", help="print the metrics as one JSON line (last line)")
    ap.add_argument("--plot", metavar="FILE", help="write the joint velocities and their funnels (PNG, SVG, PDF)")
    return ap


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point; exit status 0 only if every waypoint was reached with no bound violation."""
    args = build_parser().parse_args(argv)
    try:
        sc = scenario_from_args(args)
        metrics, trace = run_arm(sc)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if trace is not None:
        from constrained_smc_ros.analysis import plotting

        model_limits = plotting.velocity_limits_from_urdf(sc.urdf)
        plotting.plot_joints(trace, args.plot, velocity_limits=model_limits)
    series = metrics.pop("separation_series", None)
    if series is not None:
        from constrained_smc_ros.analysis import plotting

        title = f"{Path(sc.task.source).name}: people {metrics['separation']['people']}"
        plotting.save_figure(plotting.make_separation(series, title), args.separation_plot)
    ratio = metrics["max_velocity_ratio"]
    sep = metrics["separation"]
    people = "" if sep is None else (
        f"; people {sep['people']}: least S - S_p {sep['min_margin_m']} m, moving inside S_p(0) "
        f"{sep['moving_inside_s']} s, slowed {sep['time_slowed_s']} s" + ("" if sep["monitor"] else " (no monitor)"))
    return finish(metrics, f"max |qdot_j|/min(l_j, limit_j) = {', '.join(f'{r:.3f}' for r in ratio)}; "
                           f"peak torque {metrics['peak_torque_nm']} N m{people}", args.json)


if __name__ == "__main__":
    sys.exit(main())
