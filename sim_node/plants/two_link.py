"""The true two-link plant of eq. (58): nominal model plus friction (67) and payload (71).

``B(q) q_ddot + C(q, q_dot) q_dot + f_v q_dot + f_s sgn(q_dot) + g(q) = tau + xi(q, F_y)``

integrated with classical RK4 at a fixed step.  The controller does not know ``f_v``, ``f_s``
or ``F_y``.  The payload term ``xi`` is implemented with the sign printed in eq. (71); with the
paper's ``g(q)`` on the left-hand side, a positive ``F_y`` pushes the end effector up (+y), so
the 80 kg "pick-up" acts as a force of 784.8 N along +y; ``payload_sign=-1`` makes it pull down.

Brake: while engaged (before the first command, and after a command timeout) the joints are
driven by an ideal holding brake, not by the torques: each velocity falls to zero at the brake's
deceleration (rad/s^2), then the joint stays locked.  The brake is assumed strong enough to
hold the arm against gravity and payload.  Units: rad, rad/s, N m, N, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

from constrained_smc_ros.models.two_link_equations import TwoLinkParams


@dataclass(frozen=True)
class FrictionParams:
    """Friction of eq. (67): viscous ``f_v`` (N m s/rad) and static ``f_s`` (N m), Table II."""

    f_v: float = 0.2
    f_s: float = 0.4

    def scaled(self, scale: float) -> "FrictionParams":
        """Both coefficients times ``scale``."""
        return FrictionParams(self.f_v * scale, self.f_s * scale)


def payload_torque(q1: float, q2: float, force_n: float, p: TwoLinkParams) -> Tuple[float, float]:
    """``xi(q, F_y)`` of eq. (71), sign as printed, N m."""
    c12 = math.cos(q1 + q2)
    return force_n * (p.d1 * math.cos(q1) + p.d2 * c12), force_n * p.d2 * c12


def computed_torque_uncertainty(
    q1: float, q2: float, qd1: float, qd2: float, force_n: float, p: TwoLinkParams, friction: FrictionParams
) -> Tuple[float, float]:
    """``Psi = B(q)^-1 (xi(q, F_y) - f_v qdot - f_s sgn(qdot))``, rad/s^2: the drift of eqs. (64)-(65).

    Computed torque (62) with the exact nominal ``B``, ``C``, ``g`` leaves ``q_ddot = nu + Psi``;
    the input gain is then exactly ``Gamma = 1``.  ``force_n`` is the signed ``F_y`` of eq. (71).
    """
    c2 = math.cos(q2)
    b11 = p.b1 + p.b2 * c2
    b12 = p.b3 + p.b4 * c2
    b22 = p.b5
    xi1, xi2 = payload_torque(q1, q2, force_n, p)
    s1 = (qd1 > 0.0) - (qd1 < 0.0)
    s2 = (qd2 > 0.0) - (qd2 < 0.0)
    r1 = xi1 - friction.f_v * qd1 - friction.f_s * s1
    r2 = xi2 - friction.f_v * qd2 - friction.f_s * s2
    det = b11 * b22 - b12 * b12
    return (b22 * r1 - b12 * r2) / det, (b11 * r2 - b12 * r1) / det


class TwoLinkPlant:
    """State ``(q1, q2, qd1, qd2)`` of the true robot and its fixed-step RK4 integration."""

    def __init__(
        self,
        q0: Tuple[float, float],
        model: TwoLinkParams | None = None,
        friction: FrictionParams | None = None,
        brake_decel_rad_s2: float = 20.0,
        payload_sign: float = 1.0,
    ) -> None:
        if not all(math.isfinite(v) for v in q0):
            raise ValueError(f"initial angles must be finite, got {q0!r}")
        if not (math.isfinite(brake_decel_rad_s2) and brake_decel_rad_s2 > 0.0):
            raise ValueError(f"brake_decel_rad_s2 must be > 0, got {brake_decel_rad_s2!r}")
        if payload_sign not in (1.0, -1.0):
            raise ValueError(f"payload_sign must be +1 or -1, got {payload_sign!r}")
        self.model = model if model is not None else TwoLinkParams()
        self.friction = friction if friction is not None else FrictionParams()
        for name in ("f_v", "f_s"):
            v = getattr(self.friction, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"friction {name} must be >= 0, got {v!r}")
        self.q1, self.q2 = float(q0[0]), float(q0[1])
        self.qd1 = 0.0
        self.qd2 = 0.0
        self.payload_force_n = 0.0
        self.payload_sign = payload_sign
        self.brake_engaged = True
        self.brake_decel = float(brake_decel_rad_s2)
        self.t = 0.0

    @property
    def state(self) -> Tuple[float, float, float, float]:
        """``(q1, q2, qd1, qd2)`` in rad and rad/s."""
        return self.q1, self.q2, self.qd1, self.qd2

    def accel(self, q1: float, q2: float, qd1: float, qd2: float, tau1: float, tau2: float) -> Tuple[float, float]:
        """Joint accelerations of eq. (58) for a given torque, rad/s^2."""
        p = self.model
        c2 = math.cos(q2)
        h = -p.c1 * math.sin(q2)
        b11 = p.b1 + p.b2 * c2
        b12 = p.b3 + p.b4 * c2
        b22 = p.b5
        c1 = math.cos(q1)
        c12 = math.cos(q1 + q2)
        fy = self.payload_force_n * self.payload_sign
        fv = self.friction.f_v
        fs = self.friction.f_s
        s1 = (qd1 > 0.0) - (qd1 < 0.0)
        s2 = (qd2 > 0.0) - (qd2 < 0.0)
        # right-hand side: tau + xi - C qdot - f_v qdot - f_s sgn(qdot) - g      eqs. (58), (59), (67)-(71)
        r1 = (tau1 + fy * (p.d1 * c1 + p.d2 * c12) - h * qd1 * qd1 - h * (qd1 + qd2) * qd2
              - fv * qd1 - fs * s1 - p.g1 * c1 - p.g2 * c12)
        r2 = tau2 + fy * p.d2 * c12 + h * qd1 * qd1 - fv * qd2 - fs * s2 - p.g2 * c12
        det = b11 * b22 - b12 * b12
        return (b22 * r1 - b12 * r2) / det, (b11 * r2 - b12 * r1) / det

    # -- the N-joint interface of sim_node.drive.base.DrivePlant --------------------------------------
    def positions(self) -> Tuple[float, float]:
        """``(q1, q2)`` in rad."""
        return self.q1, self.q2

    def velocities(self) -> Tuple[float, float]:
        """``(qd1, qd2)`` in rad/s."""
        return self.qd1, self.qd2

    def efforts(self, tau: Sequence[float]) -> List[float]:
        """The applied torques while ``tau`` is commanded: ``tau``, or 0 while braked (N m)."""
        return [0.0, 0.0] if self.brake_engaged else [tau[0], tau[1]]

    def advance_steps(self, tau: Sequence[float], h: float, n: int) -> None:
        """:meth:`advance` with the torques as a sequence ``(tau1, tau2)``."""
        self.advance(tau[0], tau[1], h, n)

    def step(self, tau1: float, tau2: float, h: float) -> None:
        """Advance by ``h`` seconds with constant torque (zero-order hold), RK4; or brake."""
        self.advance(tau1, tau2, h, 1)

    def advance(self, tau1: float, tau2: float, h: float, n: int,
                states: Optional[List[Tuple[float, float, float, float]]] = None) -> None:
        """Take ``n`` steps of ``h`` seconds with constant torque (zero-order hold), RK4; or brake.

        Same arithmetic, in the same order, as ``n`` calls of :meth:`step` (the dynamics of
        :meth:`accel` are written out here because this is the simulator's hot loop).  If
        ``states`` is a list, ``(q1, q2, qd1, qd2)`` is appended to it after every step.
        """
        if self.brake_engaged:
            for _ in range(n):
                self._brake_step(h)
                if states is not None:
                    states.append((self.q1, self.q2, self.qd1, self.qd2))
            return
        p = self.model
        npc1 = -p.c1  # accel(): h = -c1 sin(q2) is (-c1) * sin(q2)
        pb1, pb2, pb3, pb4, b22 = p.b1, p.b2, p.b3, p.b4, p.b5
        d1, d2, g1, g2 = p.d1, p.d2, p.g1, p.g2
        fy = self.payload_force_n * self.payload_sign
        fv = self.friction.f_v
        fs = self.friction.f_s
        nfs = fs * -1  # f_s sgn(qdot) of accel() for sgn = +1, -1, 0, exactly
        zfs = fs * 0
        fyd2 = fy * d2  # accel(): fy * d2 * c12 is (fy * d2) * c12
        cos = math.cos
        sin = math.sin
        hh = 0.5 * h
        h6 = h / 6.0
        q1, q2, v1, v2 = self.q1, self.q2, self.qd1, self.qd2
        t = self.t
        record = states.append if states is not None else None
        for _ in range(n):
            # Each stage is accel() of eq. (58) written out with shared subexpressions; the
            # floating-point operations and their order are those of accel(), so the result is
            # bit-for-bit the same.  stage 1 at (q1, q2, v1, v2):
            c2 = cos(q2)
            hc = npc1 * sin(q2)
            b11 = pb1 + pb2 * c2
            b12 = pb3 + pb4 * c2
            c1 = cos(q1)
            c12 = cos(q1 + q2)
            hv = hc * v1 * v1
            gc = g2 * c12
            r1 = (tau1 + fy * (d1 * c1 + d2 * c12) - hv - hc * (v1 + v2) * v2
                  - fv * v1 - (fs if v1 > 0.0 else (nfs if v1 < 0.0 else zfs)) - g1 * c1 - gc)
            r2 = tau2 + fyd2 * c12 + hv - fv * v2 - (fs if v2 > 0.0 else (nfs if v2 < 0.0 else zfs)) - gc
            det = b11 * b22 - b12 * b12
            a1 = (b22 * r1 - b12 * r2) / det
            b1 = (b11 * r2 - b12 * r1) / det
            # stage 2
            k2q1 = v1 + hh * a1
            k2q2 = v2 + hh * b1
            x1 = q1 + hh * v1
            x2 = q2 + hh * v2
            c2 = cos(x2)
            hc = npc1 * sin(x2)
            b11 = pb1 + pb2 * c2
            b12 = pb3 + pb4 * c2
            c1 = cos(x1)
            c12 = cos(x1 + x2)
            hv = hc * k2q1 * k2q1
            gc = g2 * c12
            r1 = (tau1 + fy * (d1 * c1 + d2 * c12) - hv - hc * (k2q1 + k2q2) * k2q2
                  - fv * k2q1 - (fs if k2q1 > 0.0 else (nfs if k2q1 < 0.0 else zfs)) - g1 * c1 - gc)
            r2 = tau2 + fyd2 * c12 + hv - fv * k2q2 - (fs if k2q2 > 0.0 else (nfs if k2q2 < 0.0 else zfs)) - gc
            det = b11 * b22 - b12 * b12
            a2 = (b22 * r1 - b12 * r2) / det
            b2 = (b11 * r2 - b12 * r1) / det
            # stage 3
            k3q1 = v1 + hh * a2
            k3q2 = v2 + hh * b2
            x1 = q1 + hh * k2q1
            x2 = q2 + hh * k2q2
            c2 = cos(x2)
            hc = npc1 * sin(x2)
            b11 = pb1 + pb2 * c2
            b12 = pb3 + pb4 * c2
            c1 = cos(x1)
            c12 = cos(x1 + x2)
            hv = hc * k3q1 * k3q1
            gc = g2 * c12
            r1 = (tau1 + fy * (d1 * c1 + d2 * c12) - hv - hc * (k3q1 + k3q2) * k3q2
                  - fv * k3q1 - (fs if k3q1 > 0.0 else (nfs if k3q1 < 0.0 else zfs)) - g1 * c1 - gc)
            r2 = tau2 + fyd2 * c12 + hv - fv * k3q2 - (fs if k3q2 > 0.0 else (nfs if k3q2 < 0.0 else zfs)) - gc
            det = b11 * b22 - b12 * b12
            a3 = (b22 * r1 - b12 * r2) / det
            b3 = (b11 * r2 - b12 * r1) / det
            # stage 4
            k4q1 = v1 + h * a3
            k4q2 = v2 + h * b3
            x1 = q1 + h * k3q1
            x2 = q2 + h * k3q2
            c2 = cos(x2)
            hc = npc1 * sin(x2)
            b11 = pb1 + pb2 * c2
            b12 = pb3 + pb4 * c2
            c1 = cos(x1)
            c12 = cos(x1 + x2)
            hv = hc * k4q1 * k4q1
            gc = g2 * c12
            r1 = (tau1 + fy * (d1 * c1 + d2 * c12) - hv - hc * (k4q1 + k4q2) * k4q2
                  - fv * k4q1 - (fs if k4q1 > 0.0 else (nfs if k4q1 < 0.0 else zfs)) - g1 * c1 - gc)
            r2 = tau2 + fyd2 * c12 + hv - fv * k4q2 - (fs if k4q2 > 0.0 else (nfs if k4q2 < 0.0 else zfs)) - gc
            det = b11 * b22 - b12 * b12
            a4 = (b22 * r1 - b12 * r2) / det
            b4 = (b11 * r2 - b12 * r1) / det
            q1 = q1 + h6 * (v1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
            q2 = q2 + h6 * (v2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
            v1 = v1 + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            v2 = v2 + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            t += h
            if record is not None:
                record((q1, q2, v1, v2))
        self.q1, self.q2, self.qd1, self.qd2 = q1, q2, v1, v2
        self.t = t

    def _brake_step(self, h: float) -> None:
        dv = self.brake_decel * h
        v = self.qd1
        v_new = v - dv if v > dv else (v + dv if v < -dv else 0.0)
        self.q1 = self.q1 + 0.5 * (v + v_new) * h
        self.qd1 = v_new
        v = self.qd2
        v_new = v - dv if v > dv else (v + dv if v < -dv else 0.0)
        self.q2 = self.q2 + 0.5 * (v + v_new) * h
        self.qd2 = v_new
        self.t += h
