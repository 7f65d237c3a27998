"""The figures of a run with people (docs/separation.md), accumulated step by step.

``observe`` takes the control points, their Jacobians, the joint velocities and the people of a
step: the least separation, the least margin ``S - S_p(v_r)`` with ``v_r`` the point's approach
speed, and the time during which a point closer than the stopped arm's protective distance
``S_p(0)`` moved toward that person faster than :data:`MOVING_TOL_M_S`.  The offline loop gives
it where the people truly are; the separation monitor node where its tracker saw them.

No ROS and no I/O; units m, s.
"""

from __future__ import annotations

import math
from typing import Dict, Optional, Sequence, Tuple

from constrained_smc_ros.core.separation import Person, SeparationParams, capsule_distance, protective_distance

#: a control point moving toward a person slower than this (m/s) counts as not moving
MOVING_TOL_M_S = 0.01


class SeparationFigures:
    """Least separation and margin, time moving inside S_p(0), time slowed and stopped (m, s)."""

    def __init__(self, params: SeparationParams) -> None:
        self.params = params
        self.s_p0 = protective_distance(0.0, params)
        self.min_distance = math.inf
        self.min_margin = math.inf
        self.moving_inside_s = 0.0
        self.time_slowed_s = 0.0
        self.time_stopped_s = 0.0
        self.time_joint_stopped_s = 0.0
        self.control_points = 0

    def observe(self, points: Sequence[Sequence[float]], jacobians: Sequence[Sequence[Sequence[float]]],
                qd: Sequence[float], people: Sequence[Person], period_s: float) -> Tuple[float, float, float]:
        """One step; returns ``(S, S_p, v_r)`` of this step's least margin (inf, nan, nan without people)."""
        p = self.params
        self.control_points = len(points)
        inside_moving = False
        nearest = (math.inf, math.nan, math.nan)
        least = math.inf
        for person in people:
            for point, jac in zip(points, jacobians):
                dist, u = capsule_distance(point, p.link_radius_m, person)
                approach = sum((u[0] * jac[0][j] + u[1] * jac[1][j] + u[2] * jac[2][j]) * v for j, v in enumerate(qd))
                s_p = protective_distance(max(approach, 0.0), p)
                if dist - s_p < least:
                    least, nearest = dist - s_p, (dist, s_p, approach)
                if dist < self.min_distance:
                    self.min_distance = dist
                if dist < self.s_p0 and approach > MOVING_TOL_M_S:
                    inside_moving = True
        if least < self.min_margin:
            self.min_margin = least
        if inside_moving:
            self.moving_inside_s += period_s
        return nearest

    def note_bounds(self, bounds: Sequence[float], stopped: bool, slowed: bool, period_s: float) -> None:
        """The monitor's bounds of the step: every joint stopped, some joint stopped (a bound 0),
        and whether they set a joint's bound (``slowed``)."""
        if stopped:
            self.time_stopped_s += period_s
        if bounds and min(bounds) <= 0.0:
            self.time_joint_stopped_s += period_s
        if slowed:
            self.time_slowed_s += period_s

    def metrics(self, names: Sequence[str], monitor: bool) -> Dict[str, object]:
        """The ``separation`` object of a run (docs/separation.md)."""
        def r(x: float) -> Optional[float]:
            return round(x, 6) if math.isfinite(x) else None

        return {"monitor": monitor, "people": list(names), "protective_distance_stopped_m": r(self.s_p0),
                "min_distance_m": r(self.min_distance), "min_margin_m": r(self.min_margin),
                "moving_inside_s": round(self.moving_inside_s, 4), "time_slowed_s": round(self.time_slowed_s, 4),
                "time_stopped_s": round(self.time_stopped_s, 4),
                "time_joint_stopped_s": round(self.time_joint_stopped_s, 4), "control_points": self.control_points}


def slowed_by(bounds: Sequence[float], ceiling: Sequence[float]) -> bool:
    """Whether ``bounds`` are below ``ceiling`` on some joint side."""
    return any(b < c for b, c in zip(bounds, ceiling))
