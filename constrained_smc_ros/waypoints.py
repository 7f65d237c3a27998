"""Waypoint sequencing and the funnel velocity bound of Section IV (eq. 61).

Waypoints are given in Cartesian coordinates (Table I) and converted to joint set-points by
inverse kinematics.  The robot moves to the next waypoint once the end effector is closer than
``switch_distance_m`` (5 mm in the paper) to the current one.  The payload (an 80 kg mass,
``F_y = 80 kg * 9.81 m/s^2``) is picked up at WP-B.

No ROS and no I/O in this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

from .two_link import TwoLinkParams, forward_kinematics, inverse_kinematics

DEG = math.pi / 180.0  # rad per degree; the paper's 2 pi / 360

#: Table I: name, x (m), y (m).
PAPER_WAYPOINTS: Tuple[Tuple[str, float, float], ...] = (
    ("A", 0.9, 0.1),
    ("B", -0.7, 0.5),
    ("C", 0.1, 0.4),
)
PAPER_FUNNEL_A_C = 26.26  # deg/s per rad^2, eq. (61)
PAPER_FUNNEL_B_C = 10.0  # deg/s, eq. (61)
PAPER_MARGIN_RAD_S = 4.0 * DEG  # eq. (66): eta = l - 4 deg/s
PAPER_PAYLOAD_FORCE_N = 80.0 * 9.81  # F_y at WP-B
PAPER_SWITCH_DISTANCE_M = 0.005


def funnel_bound(target_rad: float, q_rad: float, a_c: float = PAPER_FUNNEL_A_C, b_c: float = PAPER_FUNNEL_B_C) -> float:
    """Velocity bound of eq. (61), rad/s: ``(a_c (WP_q - q)^2 + b_c) * 2 pi / 360``."""
    e = target_rad - q_rad
    return (a_c * e * e + b_c) * DEG


def funnel_bound_rate(
    target_rad: float, q_rad: float, q_dot_rad_s: float, a_c: float = PAPER_FUNNEL_A_C
) -> float:
    """Analytic time derivative of eq. (61) along the motion, rad/s^2: ``-2 a_c (WP_q - q) q_dot * 2 pi/360``."""
    return -2.0 * a_c * (target_rad - q_rad) * q_dot_rad_s * DEG


@dataclass(frozen=True)
class Waypoint:
    """A named Cartesian waypoint and its joint-space set-point (rad)."""

    name: str
    x: float
    y: float
    q: Tuple[float, ...]


def make_waypoints(
    spec: Sequence[Tuple[str, float, float]], model: TwoLinkParams, elbow_negative: bool = True
) -> List[Waypoint]:
    """Convert Cartesian waypoints to joint set-points by inverse kinematics (branch ``q2 < 0``)."""
    if len(spec) < 2:
        raise ValueError(f"need at least two waypoints (a start and a goal), got {len(spec)}")
    names = [s[0] for s in spec]
    if len(set(names)) != len(names):
        raise ValueError(f"waypoint names must be unique, got {names}")
    out = []
    for name, x, y in spec:
        try:
            q = inverse_kinematics(float(x), float(y), model, elbow_negative)
        except ValueError as exc:
            raise ValueError(f"waypoint {name}: {exc}") from None
        out.append(Waypoint(str(name), float(x), float(y), q))
    return out


class WaypointSequencer:
    """Tracks which waypoint is active and when each is reached.

    The first waypoint is the start (the robot is there at t = 0); the goals are the others, in
    order.  :meth:`update` is called with the measured joint angles and returns the name of a
    waypoint reached at that instant, or ``None``.
    """

    def __init__(
        self,
        waypoints: Sequence[Waypoint],
        model: TwoLinkParams,
        switch_distance_m: float = PAPER_SWITCH_DISTANCE_M,
        payload_at: Optional[str] = "B",
    ) -> None:
        if not (math.isfinite(switch_distance_m) and switch_distance_m > 0.0):
            raise ValueError(f"switch_distance_m must be > 0, got {switch_distance_m!r}")
        names = [w.name for w in waypoints]
        if payload_at is not None and payload_at not in names[1:]:
            raise ValueError(f"payload_at={payload_at!r} is not one of the goal waypoints {names[1:]}")
        self.waypoints = list(waypoints)
        self.model = model
        self.switch_distance_m = switch_distance_m
        self.payload_at = payload_at
        self.index = 1  # index of the active goal
        self.reached: List[Tuple[str, float]] = []

    @property
    def done(self) -> bool:
        """True once the last waypoint has been reached."""
        return self.index >= len(self.waypoints)

    @property
    def target(self) -> Waypoint:
        """The active goal (the last one once done)."""
        return self.waypoints[min(self.index, len(self.waypoints) - 1)]

    def distance_m(self, q: Sequence[float]) -> float:
        """Euclidean distance of the end effector to the active goal, m."""
        x, y = forward_kinematics(q[0], q[1], self.model)
        t = self.target
        return math.hypot(x - t.x, y - t.y)

    def update(self, t_s: float, q: Sequence[float]) -> Optional[str]:
        """Advance when the end effector is within the switch distance; return the reached name."""
        if self.done:
            return None
        if self.distance_m(q) < self.switch_distance_m:
            name = self.waypoints[self.index].name
            self.reached.append((name, t_s))
            self.index += 1
            return name
        return None

    def funnel(self, q: Sequence[float], q_dot: Sequence[float], a_c: float = PAPER_FUNNEL_A_C,
               b_c: float = PAPER_FUNNEL_B_C) -> Tuple[List[float], List[float]]:
        """Funnel bounds (eq. 61) toward the active goal and their time derivatives, per joint."""
        target = self.target.q
        bounds = [funnel_bound(target[j], q[j], a_c, b_c) for j in range(len(target))]
        rates = [funnel_bound_rate(target[j], q[j], q_dot[j], a_c) for j in range(len(target))]
        return bounds, rates
