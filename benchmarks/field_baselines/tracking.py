"""The nominal tracking torque the baselines share: PD in computed torque on the nominal model.

``nu = a_ref + kp (q_ref - q) + kd (qd_ref - qd)`` and ``tau = M(q) nu + C(q, qdot) qdot + g(q)``
(eq. 62 of the paper, :meth:`RobotModel.computed_torque`), clamped to the effort limits.  With
``q_ref = w`` (the waypoint), ``qd_ref = a_ref = 0`` this is the set-point PD that the CBF filter and
the limiters act on; Ruckig's tracker feeds its trajectory as the reference.

Gains: ``kp = 400 1/s^2``, ``kd = 40 1/s`` (critically damped, 20 rad/s), those of
``benchmarks/baselines.py``'s PD baseline, on every robot (the nominal model scales them to torque).
"""

from __future__ import annotations

from typing import List, Sequence

from constrained_smc_ros.models.base import RobotModel

KP = 400.0  # 1/s^2
KD = 40.0  # 1/s


def clamp_efforts(tau: List[float], limits: Sequence[float]) -> List[float]:
    """``tau_j`` clamped to ``[-limit_j, limit_j]`` in place (N m); returns ``tau``."""
    for j, lim in enumerate(limits):
        t = tau[j]
        if t > lim:
            tau[j] = lim
        elif t < -lim:
            tau[j] = -lim
    return tau


def tracking_torque(model: RobotModel, q: Sequence[float], qd: Sequence[float], q_ref: Sequence[float],
                    qd_ref: Sequence[float], a_ref: Sequence[float], kp: float = KP, kd: float = KD) -> List[float]:
    """Computed torque with PD around a reference (N m, not clamped)."""
    nu = [a + kp * (r - x) + kd * (rv - v) for x, v, r, rv, a in zip(q, qd, q_ref, qd_ref, a_ref)]
    return model.computed_torque(q, qd, nu)


def setpoint_torque(model: RobotModel, q: Sequence[float], qd: Sequence[float], w: Sequence[float],
                    kp: float = KP, kd: float = KD) -> List[float]:
    """``tracking_torque`` toward the set-point ``w`` at rest: ``nu = kp (w - q) - kd qdot`` (N m)."""
    nu = [kp * (r - x) - kd * v for x, v, r in zip(q, qd, w)]
    return model.computed_torque(q, qd, nu)
