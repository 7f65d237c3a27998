"""The paper's two-link robot (Appendix I, Table II) behind :class:`RobotModel`."""

from __future__ import annotations

import math
from typing import List, Optional, Sequence

from constrained_smc_ros.models import two_link_equations as tl
from constrained_smc_ros.models.base import RobotModel

INF = math.inf


class TwoLinkModel(RobotModel):
    """Eqs. (68)-(70) as printed.  The paper's friction (67) and payload (71) are unknown to it.

    Args:
        params: Table II.
        joint_names: the two joints, command order.
        velocity_limits, effort_limits: optional ceilings (rad/s, N m); default none.
    """

    def __init__(self, params: Optional[tl.TwoLinkParams] = None,
                 joint_names: Sequence[str] = ("joint1", "joint2"),
                 velocity_limits: Sequence[float] = (INF, INF),
                 effort_limits: Sequence[float] = (INF, INF)) -> None:
        self.params = params if params is not None else tl.TwoLinkParams()
        names = tuple(str(n) for n in joint_names)
        if len(names) != 2 or len(set(names)) != 2 or not all(names):
            raise ValueError(f"the two-link model needs two distinct joint names, got {list(joint_names)!r}")
        self.joint_names = names
        self.velocity_limits = tuple(float(v) for v in velocity_limits)
        self.effort_limits = tuple(float(v) for v in effort_limits)
        for name, vals in (("velocity_limits", self.velocity_limits), ("effort_limits", self.effort_limits)):
            if len(vals) != 2 or not all(v > 0.0 for v in vals):
                raise ValueError(f"{name} must be two values > 0 (inf = none), got {list(vals)!r}")
        self.position_lower = (-INF, -INF)
        self.position_upper = (INF, INF)

    def computed_torque(self, q: Sequence[float], qd: Sequence[float], nu: Sequence[float]) -> List[float]:
        """Eq. (62) with eqs. (68)-(70), N m."""
        t1, t2 = tl.computed_torque(q[0], q[1], qd[0], qd[1], nu[0], nu[1], self.params)
        return [t1, t2]

    def forward_dynamics(self, q: Sequence[float], qd: Sequence[float], tau: Sequence[float]) -> List[float]:
        """Eq. (62) solved for the acceleration with eqs. (68)-(70), closed form (rad/s^2)."""
        a1, a2 = tl.forward_dynamics(q[0], q[1], qd[0], qd[1], tau[0], tau[1], self.params)
        return [a1, a2]

    def gravity(self, q: Sequence[float]) -> List[float]:
        """Eq. (70), N m."""
        return list(tl.gravity(q[0], q[1], self.params))

    def mass_matrix(self, q: Sequence[float]) -> List[List[float]]:
        """Eq. (68), kg m^2."""
        b11, b12, b22 = tl.mass_matrix(q[1], self.params)
        return [[b11, b12], [b12, b22]]

    def payload_jacobian(self, q: Sequence[float], link: Optional[str] = None) -> List[List[float]]:
        """Jacobian of the end effector of eq. (72) in the robot's plane (z row zero), m/rad."""
        p = self.params
        s1, s12 = math.sin(q[0]), math.sin(q[0] + q[1])
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        return [[-p.d1 * s1 - p.d2 * s12, -p.d2 * s12], [p.d1 * c1 + p.d2 * c12, p.d2 * c12], [0.0, 0.0]]

