"""What the controller needs of a nominal robot model.

The controller (:mod:`constrained_smc_ros.core.controller`) runs one Algorithm 1 channel per joint
and maps the virtual inputs ``nu`` (rad/s^2) to torques by computed torque, the general form
of eq. (62): ``tau = M(q) nu + C(q, qdot) qdot + g(q)`` (N m), plus whatever the model knows of
its joint friction.  A model has a fixed joint order (the controller's ``joints``, the command
order), per-joint limits from its description, and the few terms the robustness derivation
(:mod:`constrained_smc_ros.core.robustness`) and the start-up check
(:mod:`constrained_smc_ros.core.gain_check`) need.

Units: rad (m for a prismatic joint), rad/s, rad/s^2, N m (N), kg m^2.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import List, Optional, Sequence, Tuple


def solve_spd(m: Sequence[Sequence[float]], b: Sequence[float]) -> List[float]:
    """``x`` with ``m x = b`` for a symmetric positive definite ``m`` (Cholesky, plain floats).

    Raises:
        ValueError: ``m`` is not positive definite.
    """
    n = len(b)
    low = [[0.0] * n for _ in range(n)]
    for i in range(n):
        row = m[i]
        li = low[i]
        for j in range(i + 1):
            lj = low[j]
            s = row[j] - sum(li[k] * lj[k] for k in range(j))
            if i == j:
                if not s > 0.0:
                    raise ValueError("the mass matrix is not positive definite")
                li[i] = math.sqrt(s)
            else:
                li[j] = s / lj[j]
    y = [0.0] * n
    for i in range(n):
        y[i] = (b[i] - sum(low[i][k] * y[k] for k in range(i))) / low[i][i]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        x[i] = (y[i] - sum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
    return x


class RobotModel(ABC):
    """A nominal model of ``nv`` controlled joints.

    Attributes:
        joint_names: the controlled joints, in command order.
        velocity_limits: per joint, rad/s; ``inf`` where the description gives none.
        effort_limits: per joint, N m; ``inf`` where the description gives none.
        position_lower, position_upper: per joint, rad; ``-inf``/``inf`` where none.
    """

    joint_names: Tuple[str, ...]
    velocity_limits: Tuple[float, ...]
    effort_limits: Tuple[float, ...]
    position_lower: Tuple[float, ...]
    position_upper: Tuple[float, ...]

    @property
    def position_range(self) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
        """``(lower, upper)`` per joint (rad): the range a controller keeps each joint in, the
        description's soft limits where it gives them (URDF ``<safety_controller>``), else
        ``position_lower``/``position_upper``."""
        return (getattr(self, "soft_position_lower", self.position_lower),
                getattr(self, "soft_position_upper", self.position_upper))

    @property
    def nv(self) -> int:
        """Number of controlled joints."""
        return len(self.joint_names)

    @abstractmethod
    def computed_torque(self, q: Sequence[float], qd: Sequence[float], nu: Sequence[float]) -> List[float]:
        """Eq. (62), general form: ``M(q) nu + C(q, qdot) qdot + g(q)`` plus the known joint friction, N m."""

    @abstractmethod
    def gravity(self, q: Sequence[float]) -> List[float]:
        """``g(q)``, N m: the safe hold of the controller."""

    @abstractmethod
    def mass_matrix(self, q: Sequence[float]) -> List[List[float]]:
        """``M(q)``, symmetric positive definite, kg m^2 (rows in joint order)."""

    def forward_dynamics(self, q: Sequence[float], qd: Sequence[float], tau: Sequence[float]) -> List[float]:
        """Joint accelerations ``qddot`` (rad/s^2) of the nominal model under the torques ``tau`` (N m).

        The inverse of :meth:`computed_torque`: ``forward_dynamics(q, qd, computed_torque(q, qd, nu))
        == nu``, i.e. ``M(q) qddot = tau - C(q, qdot) qdot - g(q) - known friction`` (eq. 62 solved
        for the acceleration).  This default solves ``M(q) qddot = tau - bias(q, qdot)`` by Cholesky
        (plain Python, any ``nv``); the models override it with something faster.
        """
        m = self.mass_matrix(q)
        rhs = [t - b for t, b in zip(tau, self.bias(q, qd))]
        return solve_spd(m, rhs)

    def bias(self, q: Sequence[float], qd: Sequence[float]) -> List[float]:
        """``C(q, qdot) qdot + g(q)`` plus the known friction, N m (computed torque with ``nu = 0``)."""
        return self.computed_torque(q, qd, [0.0] * self.nv)

    def payload_jacobian(self, q: Sequence[float], link: Optional[str] = None) -> List[List[float]]:
        """Rows ``x, y, z`` of the translational Jacobian (world frame) of ``link`` (default: the
        tool end), m/rad: a force ``F`` there gives the joint torques ``J^T F``."""
        raise NotImplementedError(f"{type(self).__name__} has no payload Jacobian")
