"""The separation monitor in an offline loop, and the run's separation figures.

Each control step: the control points and their Jacobians from the nominal model at the measured
state; the monitor's bound (:func:`~constrained_smc_ros.core.separation.separation_bounds`) from the
newest tracker sample that has arrived (:meth:`~constrained_smc_ros.formats.people_file.PeopleTrack.sample`);
and, from where the people truly are, the figures of docs/separation.md: the least separation,
the least margin ``S - S_p(v_r)`` with ``v_r`` the point's measured approach speed, and the time
during which a point moved toward a person faster than :data:`MOVING_TOL_M_S` while closer than
the stopped arm's protective distance ``S_p(0)``.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence

from constrained_smc_ros.core.separation import (
    SeparationParams,
    allowed_speed,
    capsule_distance,
    protective_distance,
    separation_bounds,
)
from constrained_smc_ros.formats.people_file import PeopleTrack

#: a control point moving toward a person slower than this (m/s) counts as not moving
MOVING_TOL_M_S = 0.01


class SeparationLoop:
    """The monitor (``monitor``: bound the joints) and the figures for one run."""

    def __init__(self, track: PeopleTrack, params: SeparationParams, model, ceiling: Sequence[float],
                 floor: Sequence[float], monitor: bool, extra_links: Sequence[str] = ()) -> None:
        self.track, self.params, self.model, self.monitor = track, params, model, monitor
        self.floor = list(floor)
        self.frames = model.control_frames(extra_links)
        self.ceiling = list(ceiling) + list(ceiling)
        self.bound: Optional[List[float]] = None  # the bound of the newest step (2N, rad/s)
        self.s_p0 = protective_distance(0.0, params)
        self.min_distance = math.inf
        self.min_margin = math.inf
        self.moving_inside_s = 0.0
        self.time_slowed_s = 0.0
        self.time_stopped_s = 0.0
        self.time_joint_stopped_s = 0.0
        self.control_points = 0
        #: per control step, with ``record``: t (s), the least separation S (m), S_p at that point's
        #: approach speed (m), that approach speed and the allowed speed at S (m/s)
        self.series: Optional[Dict[str, List[float]]] = None

    def step(self, t_s: float, q: Sequence[float], qd: Sequence[float], period_s: float) -> Optional[List[float]]:
        """One control step at motion time ``t_s`` (s); the monitor's 2N bound, or None without it."""
        points, jacs = self.model.frame_points(q, self.frames)
        self.control_points = len(points)
        p = self.params
        inside_moving = False
        nearest = (math.inf, math.nan, math.nan)  # S, S_p, v_r of the least margin this step
        for person in self.track.at(t_s):
            for point, jac in zip(points, jacs):
                dist, u = capsule_distance(point, p.link_radius_m, person)
                approach = sum((u[0] * jac[0][j] + u[1] * jac[1][j] + u[2] * jac[2][j]) * v for j, v in enumerate(qd))
                s_p = protective_distance(max(approach, 0.0), p)
                margin = dist - s_p
                self.min_distance = min(self.min_distance, dist)
                self.min_margin = min(self.min_margin, margin)
                if margin < nearest[0] - nearest[1] or not math.isfinite(nearest[0]):
                    nearest = (dist, s_p, approach)
                if dist < self.s_p0 and approach > MOVING_TOL_M_S:
                    inside_moving = True
        if self.series is not None:
            d, s_p, v_r = nearest
            for key, value in zip(("t_s", "separation_m", "protective_m", "approach_m_s", "allowed_m_s"),
                                  (t_s, d, s_p, v_r, allowed_speed(d, p) if math.isfinite(d) else math.nan)):
                self.series[key].append(value)
        if inside_moving:
            self.moving_inside_s += period_s
        if not self.monitor:
            self.bound = None
            return None
        t_k, tracked = self.track.sample(t_s)
        fresh = t_s - t_k <= p.stale_timeout_s
        res = separation_bounds(points, jacs, tracked if fresh else None, self.ceiling, self.floor, p)
        if res.stopped:
            self.time_stopped_s += period_s
        if min(res.bounds) <= 0.0:
            self.time_joint_stopped_s += period_s
        self.bound = res.bounds
        return res.bounds

    def record(self) -> None:
        """Keep the per-step series (:attr:`series`) from now on."""
        self.series = {k: [] for k in ("t_s", "separation_m", "protective_m", "approach_m_s", "allowed_m_s")}

    def note_limiting(self, limiting: Sequence[str], period_s: float) -> None:
        """The arbiter's ``limiting`` of this step: time the separation set a bound."""
        if any(w.startswith("separation") for w in limiting):
            self.time_slowed_s += period_s

    def metrics(self) -> Dict[str, object]:
        """The ``separation`` object of the run's metrics (m, s)."""
        def r(x: float) -> Optional[float]:
            return round(x, 6) if math.isfinite(x) else None

        return {"monitor": self.monitor, "people": [q.name for q in self.track.people],
                "protective_distance_stopped_m": r(self.s_p0), "min_distance_m": r(self.min_distance),
                "min_margin_m": r(self.min_margin), "moving_inside_s": round(self.moving_inside_s, 4),
                "time_slowed_s": round(self.time_slowed_s, 4), "time_stopped_s": round(self.time_stopped_s, 4),
                "time_joint_stopped_s": round(self.time_joint_stopped_s, 4),
                "control_points": self.control_points}
