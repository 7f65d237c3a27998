"""A joint told to stop holds its position.

A bound message may give a joint a magnitude of 0 on either side: stop (docs/topics.md).
Algorithm 1 cannot take it: its bounds are positive (eq. 10, ``eta > eta_m > 0``), and below the
law's smallest manifold ``l_f = bound_margin + 1.02 eta_min`` it does not hold a bound (measured
on the Panda preset: a far set-point under a bound of 1e-3 rad/s drifts at 0.016 rad/s, and bounds
between 0.05 and 0.17 rad/s are exceeded; docs/separation.md).  A stopped joint therefore tracks
the position where it comes to rest from its velocity ``qdot`` at the stop at the deceleration
``a`` (``q + qdot |qdot| / (2 a)``, with ``a = eta_dot_max``, the rate at which the law may change
its manifold, eq. 11), under the bound ``l_f``: the tracking law, in charge whenever its demand is
under the bound, brings it to rest there without a jerk of torque, and holds it.  The hold ends once both of the joint's
bounds are back at ``l_f`` or above (a rising bound comes back no faster than ``eta_dot_max``);
until then the law runs on ``max(bound, l_f)``.

No ROS and no I/O; units rad, rad/s, rad/s^2.
"""

from __future__ import annotations

from typing import List, Optional, Sequence, Tuple


class StopHold:
    """Per joint, the position held while it is stopped.

    Args:
        floor_rad_s: ``l_f`` per joint (rad/s, > 0): the law's bound while a joint is held.
        deceleration: ``a`` per joint (rad/s^2, > 0) the rest position assumes.
    """

    def __init__(self, floor_rad_s: Sequence[float], deceleration: Sequence[float]) -> None:
        self.floor = tuple(float(f) for f in floor_rad_s)
        self.decel = tuple(float(a) for a in deceleration)
        if not all(f > 0.0 for f in self.floor) or len(self.decel) != len(self.floor) or \
                not all(a > 0.0 for a in self.decel):
            raise ValueError(f"stop-hold floor bounds and decelerations must be > 0 per joint, got "
                             f"{list(floor_rad_s)}, {list(deceleration)}")
        n = len(self.floor)
        self.held: List[Optional[float]] = [None] * n
        self.stops = 0  # stops begun so far (all joints)
        self._w = [0.0] * n
        self._b = [[0.0] * n for _ in range(4)]

    def apply(self, bounds: Tuple[Sequence[float], Sequence[float], Sequence[float], Sequence[float]],
              q: Sequence[float], qd: Sequence[float], w: Sequence[float]):
        """``(set-point, bounds)`` for the law from the effective ``bounds`` (upper, lower, their
        rates) at the state ``q``, ``qd`` and the set-point ``w``: both unchanged (the same objects) while
        no joint is held; else this object's own lists, a held joint at its held position with
        bounds ``max(bound, l_f)`` and rates 0."""
        up, lo, upd, lod = bounds
        held, floor = self.held, self.floor
        any_held = False
        for j in range(len(floor)):
            u, low, f = up[j], lo[j], floor[j]
            if held[j] is None:
                if u <= 0.0 or low <= 0.0:
                    v = qd[j]
                    held[j] = q[j] + v * abs(v) / (2.0 * self.decel[j])  # where it comes to rest
                    self.stops += 1
                    any_held = True
            elif u >= f and low >= f:
                held[j] = None
            else:
                any_held = True
        if not any_held:
            return w, bounds
        out_w = self._w
        bu, bl, bud, bld = self._b
        for j in range(len(floor)):
            h = held[j]
            if h is None:
                out_w[j], bu[j], bl[j], bud[j], bld[j] = w[j], up[j], lo[j], upd[j], lod[j]
            else:
                f = floor[j]
                out_w[j] = h
                bu[j] = up[j] if up[j] > f else f
                bl[j] = lo[j] if lo[j] > f else f
                bud[j] = bld[j] = 0.0
        return out_w, (bu, bl, bud, bld)

    def reset(self) -> None:
        """Hold nothing: the next stop is held from where the arm is then."""
        self.held = [None] * len(self.floor)

    def holding(self) -> Tuple[int, ...]:
        """The joints held now."""
        return tuple(j for j, h in enumerate(self.held) if h is not None)
