"""Nominal model of the rotary two-link robot of Appendix I (Table II, eqs. 68-72).

This is the model the controller knows (computed torque, eq. 62).  Friction (67) and the payload
(71) are unknown to the controller; they live in the simulator (``sim_node.plants.two_link``).

Angles in rad, velocities in rad/s, torques in N m, lengths in m.  Matrices are returned as
plain tuples of floats (row-major) because the control loop is the hot path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple


@dataclass(frozen=True)
class TwoLinkParams:
    """Table II of the paper (units as printed there)."""

    b1: float = 131.5  # kg m^2 / rad
    b2: float = 6.0
    b3: float = 13.0
    b4: float = 3.0
    b5: float = 112.0
    c1: float = 3.0  # kg m^2 / rad^2
    g1: float = 309.0  # kg m^2 / s^2
    g2: float = 98.1
    d1: float = 0.6  # m
    d2: float = 0.4  # m

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        for name in ("b1", "b5", "d1", "d2"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        # B(q) must be positive definite for every q2: b1 - |b2| > 0 and det > 0 at cos q2 = +-1.
        for c in (-1.0, 1.0):
            b11 = self.b1 + self.b2 * c
            b12 = self.b3 + self.b4 * c
            if b11 <= 0.0 or b11 * self.b5 - b12 * b12 <= 0.0:
                raise ValueError(
                    "b1..b5 must make B(q) positive definite for every q2 (eq. 68), "
                    f"fails at cos(q2)={c:+.0f}"
                )


def mass_matrix(q2: float, p: TwoLinkParams) -> Tuple[float, float, float]:
    """``B(q)`` of eq. (68) as ``(B11, B12, B22)``; it is symmetric (kg m^2)."""
    c2 = math.cos(q2)
    return p.b1 + p.b2 * c2, p.b3 + p.b4 * c2, p.b5


def coriolis_matrix(q2: float, qd1: float, qd2: float, p: TwoLinkParams) -> Tuple[float, float, float, float]:
    """``C(q, qdot)`` exactly as printed in eq. (69), as ``(C11, C12, C21, C22)``.

    ``C = -c1 sin(q2) [[qd1, qd1 + qd2], [-qd1, 0]]``.  (The textbook form has ``qd2`` in
    ``C11``; the printed form is kept, see ``docs/theory.md``.)
    """
    h = -p.c1 * math.sin(q2)
    return h * qd1, h * (qd1 + qd2), -h * qd1, 0.0


def gravity(q1: float, q2: float, p: TwoLinkParams) -> Tuple[float, float]:
    """``g(q)`` of eq. (70), N m."""
    c12 = math.cos(q1 + q2)
    return p.g1 * math.cos(q1) + p.g2 * c12, p.g2 * c12


def forward_kinematics(q1: float, q2: float, p: TwoLinkParams) -> Tuple[float, float]:
    """End-effector position ``h_ca(q)`` of eq. (72), m."""
    q12 = q1 + q2
    return p.d1 * math.cos(q1) + p.d2 * math.cos(q12), p.d1 * math.sin(q1) + p.d2 * math.sin(q12)


def inverse_kinematics(x: float, y: float, p: TwoLinkParams, elbow_negative: bool = True) -> Tuple[float, float]:
    """Joint angles reaching ``(x, y)``; the branch with ``q2 < 0`` by default (Table I).

    Raises:
        ValueError: the point is outside the annulus the arm reaches.
    """
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"waypoint must be finite, got ({x!r}, {y!r})")
    r2 = x * x + y * y
    cos_q2 = (r2 - p.d1 * p.d1 - p.d2 * p.d2) / (2.0 * p.d1 * p.d2)
    if cos_q2 > 1.0 + 1e-12 or cos_q2 < -1.0 - 1e-12:
        raise ValueError(
            f"point ({x}, {y}) m is out of reach: its distance {math.sqrt(r2):.4f} m is outside "
            f"[{abs(p.d1 - p.d2):.4f}, {p.d1 + p.d2:.4f}] m"
        )
    cos_q2 = max(-1.0, min(1.0, cos_q2))
    q2 = math.acos(cos_q2)
    if elbow_negative:
        q2 = -q2
    q1 = math.atan2(y, x) - math.atan2(p.d2 * math.sin(q2), p.d1 + p.d2 * math.cos(q2))
    # Keep q1 in (-pi, pi].
    q1 = math.atan2(math.sin(q1), math.cos(q1))
    return q1, q2


def computed_torque(
    q1: float, q2: float, qd1: float, qd2: float, nu1: float, nu2: float, p: TwoLinkParams
) -> Tuple[float, float]:
    """MIMO wrapper of eq. (62): ``tau = B(q) nu + C(q, qdot) qdot + g(q)`` (N m).

    With the true plant (58) this gives ``q_ddot_j = Psi_j + nu_j`` (eqs. 64-65).
    """
    c2 = math.cos(q2)
    b11 = p.b1 + p.b2 * c2
    b12 = p.b3 + p.b4 * c2
    h = -p.c1 * math.sin(q2)
    c12 = math.cos(q1 + q2)
    g2 = p.g2 * c12
    tau1 = b11 * nu1 + b12 * nu2 + h * qd1 * qd1 + h * (qd1 + qd2) * qd2 + p.g1 * math.cos(q1) + g2
    tau2 = b12 * nu1 + p.b5 * nu2 - h * qd1 * qd1 + g2
    return tau1, tau2


def forward_dynamics(
    q1: float, q2: float, qd1: float, qd2: float, tau1: float, tau2: float, p: TwoLinkParams
) -> Tuple[float, float]:
    """Nominal joint accelerations (rad/s^2) under ``tau`` (N m): :func:`computed_torque` solved for
    ``nu``, ``B(q) q_ddot = tau - C(q, qdot) qdot - g(q)`` with eqs. (68)-(70) (no friction, no payload).

    ``B`` is 2 x 2 and symmetric, so the solve is Cramer's rule on ``det B = B11 B22 - B12^2 > 0``.
    """
    c2 = math.cos(q2)
    b11 = p.b1 + p.b2 * c2
    b12 = p.b3 + p.b4 * c2
    b22 = p.b5
    h = -p.c1 * math.sin(q2)
    g2 = p.g2 * math.cos(q1 + q2)
    hv = h * qd1 * qd1
    r1 = tau1 - hv - h * (qd1 + qd2) * qd2 - p.g1 * math.cos(q1) - g2  # eq. (69) as printed, (70)
    r2 = tau2 + hv - g2
    det = b11 * b22 - b12 * b12
    return (b22 * r1 - b12 * r2) / det, (b11 * r2 - b12 * r1) / det
