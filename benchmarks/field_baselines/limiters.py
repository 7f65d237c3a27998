"""The effort rules of ros2_control's joint limiters, on top of the nominal set-point torque.

Reproduced from ros-controls/ros2_control at commit 53b9999d (``joint_limits/``), the rules a
``JointControlInterfacesData`` command with an effort interface goes through:

* ``compute_effort_limits`` (``joint_limits/src/joint_limits_helpers.cpp`` lines 199-234): the
  interval is ``[-max_effort, max_effort]``; if ``act_vel < -max_velocity`` its lower end becomes 0,
  else if ``act_vel > max_velocity`` its upper end becomes 0 (lines 221-231; strict comparisons).  The
  position rule of lines 210-220 needs position limits, which these runs do not give the limiter.
* ``JointSaturationLimiter<JointControlInterfacesData>::on_enforce``
  (``joint_limits/src/joint_range_limiter.cpp`` lines 149-156): ``effort = clamp(effort, lower, upper)``
  of that interval.  :func:`saturation_effort_limits`.
* ``JointSoftLimiter::on_enforce`` (``joint_limits/src/joint_soft_limiter.cpp``): without soft position
  limits ``soft_min_vel = -max_velocity``, ``soft_max_vel = max_velocity`` (lines 128-131); the effort
  band is ``soft_min_eff = clamp(-k_velocity (v - soft_min_vel), -max_effort, max_effort)``,
  ``soft_max_eff = clamp(-k_velocity (v - soft_max_vel), -max_effort, max_effort)`` (lines 243-249),
  intersected with ``compute_effort_limits`` (lines 233-237, 251-252), and the effort clamped to it
  (line 257).  :func:`soft_effort_limits`.

The limiters take one ``max_velocity``; here the bound in force is the velocity limit, with the
upper bound for ``max_velocity`` and, for asymmetric bounds, the lower one for ``-min`` (the same
expressions with the two magnitudes; equal bounds give the source's rule exactly).

``k_velocity`` (N m s/rad), the URDF's ``<safety_controller k_velocity>``: the comparison chooses
``k_velocity_j = min(E_j / b, m_j / period)`` (:func:`benchmarks.field_baselines.methods.
soft_k_velocity`) with ``E_j`` the effort limit and ``b`` the funnel's floor (eq. 61: the smallest bound
the task gives, rad/s).  The full effort is then available until the velocity is within ``b`` of the
bound, and the allowed effort falls linearly to 0 at the bound (negative, braking, beyond it); the
cap is the deadbeat gain of the sampled loop (``m_j = min_q 1 / (M^-1)_jj``, the joint's inertia with
the others free), above which the band's braking overshoots.
"""

from __future__ import annotations

import math
from typing import List, Sequence, Tuple

from benchmarks.field_baselines.tracking import setpoint_torque
from constrained_smc_ros.models.base import RobotModel


def saturation_effort_limits(v: float, v_upper: float, v_lower: float, max_effort: float) -> Tuple[float, float]:
    """``compute_effort_limits`` (joint_limits_helpers.cpp:199-234) without position limits:
    ``(lower, upper)`` in N m for the velocity ``v`` and the bounds ``v <= v_upper``, ``-v <= v_lower``."""
    lower, upper = -max_effort, max_effort
    if v < -v_lower:
        lower = 0.0
    elif v > v_upper:
        upper = 0.0
    return lower, upper


def soft_effort_limits(v: float, v_upper: float, v_lower: float, max_effort: float,
                       k_velocity: float) -> Tuple[float, float]:
    """``JointSoftLimiter``'s effort band (joint_soft_limiter.cpp:231-257) without soft position
    limits: ``(lower, upper)`` in N m."""
    lower, upper = saturation_effort_limits(v, v_upper, v_lower, max_effort)
    if math.isfinite(k_velocity):
        soft_min = min(max(-k_velocity * (v + v_lower), -max_effort), max_effort)
        soft_max = min(max(-k_velocity * (v - v_upper), -max_effort), max_effort)
        lower = max(soft_min, lower)
        upper = min(soft_max, upper)
    return lower, upper


def clamp(x: float, lo: float, hi: float) -> float:
    """``std::clamp(x, lo, hi)`` (``lo <= hi``)."""
    return lo if x < lo else hi if x > hi else x


class LimitedSetpointController:
    """The set-point PD in computed torque (:func:`setpoint_torque`), each joint's effort passed
    through a limiter rule with the bound in force as its velocity limit.

    Args:
        model: the nominal model.  effort_limits_nm: ``max_effort`` per joint.
        k_velocity: per joint, N m s/rad, for ``soft``; ``None`` for the saturation limiter.
    """

    def __init__(self, model: RobotModel, effort_limits_nm: Sequence[float],
                 k_velocity: "Sequence[float] | None" = None) -> None:
        self.model = model
        self.effort_limits = tuple(float(v) for v in effort_limits_nm)
        self.k_velocity = None if k_velocity is None else tuple(float(v) for v in k_velocity)
        self.limited_steps = 0  # control steps where a rule changed an effort

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float], lower_dot: Sequence[float]) -> List[float]:
        tau = setpoint_torque(self.model, q, q_dot, w)
        limited = False
        for j, (t, v, lu, ll, e) in enumerate(zip(tau, q_dot, upper, lower, self.effort_limits)):
            if self.k_velocity is None:
                lo, hi = saturation_effort_limits(v, lu, ll, e)
            else:
                lo, hi = soft_effort_limits(v, lu, ll, e, self.k_velocity[j])
            c = clamp(t, lo, hi)
            if c != t:
                limited = True
            tau[j] = c
        self.limited_steps += limited
        return tau
