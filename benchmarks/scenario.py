"""The Section IV scenario as the report runs it, and the funnel's time limit ``T_min`` (eq. 61).

:func:`paper_config` is the paper's parameter set with the project's boundary layers;
:func:`funnel_t_min` is the time (s) the A -> B -> C motion would take if every joint moved exactly
at its bound ``l_j`` (rad/s) of eq. (61).  Used by section 5 (``section_time_to_finish``) and by
``benchmarks/tune.py`` (its figure of merit ``T / T_min``); imports no other benchmark module.
"""

from __future__ import annotations

import math
from typing import Any, Dict

from constrained_smc_ros.core.paper import DEG
from constrained_smc_ros.core.sequencers import make_waypoints
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, forward_kinematics
from sim_node.loops.paper import ScenarioConfig


def paper_config(**overrides: Any) -> ScenarioConfig:
    """Section IV with the paper's parameters and the project's boundary layers (``DEFAULT_EPS``)."""
    return ScenarioConfig(smc=SmcParams(**DEFAULT_EPS), **overrides)


def _segment_joint_time(d0: float, a_c: float, b_c: float) -> float:
    """``int_0^d0 dDelta / l(Delta)`` with ``l = (a_c Delta^2 + b_c) * 2 pi / 360`` (eq. 61), closed form."""
    return math.atan(d0 * math.sqrt(a_c / b_c)) / (DEG * math.sqrt(a_c * b_c))


def _delta_at(d0: float, t: float, a_c: float, b_c: float) -> float:
    """Distance left after ``t`` s of riding the bound: solves ``dDelta/dt = -l(Delta)`` (eq. 61)."""
    th = math.atan(d0 * math.sqrt(a_c / b_c)) - DEG * math.sqrt(a_c * b_c) * t
    return math.sqrt(b_c / a_c) * math.tan(th) if th > 0.0 else 0.0


def funnel_t_min(cfg: ScenarioConfig) -> Dict[str, Any]:
    """``T_min`` of the funnel: every joint moves exactly at its bound ``l_j`` of eq. (61).

    Per segment (start waypoint -> goal), joint ``j`` needs ``int dDelta / l(Delta)`` from its
    start distance ``Delta_0`` (rad) to 0; the segment takes the max over the joints.  Two end
    points: to 0 (the waypoint itself), and to the first instant at which the end effector of that
    bound-riding motion is within the switch distance (5 mm) of the goal, which is when the
    manager switches.  Acceleration is unbounded in this limit (the velocity jumps to ``l``).
    """
    model = TwoLinkParams()
    wps = make_waypoints(cfg.waypoints, model)
    a_c, b_c = cfg.funnel_a_c, cfg.funnel_b_c
    segs = []
    for i in range(1, len(wps)):
        s, g = wps[i - 1].q, wps[i].q
        d0 = [abs(g[j] - s[j]) for j in range(2)]
        sgn = [math.copysign(1.0, g[j] - s[j]) for j in range(2)]
        tj = [_segment_joint_time(d, a_c, b_c) for d in d0]
        t_zero = max(tj)

        def dist(t: float) -> float:
            q = [g[j] - sgn[j] * _delta_at(d0[j], t, a_c, b_c) for j in range(2)]
            x, y = forward_kinematics(q[0], q[1], model)
            return math.hypot(x - wps[i].x, y - wps[i].y) - cfg.switch_distance_m

        # first sign change of dist on a 1 ms grid, then bisection
        dt = 1e-3
        t_hi = 0.0
        while dist(t_hi) >= 0.0 and t_hi < t_zero:
            t_hi += dt
        t_hi = min(t_hi, t_zero)
        t_lo = max(0.0, t_hi - dt)
        for _ in range(60):
            mid = 0.5 * (t_lo + t_hi)
            if dist(mid) >= 0.0:
                t_lo = mid
            else:
                t_hi = mid
        segs.append({"segment": f"{wps[i - 1].name}->{wps[i].name}", "delta0_rad": d0, "t_joint_s": tj,
                     "t_min_zero_s": t_zero, "t_min_switch_s": t_hi})
    return {"segments": segs, "t_min_zero_s": sum(x["t_min_zero_s"] for x in segs),
            "t_min_switch_s": sum(x["t_min_switch_s"] for x in segs)}


def panda_model(armature: float = 0.1):
    """The Panda's 7 arm joints as a :class:`~constrained_smc_ros.models.urdf.UrdfModel` (fingers
    locked), armature in kg m^2 per joint."""
    from constrained_smc_ros.models.presets import PRESET_JOINTS, preset_urdf
    from constrained_smc_ros.models.urdf import UrdfModel

    return UrdfModel(preset_urdf("panda"), PRESET_JOINTS["panda"], armature=armature)
