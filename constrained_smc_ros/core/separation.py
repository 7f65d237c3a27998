"""Speed and separation monitoring (ISO/TS 15066): per-joint velocity bounds from the distance of
the arm's control points to each person (docs/separation.md).

The protective separation distance for a control point approaching a person at ``v_r`` (m/s) is

    S_p(v_r) = v_h (T_r + T_s) + v_r T_r + v_r^2 / (2 a) + C + Z,    T_s = v_r / a

(ISO/TS 15066, 5.5.4: the person's approach during the reaction and stopping time, the robot's
travel during the reaction time, its stopping distance, the intrusion distance C and the position
uncertainties Z = Z_d + Z_r), with ``v_h`` the person's speed, ``T_r`` the time from the person's
position to the bound acting and ``a`` the deceleration of the control point.  The allowed speed
toward the person at separation ``S`` is the largest ``v_r`` with ``S_p(v_r) <= S``:

    D = S - C - Z - v_h T_r,   b = T_r + v_h / a,   v_allowed = a (sqrt(b^2 + 2 D / a) - b)  (0 if D <= 0)

Along ``S_p(v) = S`` with both approaching, ``dv/dt = -a (v_h + v) / (a T_r + v_h + v)``, whose
magnitude is below ``a``: a control point that follows its allowed speed decelerates at less than
``a``.

Per joint: with ``n`` the unit vector from a control point toward a person and ``J`` the point's
translational Jacobian, its approach speed is ``sum_j c_j qdot_j``, ``c = n^T J``.  Each joint
side that approaches (``c_j > 0`` on the upper side, ``c_j < 0`` on the lower) gets
``s * ceiling_j`` with ``s = min(1, v_allowed / sum_j |c_j| ceiling_j)`` (the ceiling of the side
that approaches), so that with every joint inside its bounds no control point approaches any
person faster than allowed; a side whose motion carries the point away keeps its ceiling.  A side
whose share falls below the law's smallest bound ``l_f`` (``floor``; Algorithm 1 holds no smaller
bound) is 0: that joint stops and holds its position (:mod:`constrained_smc_ros.core.stop_hold`).
Inside the protective distance of the stopped arm (``S < S_p(0)``), or without a fresh people
sample, every bound is 0: a protective stop.

A person is a vertical capsule (radius, height from the floor z = 0); a control point a sphere.
No ROS and no I/O; units m, s, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, NamedTuple, Optional, Sequence, Tuple

from constrained_smc_ros.core.checks import non_negative, positive


@dataclass(frozen=True)
class SeparationParams:
    """The law's parameters (SI units)."""

    person_speed_m_s: float = 1.6
    """v_h: the person's approach speed (ISO 13855's walking speed)"""
    reaction_time_s: float = 0.15
    """T_r: from a person's position to the bound acting (tracker latency and period, monitor, control)"""
    deceleration_m_s2: float = 1.0
    """a: the control points' deceleration the stopping distance and time assume"""
    intrusion_m: float = 0.0
    """C: intrusion distance"""
    uncertainty_m: float = 0.1
    """Z = Z_d + Z_r: position uncertainty of the person and of the robot"""
    link_radius_m: float = 0.08
    """radius of the sphere around each control point"""
    stale_timeout_s: float = 0.2
    """a people sample older than this counts as a person at the worst place: every joint stopped"""

    def __post_init__(self) -> None:
        for name in ("person_speed_m_s", "reaction_time_s", "intrusion_m", "uncertainty_m", "link_radius_m"):
            non_negative(name, getattr(self, name))
        for name in ("deceleration_m_s2", "stale_timeout_s"):
            positive(name, getattr(self, name))


class Person(NamedTuple):
    """A tracked person: a vertical capsule at (x, y) in the robot's base frame (m)."""

    x: float
    y: float
    radius_m: float
    height_m: float


def protective_distance(v_r: float, p: SeparationParams) -> float:
    """S_p (m) of a control point approaching at ``v_r`` >= 0 (m/s), ISO/TS 15066 5.5.4."""
    a = p.deceleration_m_s2
    v_h = p.person_speed_m_s
    return v_h * (p.reaction_time_s + v_r / a) + v_r * p.reaction_time_s + v_r * v_r / (2.0 * a) \
        + p.intrusion_m + p.uncertainty_m


def allowed_speed(separation_m: float, p: SeparationParams) -> float:
    """The largest approach speed v_r (m/s) with ``S_p(v_r) <= separation_m``; 0 inside S_p(0)."""
    a = p.deceleration_m_s2
    d = separation_m - p.intrusion_m - p.uncertainty_m - p.person_speed_m_s * p.reaction_time_s
    if d <= 0.0:
        return 0.0
    b = p.reaction_time_s + p.person_speed_m_s / a
    return a * (math.sqrt(b * b + 2.0 * d / a) - b)


def capsule_distance(point: Sequence[float], radius_m: float, person: Person
                     ) -> Tuple[float, Tuple[float, float, float]]:
    """Separation (m) between a sphere at ``point`` and the person's capsule, and the unit vector
    from the point toward the capsule's nearest axis point (horizontal where the point is within
    the capsule's height)."""
    dx, dy = person.x - point[0], person.y - point[1]
    z = point[2]
    dz = 0.0 if 0.0 <= z <= person.height_m else ((0.0 if z < 0.0 else person.height_m) - z)
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    if norm < 1e-12:
        return -radius_m - person.radius_m, (1.0, 0.0, 0.0)
    return norm - person.radius_m - radius_m, (dx / norm, dy / norm, dz / norm)


class SeparationResult(NamedTuple):
    """One update: the 2N bounds (upper then lower magnitudes, rad/s; 0 = stop), the least
    separation (m, inf without people), its allowed speed (m/s) and whether every joint is stopped."""

    bounds: List[float]
    min_separation_m: float
    allowed_m_s: float
    stopped: bool


def separation_bounds(points: Sequence[Sequence[float]], jacobians: Sequence[Sequence[Sequence[float]]],
                      people: Optional[Sequence[Person]], ceiling: Sequence[float], floor: Sequence[float],
                      p: SeparationParams) -> SeparationResult:
    """The bounds of the module docstring.  ``points``: control points (m, base frame);
    ``jacobians``: per point its 3 x N translational Jacobian (m/rad); ``people``: the newest
    fresh sample, or None when it is missing or stale; ``ceiling``: the 2N bounds the joints have
    without people (rad/s); ``floor``: ``l_f`` per joint (rad/s)."""
    m = len(ceiling)
    n = m // 2
    if people is None:
        return SeparationResult([0.0] * m, -math.inf, 0.0, True)
    out = list(ceiling)
    least, least_allowed = math.inf, math.inf
    s_p0 = protective_distance(0.0, p)
    for person in people:
        for point, jac in zip(points, jacobians):
            dist, u = capsule_distance(point, p.link_radius_m, person)
            allowed = allowed_speed(dist, p)
            if dist < least:
                least, least_allowed = dist, allowed
            if dist < s_p0:  # inside the protective distance of the stopped arm: protective stop
                return SeparationResult([0.0] * m, least, 0.0, True)
            c = [u[0] * jac[0][j] + u[1] * jac[1][j] + u[2] * jac[2][j] for j in range(n)]
            worst = sum(cj * ceiling[j] if cj > 0.0 else -cj * ceiling[n + j] for j, cj in enumerate(c))
            if worst <= allowed:
                continue
            s = allowed / worst
            for j, cj in enumerate(c):
                k = j if cj > 0.0 else n + j
                if cj != 0.0:
                    b = s * ceiling[k]
                    if b < floor[j]:  # no bound the law holds: stop the joint
                        b = 0.0
                    if b < out[k]:
                        out[k] = b
    stopped = all(b <= 0.0 for b in out)
    return SeparationResult(out, least, least_allowed if math.isfinite(least) else math.inf, stopped)
