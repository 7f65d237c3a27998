"""Joint position limits as velocity bounds that close toward each limit (docs/position_limits.md).

For a joint with the range ``[q_min, q_max]`` (rad) and the position margin ``m`` (rad) the stop
points are ``s_hi = q_max - m`` and ``s_lo = q_min + m``.  With ``d`` the distance to the stop
point ahead, the bound on the velocity toward it is

    l(d) = sqrt(l_f^2 + 2 a d)   for d > 0,   l_f for d <= 0,

the speed from which a constant deceleration ``a`` (rad/s^2) arrives at the stop point at ``l_f``
(rad/s).  Its time derivative from the joint velocity ``qdot`` is ``dl/dt = -a qdot / l`` for the
upper side (``d = s_hi - q``) and ``+a qdot / l`` for the lower side (``d = q - s_lo``), 0 beyond
the stop point.  While the joint obeys the bound on the side it moves to (``|qdot| < l``), the
rate is at most ``a`` in magnitude: ``a <= etadot_M`` keeps eq. (11).

``l_f = margin_v + eta_floor`` per joint (the bound margin of eq. 66 plus the law's lowest
manifold, ``1.02 eta_m``, eq. 10): at the stop point the manifold sits at the slowest speed the
law admits with its full margin.  Algorithm 1's bounds are positive, so this bound alone lets a
joint creep on at no more than ``l_f`` past a stop point; the set-point is clamped to
``[s_lo, s_hi]`` (:meth:`PositionLimitBounds.clamp`), so the tracking law, in charge whenever its
demand is under the bound, holds the joint there.  A joint outside its range keeps the creep bound
``l_f`` outward and a bound of ``sqrt(l_f^2 + 2 a (distance through the range))`` inward.

No ROS and no I/O; units rad, rad/s, rad/s^2.
"""

from __future__ import annotations

import math
from typing import List, Optional, Sequence, Tuple

from constrained_smc_ros.core.checks import positive

INF = math.inf


class PositionRange:
    """The position range of each joint, its stop points ``margin_rad`` inside, and the checks of
    inputs against them.

    Args:
        names: joint names, in the controller's order (for messages).
        lower, upper: the range per joint (rad); ``-inf``/``inf`` where the joint has none.
        margin_rad: distance of the stop points inside the range (rad), >= 0.
    """

    def __init__(self, names: Sequence[str], lower: Sequence[float], upper: Sequence[float],
                 margin_rad: float) -> None:
        n = len(names)
        if not (len(lower) == len(upper) == n):
            raise ValueError(f"position limits need {n} values per joint list")
        if not (math.isfinite(margin_rad) and margin_rad >= 0.0):
            raise ValueError(f"position limit margin must be >= 0 rad, got {margin_rad!r}")
        self.names = list(names)
        self.lower = tuple(float(x) for x in lower)
        self.upper = tuple(float(x) for x in upper)
        self.margin = float(margin_rad)
        for name, lo, hi in zip(names, self.lower, self.upper):
            if math.isnan(lo) or math.isnan(hi) or lo == INF or hi == -INF:
                raise ValueError(f"joint {name}: position range [{lo}, {hi}] is not a range")
            if math.isfinite(lo) and math.isfinite(hi) and hi - lo <= 2.0 * self.margin:
                raise ValueError(f"joint {name}: position range [{lo:.6g}, {hi:.6g}] rad is not wider than twice "
                                 f"the margin {self.margin:g} rad")
        self.stop_lo = tuple(lo + self.margin for lo in self.lower)  # -inf stays -inf
        self.stop_hi = tuple(hi - self.margin for hi in self.upper)
        self.limited = tuple(j for j in range(n) if math.isfinite(self.lower[j]) or math.isfinite(self.upper[j]))
        self.clamps = [0] * n  # set-points clamped, per joint

    @property
    def active(self) -> bool:
        """Whether any joint has a finite limit."""
        return bool(self.limited)

    def clamp(self, w: List[float]) -> List[int]:
        """Clamp the set-point ``w`` (rad, in place) to ``[s_lo, s_hi]`` per joint; the joints
        clamped (each counted in :attr:`clamps`)."""
        out = []
        for j in self.limited:
            x = w[j]
            if x > self.stop_hi[j]:
                w[j] = self.stop_hi[j]
            elif x < self.stop_lo[j]:
                w[j] = self.stop_lo[j]
            else:
                continue
            self.clamps[j] += 1
            out.append(j)
        return out

    def outside(self, q: Sequence[float]) -> Optional[Tuple[int, float]]:
        """The first joint of ``q`` (rad) outside ``[s_lo, s_hi]`` and its value, or None."""
        for j in self.limited:
            if not (self.stop_lo[j] <= q[j] <= self.stop_hi[j]):
                return j, float(q[j])
        return None

    def range_text(self, j: int) -> str:
        """``[lo, hi] rad (margin m rad)`` of joint ``j``."""
        return f"[{self.lower[j]:.6g}, {self.upper[j]:.6g}] rad less the margin {self.margin:g} rad"

    def check_waypoints(self, waypoints: Sequence[Tuple[str, Sequence[float]]]) -> None:
        """``ValueError`` naming the first waypoint, joint, value and range for a position outside
        ``[s_lo, s_hi]``; ``waypoints`` as ``(name, q)`` pairs, q in joint order (rad)."""
        for name, q in waypoints:
            bad = self.outside(q)
            if bad is not None:
                j, x = bad
                raise ValueError(f"waypoint {name}: {self.names[j]} = {x:.6g} rad is outside its range "
                                 f"{self.range_text(j)}")

    def margins(self, q: Sequence[float]) -> List[float]:
        """Distance of each joint of ``q`` to the nearer of its limits (rad; inf without limits,
        negative past one)."""
        return [min(x - lo, hi - x) for x, lo, hi in zip(q, self.lower, self.upper)]


class PositionLimitBounds(PositionRange):
    """:class:`PositionRange` with the bound of each limited joint (module docstring).

    Args:
        names, lower, upper, margin_rad: as :class:`PositionRange`.
        deceleration: ``a`` per joint (rad/s^2), > 0.
        floor_rad_s: ``l_f`` per joint (rad/s), > 0.
    """

    def __init__(self, names: Sequence[str], lower: Sequence[float], upper: Sequence[float], margin_rad: float,
                 deceleration: Sequence[float], floor_rad_s: Sequence[float]) -> None:
        super().__init__(names, lower, upper, margin_rad)
        n = len(names)
        if not (len(deceleration) == len(floor_rad_s) == n):
            raise ValueError(f"position limits need {n} decelerations and floor bounds")
        self.a = tuple(positive(f"joint {name}: position limit deceleration (rad/s^2)", a)
                       for name, a in zip(names, deceleration))
        self.floor = tuple(positive(f"joint {name}: position limit floor bound (rad/s)", f)
                           for name, f in zip(names, floor_rad_s))
        self.two_a = tuple(2.0 * a for a in self.a)
        self.floor_sq = tuple(f * f for f in self.floor)
        n2 = 2 * n
        self._bounds = [INF] * n2  # upper then lower, rad/s
        self._rates = [0.0] * n2  # their time derivatives, rad/s^2

    def bounds(self, q: Sequence[float], qd: Sequence[float]) -> Tuple[List[float], List[float]]:
        """``(bounds, rates)``: the 2N bounds (upper then lower magnitudes, rad/s; inf where a
        joint has no limit on that side) and their 2N time derivatives (rad/s^2) at ``q``, ``qd``.
        The two lists are this object's own, overwritten by the next call."""
        b, r = self._bounds, self._rates
        n = len(self.lower)
        sqrt = math.sqrt
        for j in self.limited:
            x, v = q[j], qd[j]
            hi = self.stop_hi[j]
            if hi < INF:
                d = hi - x
                if d > 0.0:
                    lu = sqrt(self.floor_sq[j] + self.two_a[j] * d)
                    b[j], r[j] = lu, -self.a[j] * v / lu
                else:
                    b[j], r[j] = self.floor[j], 0.0
            lo = self.stop_lo[j]
            if lo > -INF:
                d = x - lo
                k = n + j
                if d > 0.0:
                    ll = sqrt(self.floor_sq[j] + self.two_a[j] * d)
                    b[k], r[k] = ll, self.a[j] * v / ll
                else:
                    b[k], r[k] = self.floor[j], 0.0
        return b, r


def law_floor(margin_rad_s: Sequence[float], eta_min_rad_s: Sequence[float]) -> List[float]:
    """``l_f = margin_v + 1.02 eta_m`` per joint (rad/s): eq. (66)'s margin over the law's lowest
    manifold (eq. 10, :class:`~constrained_smc_ros.core.controller.ConstrainedController`)."""
    return [m + 1.02 * e for m, e in zip(margin_rad_s, eta_min_rad_s)]


def decelerations(requested: float, eta_dot_max: Sequence[float]) -> List[float]:
    """``a`` per joint (rad/s^2): ``requested`` where > 0, else ``etadot_M`` of the joint; a value
    above ``etadot_M`` is refused (the bound's rate would leave eq. 11)."""
    out = []
    for e in eta_dot_max:
        a = e if requested <= 0.0 else requested
        if a > e:
            raise ValueError(f"position_limits.deceleration {requested:g} rad/s^2 exceeds eta_dot_max {e:g} "
                             f"rad/s^2 (eq. 11 bounds the rate of a bound)")
        out.append(a)
    return out
