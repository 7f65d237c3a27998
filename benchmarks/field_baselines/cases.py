"""The robots and the cases of the comparison, and the rig (plant, nominal model, task) of one run.

Robots: ``paper`` (the two-link robot of Section IV: friction of Table II, 80 kg at B, the funnel of
eq. 61, :mod:`sim_node.loops.paper`'s defaults) and the URDF arms (``panda``, ``ur5`` presets or
``--urdf``/``--waypoints``: MuJoCo plant with the preset's mismatch, Pinocchio nominal model, built
by :func:`sim_node.loops.arm.build_plant` and :func:`build_controller`).  A rig is built fresh for
every run (the plants and the payload announcement carry state).

The paper gives no effort limits; :data:`PAPER_EFFORT_LIMITS_NM` is set above the peaks of this
controller with the paper's gains (10.7 and 6.0 kN m) so that no method is starved by it; the
baselines clamp to it, TOPP-RA and Ruckig's acceleration rule use it.

Cases (:func:`standard_cases`):

* ``base``: the robot's scenario as it ships (for the arms: the preset's mismatch, payload announced);
* ``cut30``: at ``cut_at_s`` ("while cruising") a monitor sends, in one message, every bound as
  ``max(0.3 |qdot_j|, 0.3 b)`` (``b`` the funnel floor, so no bound is 0), held 1 s, then cleared;
  the bound in force is the smaller of it and the funnel.  No method can slow down in zero time, so
  every method is over this bound right after the cut: ``time_over_s`` measures the recovery;
* ``asymmetric``: the lower bound (negative direction) is half the funnel but not below the funnel's
  floor ``b``, the upper the funnel (a bound below ``b`` leaves ``l - margin`` under this controller's
  ``eta_min`` on the paper's robot, outside the assumptions of eqs. 10-12);
* ``unannounced``: the plant carries the payload, the model is not told (arms only: the paper's
  nominal model never knows its payload, so its ``base`` already is this case);
* ``delay2ms``: every torque reaches the plant 2 ms late; this controller predicts over the delay
  (:class:`sim_node.loops.delay.DelaySettings`), the baselines run as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, List, Optional, Sequence, Tuple

from constrained_smc_ros.core.bounds import BoundArbiter
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.paper import DEG, GRAVITY_M_S2
from constrained_smc_ros.core.sequencers import JointSpaceSequencer, WaypointSequencer, make_waypoints
from constrained_smc_ros.models.base import RobotModel
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams

PAPER_EFFORT_LIMITS_NM = (12000.0, 7000.0)
CUT_FRACTION = 0.3
CUT_HOLD_S = 1.0
#: when the cut comes (s): cruising toward the first waypoint on every robot
CUT_AT_S = {"paper": 2.5, "arm": 1.5}
LOWER_FRACTION = 0.5
DELAY_MS = 2.0


@dataclass(frozen=True)
class Case:
    """What a case changes against the robot's scenario."""

    name: str
    bound_cut: Optional[float] = None  # the cut bound's fraction of the current speed
    cut_at_s: Optional[float] = None  # None: CUT_AT_S of the robot
    cut_hold_s: float = CUT_HOLD_S
    lower_fraction: float = 1.0  # lower bound / upper bound (funnel)
    unannounced: bool = False
    delay_ms: float = 0.0


def standard_cases(robot: str) -> List[Case]:
    """The cases of the module docstring for ``robot`` (``paper`` has no ``unannounced``)."""
    cases = [Case("base"), Case("cut30", bound_cut=CUT_FRACTION), Case("asymmetric", lower_fraction=LOWER_FRACTION)]
    if robot != "paper":
        cases.append(Case("unannounced", unannounced=True))
    cases.append(Case("delay2ms", delay_ms=DELAY_MS))
    return cases


@dataclass
class Rig:
    """One run's plant, nominal model, task and bound arbiter, behind one interface.

    ``state()`` gives ``(q, qdot)``; ``advance(tau, n)`` runs ``n`` plant steps with ``tau``
    (``None``: braked) and returns the state after each step; ``reach(name)`` applies the payload
    picked up at waypoint ``name``.
    """

    robot: str
    n: int
    period_s: float
    plant_step_s: float
    n_sub: int
    duration_s: float
    model: RobotModel
    effort_limits: Tuple[float, ...]
    monitor_limits: Tuple[float, ...]  # rad/s: the URDF's velocity limits (inf for the paper)
    ceiling: Tuple[float, ...]  # the arbiter's ceiling, rad/s
    funnel_a: float  # deg/s per rad^2
    funnel_b: float  # deg/s
    seq: object
    arbiter: BoundArbiter
    smc: ConstrainedController
    waypoints_q: List[Tuple[float, ...]]
    state: Callable[[], Tuple[Sequence[float], Sequence[float]]]
    advance: Callable[[Optional[Sequence[float]], int], List[Tuple[Sequence[float], Sequence[float]]]]
    set_brake: Callable[[bool], None]
    reach: Callable[[str, bool], None]
    payload_after: Optional[int] = None  # index of the waypoint where the payload is picked up
    payload_announced: Callable[[bool], None] = field(default=lambda on: None)


def paper_rig(duration_s: float = 30.0, cfg: "object | None" = None) -> Rig:
    """The two-link scenario of :func:`sim_node.loops.paper.run_scenario`: its defaults, or ``cfg``
    (a ``ScenarioConfig``, e.g. another parameter set; its ``duration_s`` is replaced)."""
    from sim_node.loops.paper import ScenarioConfig
    from sim_node.plants.two_link import FrictionParams, TwoLinkPlant

    cfg = replace(cfg, duration_s=duration_s) if cfg is not None else ScenarioConfig(duration_s=duration_s)
    n_sub = cfg.validate()
    params = TwoLinkParams()
    waypoints = make_waypoints(cfg.waypoints, params)
    seq = WaypointSequencer(waypoints, params, cfg.switch_distance_m, cfg.payload_at)
    plant = TwoLinkPlant(waypoints[0].q, params, FrictionParams().scaled(cfg.friction_scale))
    plant.brake_engaged = False
    model = TwoLinkModel(params)
    smc = ConstrainedController(cfg.smc, model, cfg.margin_rad_s)
    arbiter = BoundArbiter(2, [100.0, 100.0], cfg.smc.eta_dot_max, {"velocity_bounds": 0.0, "monitor": 0.0},
                           fallback=1.0)
    h = cfg.plant_step_s
    force = cfg.payload_kg * GRAVITY_M_S2

    def advance(tau, n):
        states: List[Tuple[float, float, float, float]] = []
        if tau is None:
            plant.advance(0.0, 0.0, h, n, states)
        else:
            plant.advance(tau[0], tau[1], h, n, states)
        return [((s[0], s[1]), (s[2], s[3])) for s in states]

    def reach(name: str, announce: bool) -> None:
        if name == cfg.payload_at and cfg.payload_kg > 0.0:
            plant.payload_force_n = force  # eq. (71), F_y at WP-B; the nominal model never knows it

    def set_brake(on: bool) -> None:
        plant.brake_engaged = on

    names = [w.name for w in waypoints]
    return Rig("paper", 2, 1.0 / cfg.rate_hz, h, n_sub, cfg.duration_s, model, PAPER_EFFORT_LIMITS_NM,
               (math.inf, math.inf), (100.0, 100.0), cfg.funnel_a_c, cfg.funnel_b_c, seq, arbiter, smc,
               [tuple(w.q) for w in waypoints], lambda: ((plant.q1, plant.q2), (plant.qd1, plant.qd2)),
               advance, set_brake, reach, names.index(cfg.payload_at) if cfg.payload_at else None)


def arm_argv(robot: Optional[str], urdf: Optional[str] = None, waypoints: Optional[str] = None,
             mass_scale: Optional[float] = None, joint_friction_nm: Optional[float] = None,
             joint_damping: Optional[float] = None, payload_kg: Optional[float] = None) -> List[str]:
    """The ``sim_node.offline_arm`` command line of an arm scenario."""
    argv = ["--robot", robot] if robot else ["--urdf", str(urdf), "--waypoints", str(waypoints)]
    for flag, v in (("--mass-scale", mass_scale), ("--joint-friction-nm", joint_friction_nm),
                    ("--joint-damping", joint_damping), ("--payload-kg", payload_kg)):
        if v is not None:
            argv += [flag, repr(float(v))]
    return argv


def arm_rig(argv: Sequence[str], duration_s: float = 30.0, name: str = "arm",
            declare_payload: bool = False) -> Rig:
    """An arm scenario of :mod:`sim_node.loops.arm` from its command line (the plant, model and
    gains exactly as :func:`run_arm` builds them).  ``declare_payload``: the controller's parameter
    ``uncertainty.payload_kg`` is the task's payload mass (the gains then cover it unannounced)."""
    from sim_node.loops import arm

    sc = arm.scenario_from_args(arm.build_parser().parse_args(list(argv) + ["--duration-s", repr(duration_s)]))
    sc = replace(sc, record=False)
    if declare_payload and sc.task.payload is not None:
        sc.controller["uncertainty.payload_kg"] = sc.task.payload.mass_kg
        sc.controller.setdefault("uncertainty.payload_link", sc.task.payload.link)
    plant = arm.build_plant(sc)
    locked = {name: q for name, q in zip(plant.joint_names, plant.positions()) if name not in sc.task.joints}
    model, smc, ceiling, _ = arm.build_controller(sc, locked)
    n = model.nv
    period = 1.0 / float(sc.controller.get("rate_hz", 1000.0))
    h = plant.timestep
    n_sub = int(round(period / h))
    seq = JointSpaceSequencer(sc.task)
    arbiter = BoundArbiter(n, ceiling, min(p.eta_dot_max for p in smc.params),
                           {"velocity_bounds": 0.0, "monitor": 0.0}, fallback=0.2)
    payload = sc.task.payload
    step = plant.advance_steps
    zeros = [0.0] * n

    def advance(tau, k):
        out = []
        for _ in range(k):
            step(tau if tau is not None else zeros, h, 1)
            out.append(plant.command_state())
        return out

    def reach(name: str, announce: bool) -> None:
        if payload is not None and name == payload.at:
            plant.set_payload(payload.force_n)  # picked up at arrival, world frame
            if announce:
                model.set_payload(payload.link, payload.force_n)  # the manager announces it

    def set_brake(on: bool) -> None:
        plant.brake_engaged = on

    def announced(on: bool) -> None:
        if payload is not None:
            model.set_payload(payload.link, payload.force_n if on else (0.0, 0.0, 0.0))

    names = [w.name for w in seq.waypoints]
    return Rig(name, n, period, h, n_sub, sc.duration_s, model, tuple(model.effort_limits),
               tuple(model.velocity_limits), tuple(ceiling), sc.task.funnel_a, sc.task.funnel_b, seq, arbiter,
               smc, [tuple(w.q) for w in seq.waypoints], plant.command_state, advance, set_brake, reach,
               names.index(payload.at) if payload is not None else None, announced)


def funnel_floor_rad_s(rig: Rig) -> float:
    """``b`` of eq. (61) in rad/s: the smallest bound the funnel gives."""
    return rig.funnel_b * DEG
