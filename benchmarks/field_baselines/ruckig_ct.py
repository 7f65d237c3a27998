"""``ruckig_ct``: Ruckig's online time-optimal trajectory under the bounds in force, tracked by
computed torque with PD on the nominal model.

Every control period (``dt`` = the controller period) :class:`ruckig.Ruckig` ``update`` is called once
with the target = the active waypoint at rest (zero velocity and acceleration) and
``max_velocity = upper``, ``min_velocity = -lower``: the bounds in force of that period (funnel of
eq. 61, ceiling, a monitor's cut), so a bound that drops below the reference's velocity makes Ruckig
brake first.  The new position, velocity and acceleration are the reference of
:func:`benchmarks.field_baselines.tracking.tracking_torque` (acceleration as feed-forward), clamped to
the effort limits.

Input state: Ruckig's own output of the previous period (``OutputParameter.pass_to_input``), the way
trajectory controllers run it (the ``ros2_controllers`` JTC and Ruckig's own examples); it starts at
the measured state.  Feeding the measured state back instead re-plans from the tracking error every
period, so the reference never leads the robot and noise enters the plan.

Acceleration and jerk limits (the stated rule, :func:`acceleration_limits`):
``a_max_j = 0.5 min_q (E_j - |g_j(q)|) / M_jj(q)`` over the start and the waypoints, ``E_j`` the effort
limit, ``g`` and ``M`` the nominal model's (without a payload); half the
effort left after gravity, so coupling, Coriolis and the PD's correction have the other half.
``j_max_j = 10 a_max_j`` per second (full acceleration in 0.1 s).  ``min_acceleration = -a_max``.
"""

from __future__ import annotations

from typing import List, Sequence

import ruckig

from benchmarks.field_baselines.tracking import clamp_efforts, tracking_torque
from constrained_smc_ros.models.base import RobotModel

#: fraction of the effort left after gravity that Ruckig's acceleration limit may use
EFFORT_SHARE = 0.5
#: jerk limit over acceleration limit, 1/s
JERK_PER_ACCEL = 10.0
#: the smallest acceleration limit the rule gives (rad/s^2), where gravity takes the whole effort
MIN_ACCEL = 0.05


def acceleration_limits(model: RobotModel, configurations: Sequence[Sequence[float]],
                        effort_limits_nm: Sequence[float]) -> List[float]:
    """``a_max_j = EFFORT_SHARE min_q (E_j - |g_j(q)|) / M_jj(q)`` (rad/s^2, at least ``MIN_ACCEL``)."""
    out = [float("inf")] * model.nv
    for q in configurations:
        g = model.gravity(q)
        m = model.mass_matrix(q)
        for j, e in enumerate(effort_limits_nm):
            out[j] = min(out[j], EFFORT_SHARE * (e - abs(g[j])) / m[j][j])
    return [max(MIN_ACCEL, a) for a in out]


class RuckigComputedTorque:
    """Ruckig (``ruckig.Ruckig``, one ``update`` per period) and computed torque with PD.

    Args:
        model: the nominal model.  period_s: the control period, Ruckig's ``delta_time``.
        effort_limits_nm: the torque clamp.  max_acceleration: per joint, rad/s^2 (jerk from it).
    """

    def __init__(self, model: RobotModel, period_s: float, effort_limits_nm: Sequence[float],
                 max_acceleration: Sequence[float]) -> None:
        n = model.nv
        self.model = model
        self.effort_limits = tuple(float(v) for v in effort_limits_nm)
        self.otg = ruckig.Ruckig(n, period_s)
        self.inp = ruckig.InputParameter(n)
        self.out = ruckig.OutputParameter(n)
        a = [float(v) for v in max_acceleration]
        self.inp.max_acceleration = a
        self.inp.min_acceleration = [-v for v in a]
        self.inp.max_jerk = [JERK_PER_ACCEL * v for v in a]
        self.inp.target_velocity = [0.0] * n
        self.inp.target_acceleration = [0.0] * n
        self._started = False
        self._target: List[float] = []
        self.errors = 0  # updates Ruckig rejected (the last reference is held)

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float], lower_dot: Sequence[float]) -> List[float]:
        inp, out = self.inp, self.out
        if not self._started:  # the first plan starts at the measured state
            inp.current_position = list(q)
            inp.current_velocity = list(q_dot)
            inp.current_acceleration = [0.0] * len(q)
            self._started = True
        if list(w) != self._target:
            self._target = list(w)
            inp.target_position = self._target
        inp.max_velocity = list(upper)
        inp.min_velocity = [-v for v in lower]
        res = self.otg.update(inp, out)
        if res in (ruckig.Result.Working, ruckig.Result.Finished):
            out.pass_to_input(inp)
        else:
            self.errors += 1
        tau = tracking_torque(self.model, q, q_dot, inp.current_position, inp.current_velocity,
                              inp.current_acceleration)
        return clamp_efforts(tau, self.effort_limits)
