"""T_TOPPRA: the time-optimal timing of the task's joint-space path (TOPP-RA, ``toppra``), the time limit.

The path: the straight segments in joint space between consecutive waypoints (start, B, C, ...),
each started and ended at rest (a corner of a piecewise-linear joint path needs zero speed for finite
acceleration).  On a segment from ``q_a`` to ``q_b``, ``q(s) = q_a + s (q_b - q_a)``, ``s in [0, 1]``:

* velocity: ``-l_l,j(s) <= qdot_j <= l_u,j(s)`` with the funnel of eq. (61) of the distance to the
  segment's goal, ``l_j(s) = (a (q_b,j - q_j(s))^2 + b) deg/s`` (``toppra.constraint.
  JointVelocityConstraintVarying``), ``l_u = min(l, ceiling_j)``, ``l_l = min(max(f l, b), ceiling_j)`` with ``f``
  the case's lower-bound fraction;
* torque: ``|M(q) qddot + C(q, qdot) qdot + g(q)|_j <= E_j`` through the nominal model's
  :meth:`computed_torque` (``toppra.constraint.JointTorqueConstraint``), skipped where ``E_j`` is inf.

``T_TOPPRA`` is the sum of the segments' durations (``ParametrizeConstAccel``).  It ignores the
waypoint tolerance (the runs switch within 5 mm / 0.01 rad of a goal) and a monitor's time-varying
cut.  :func:`bang_bang_time` is the closed form it is checked against (one joint, constant bound
and torque limit, no gravity).
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint

from constrained_smc_ros.core.paper import DEG

#: what an infinite velocity ceiling becomes for TOPP-RA (rad/s)
VELOCITY_CAP = 1.0e3
GRIDPOINTS = 400


def bang_bang_time(distance_rad: float, v_max: float, a_max: float) -> float:
    """Rest-to-rest minimum time over ``distance_rad`` with ``|qdot| <= v_max``, ``|qddot| <= a_max``:
    ``D / v + v / a`` when the bound is reached (``D >= v^2 / a``), else ``2 sqrt(D / a)`` (s)."""
    if distance_rad >= v_max * v_max / a_max:
        return distance_rad / v_max + v_max / a_max
    return 2.0 * math.sqrt(distance_rad / a_max)


def segment_time(inverse_dynamics: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                 q_a: Sequence[float], q_b: Sequence[float], funnel_a: float, funnel_b: float,
                 ceiling: Sequence[float], effort_limits: Sequence[float], lower_fraction: float = 1.0,
                 gridpoints: int = GRIDPOINTS) -> float:
    """TOPP-RA's duration (s) of the straight segment ``q_a -> q_b`` (module docstring); funnel
    ``a`` in deg/s per rad^2, ``b`` in deg/s; ``inverse_dynamics(q, qd, qdd) -> tau`` (N m)."""
    qa = np.asarray(q_a, dtype=float)
    qb = np.asarray(q_b, dtype=float)
    n = qa.size
    cap = np.minimum(np.asarray(ceiling, dtype=float), VELOCITY_CAP)
    path = toppra.SplineInterpolator([0.0, 1.0], np.vstack([qa, qb]))
    d = qb - qa

    def vlim(s: float) -> np.ndarray:
        e = (1.0 - s) * d
        lim = (funnel_a * e * e + funnel_b) * DEG  # eq. (61)
        low = np.maximum(lower_fraction * lim, funnel_b * DEG)
        return np.column_stack([-np.minimum(low, cap), np.minimum(lim, cap)])

    constraints = [toppra.constraint.JointVelocityConstraintVarying(vlim)]
    effort = np.asarray(effort_limits, dtype=float)
    if np.all(np.isfinite(effort)):
        constraints.append(toppra.constraint.JointTorqueConstraint(
            inverse_dynamics, np.column_stack([-effort, effort]), np.zeros(n),
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation))
    instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=np.linspace(0.0, 1.0, gridpoints + 1),
                                       parametrizer="ParametrizeConstAccel")
    traj = instance.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise ValueError(f"TOPP-RA found no feasible timing from {list(qa)} to {list(qb)}")
    return float(traj.duration)


def path_time(inverse_dynamics_of_segment: Callable[[int], Callable], waypoints_q: Sequence[Sequence[float]],
              funnel_a: float, funnel_b: float, ceiling: Sequence[float], effort_limits: Sequence[float],
              lower_fraction: float = 1.0, gridpoints: int = GRIDPOINTS) -> Optional[float]:
    """``T_TOPPRA`` (s): the sum of :func:`segment_time` over consecutive waypoints; segment ``i``
    uses ``inverse_dynamics_of_segment(i)`` (the nominal model as announced on that segment)."""
    total = 0.0
    for i in range(len(waypoints_q) - 1):
        total += segment_time(inverse_dynamics_of_segment(i), waypoints_q[i], waypoints_q[i + 1], funnel_a,
                              funnel_b, ceiling, effort_limits, lower_fraction, gridpoints)
    return total
