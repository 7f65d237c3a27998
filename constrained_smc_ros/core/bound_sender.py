"""Send-on-delta of the funnel bound (``velocity_bounds``): a message only when the controller's
view of the bound would otherwise be unsafe, too conservative or stale.

The receiver.  The controller's :class:`~constrained_smc_ros.core.bounds.BoundArbiter` follows a 4N
message (bounds and rates) between messages by the rule of :func:`~constrained_smc_ros.core.bounds.follow_bound`:
a falling bound along its rate by the advance of the joint-state stamps since the message was
taken, never below half its value; a rising one held.  The message is taken while the
controller's newest state is at most ``latency_s`` newer than the state it was computed from
(stamp ``s_k``), so at any later state ``s`` the controller obeys at most

    ``model(s) = follow_bound(b, r, s - (s_k + latency_s))``

(``follow_bound`` does not rise as the lag grows, so an earlier reception only lowers the
controller's value; its other sources, its ``max_velocity`` ceiling, its rise limit and its
timeout fallback only lower it too).  That is what :class:`BoundSender` compares with the true
bound ``l(s)`` at every joint state.

What is sent (:meth:`BoundSender.update`).  The funnel is quadratic in the joint error, so in
time it is concave while a joint accelerates toward its set-point faster than ``q_dot^2 / e``
(the start of every segment): there its tangent runs above it, and a message carrying the
analytic rate ``l_dot`` would leave the controller above the truth within milliseconds.  A
message therefore carries the chord of the funnel's second-order expansion over the heartbeat
``H`` instead of its tangent, and is shifted down by what the truth can fall during the
reception allowance:

    ``r = l_dot + min(0, l_ddot) H / 2``,   ``b = l + min(0, r) latency_s - GUARD_RAD_S``

(``r`` no steeper than ``-MAX_CHORD_RATE_RAD_S2`` unless ``l_dot`` is.)

With ``l(s_k + t) >= l + l_dot t + min(0, l_ddot) t^2 / 2`` this keeps ``model <= l - GUARD_RAD_S``
for ``t`` up to ``H``: on ``[0, latency_s]`` the model is the constant ``b``, below ``l`` and below
``l(s_k + latency_s)``; afterwards it falls at ``r``, at or below the chord.  Where the funnel is
convex in time (a joint riding its bound, decelerating toward its set-point) the chord is the
tangent and the estimate stays below the truth by itself.

When a message is sent, at a joint state of stamp ``s`` with the funnel ``l``, ``l_dot``,
``l_ddot`` (``l_ddot`` from the measured joint acceleration, the difference of the last two
velocities):

* ``first``: no message yet; ``start``: the motion is about to start (the manager sends the bound
  right before the first set-point, so that the controller does not start on its fallback while
  it waits for a heartbeat); ``target``: the active waypoint changed (the funnel jumps);
  ``stamp``: the stamp went backwards (a restarted robot); these are forced;
* ``unsafe``: the model could come within ``GUARD_RAD_S / 2`` of the truth before the next
  state's message can take effect, ``h = (s - s_prev) + latency_s`` from now; the truth over ``h``
  is bounded below by its concave second-order expansion and the model is piecewise linear, so
  the smallest gap over ``[s, s + h]`` is at the ends or at the model's kinks, which are
  all evaluated;
* ``conservative``: the model is more than ``tolerance_rad_s`` below the truth (it costs speed);
* ``heartbeat``: ``heartbeat_s`` of stamps or of wall time since the last message, well inside
  the controller's ``velocity_bounds_timeout`` (0.1 s), after which it would fall back;
* ``every_state``: send-on-delta is off (:class:`FunnelStream` with ``enabled=False``): the
  analytic funnel and its rate at every state.

What this does not cover: a message that reaches the controller later than ``latency_s`` of
stamps after its state (the manager starved for longer) is followed from a later stamp, above
the model by ``|r|`` times the excess lag, as every message of the every-state stream is;
a curvature that changes within one period more than the guard absorbs; and so the first
milliseconds of a motion from rest, where no acceleration is known until the first moving state
(above the truth by ``|l_ddot| ((lag + 1) T)^2 / 2`` minus the guard, T the period, while
``|qdot|`` is still far below ``l``).  Noisy velocities (a real robot's) make the measured
acceleration noisy: the chord then falls more steeply than needed (more conservative, more
``conservative`` messages; no steeper than eq. (11)'s rate).

No ROS and no I/O in this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

from constrained_smc_ros.core.bounds import follow_bound
from constrained_smc_ros.core.sequencers import AnyWaypoint, Sequencer

#: what a sent message is placed below the truth (rad/s); the ``unsafe`` test fires at half of it,
#: so the rest absorbs the error of the truth's second-order expansion over one period
GUARD_RAD_S = 2e-5
#: the chord never falls faster than this (rad/s^2) unless the funnel itself does: ``etadot_M`` of
#: eq. (11) in the paper's parameters (the controller's ``eta_dot_max``), so that a message never
#: asks more of the constraint law than the funnel or eq. (11) does (a noisy acceleration would);
#: where the cap holds the chord covers less than the heartbeat and ``unsafe`` sends sooner
MAX_CHORD_RATE_RAD_S2 = 6.0
#: a heartbeat is due this much before ``heartbeat_s`` (s): stamps of whole periods, summed in
#: floating point, reach it at the state they should
HEARTBEAT_SLACK_S = 1e-6
#: the reasons a message is sent (keys of :attr:`BoundSender.sent`)
REASONS = ("first", "start", "target", "stamp", "heartbeat", "unsafe", "conservative", "every_state")


@dataclass(frozen=True)
class SendOnDeltaParams:
    """When to send (module docstring).  ``heartbeat_s``: longest time between messages (s, stamps
    or wall clock), also the horizon of the chord; ``tolerance_rad_s``: how far below the truth
    the controller's view may fall; ``latency_s``: the largest advance of the controller's
    joint-state stamps between the state a message is computed from and its reception."""

    heartbeat_s: float = 0.02
    tolerance_rad_s: float = 0.002
    latency_s: float = 0.001

    def __post_init__(self) -> None:
        for name in ("heartbeat_s", "tolerance_rad_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if not (math.isfinite(self.latency_s) and 0.0 <= self.latency_s < self.heartbeat_s):
            raise ValueError(f"latency_s must be >= 0 and below heartbeat_s ({self.heartbeat_s!r} s), "
                             f"got {self.latency_s!r}")
        if self.tolerance_rad_s <= GUARD_RAD_S:
            raise ValueError(f"tolerance_rad_s must be above the guard {GUARD_RAD_S} rad/s, "
                             f"got {self.tolerance_rad_s!r}")


class BoundSender:
    """Decides at every state whether to send the bounds, and what (module docstring).

    Works on any number of bound values (rad/s, positive), each with its rate (rad/s^2) and
    second derivative (rad/s^3); the caller maps them to a message layout."""

    def __init__(self, params: SendOnDeltaParams) -> None:
        self.params = params
        #: messages sent, per reason (:data:`REASONS`)
        self.sent: Dict[str, int] = {r: 0 for r in REASONS}
        self._b: Optional[List[float]] = None  # the last message: bounds, rates
        self._r: List[float] = []
        self._t_hold = 0.0  # stamp from which the receiver may follow it (s_k + latency_s)
        self._t_sent = 0.0  # its state's stamp (s) and the wall time it was sent (s)
        self._wall_sent = 0.0
        self._t_prev = math.nan  # stamp of the previous state

    @property
    def total(self) -> int:
        """Messages sent so far."""
        return sum(self.sent.values())

    def model(self, i: int, stamp_s: float) -> float:
        """The largest bound ``i`` (rad/s) the receiver can obey at a state of stamp ``stamp_s``
        from the last message (nan before the first)."""
        if self._b is None:
            return math.nan
        return follow_bound(self._b[i], self._r[i], stamp_s - self._t_hold)

    def update(self, stamp_s: float, wall_s: float, bounds: Sequence[float], rates: Sequence[float],
               curvatures: Sequence[float], force: Optional[str] = None
               ) -> Optional[Tuple[List[float], List[float]]]:
        """One state: the true bounds (rad/s), their rates (rad/s^2) and second derivatives
        (rad/s^3) at stamp ``stamp_s``; ``wall_s`` a monotonic wall clock (s).  Returns the
        bounds and rates to send, or None.  ``force``: send for this reason (of :data:`REASONS`)."""
        p = self.params
        reason = force
        if reason is None:
            if self._b is None or len(self._b) != len(bounds):
                reason = "first"
            elif stamp_s < self._t_sent:
                reason = "stamp"
            elif (stamp_s - self._t_sent >= p.heartbeat_s - HEARTBEAT_SLACK_S
                  or wall_s - self._wall_sent >= p.heartbeat_s - HEARTBEAT_SLACK_S):
                reason = "heartbeat"
            else:
                advance = stamp_s - self._t_prev if stamp_s > self._t_prev else 0.0
                reason = self._check(stamp_s, advance + p.latency_s, bounds, rates, curvatures)
        self._t_prev = stamp_s
        if reason is None:
            return None
        self.sent[reason] += 1
        return self._message(stamp_s, wall_s, bounds, rates, curvatures)

    def _check(self, s: float, h: float, bounds: Sequence[float], rates: Sequence[float],
               curvatures: Sequence[float]) -> Optional[str]:
        """``unsafe``, ``conservative`` or None (module docstring).  The gap between the truth's
        concave lower bound and the piecewise-linear model is smallest at the ends of
        ``[s, s + h]`` or at a kink of the model inside: where it starts to fall (``t_hold``) and
        where it reaches half its value."""
        threshold = 0.5 * GUARD_RAD_S
        t_hold = self._t_hold
        lag = s - t_hold
        conservative = False
        mb, mr = self._b, self._r
        for i in range(len(bounds)):
            lb, ld, c = bounds[i], rates[i], curvatures[i]
            b, r = mb[i], mr[i]  # type: ignore[index]
            gap = lb - follow_bound(b, r, lag)
            half_c = 0.5 * c if c < 0.0 else 0.0
            if gap < threshold or lb + (ld + half_c * h) * h - follow_bound(b, r, lag + h) < threshold:
                return "unsafe"
            if r < 0.0:
                for tau in (-lag, -lag - 0.5 * b / r):
                    if 0.0 < tau < h and lb + (ld + half_c * tau) * tau - follow_bound(b, r, lag + tau) < threshold:
                        return "unsafe"
            if gap > self.params.tolerance_rad_s:
                conservative = True
        return "conservative" if conservative else None

    def _message(self, s: float, wall_s: float, bounds: Sequence[float], rates: Sequence[float],
                 curvatures: Sequence[float]) -> Tuple[List[float], List[float]]:
        """The chord over the heartbeat, shifted by the reception allowance (module docstring);
        becomes the receiver model."""
        horizon = self.params.heartbeat_s
        latency = self.params.latency_s
        out_b: List[float] = []
        out_r: List[float] = []
        for lb, ld, c in zip(bounds, rates, curvatures):
            r = ld
            if c < 0.0:
                r += 0.5 * c * horizon
                if r < -MAX_CHORD_RATE_RAD_S2 and r < ld:
                    r = ld if ld < -MAX_CHORD_RATE_RAD_S2 else -MAX_CHORD_RATE_RAD_S2
            b = lb + (r * latency if r < 0.0 else 0.0) - GUARD_RAD_S
            out_b.append(b if b > 0.5 * lb else 0.5 * lb)  # a valid (positive) bound in any case
            out_r.append(r)
        self._b, self._r = out_b, out_r
        self._t_hold = s + latency
        self._t_sent = s
        self._wall_sent = wall_s
        return list(out_b), list(out_r)


class FunnelStream:
    """The funnel of eq. (61) toward the sequencer's active goal as a ``velocity_bounds`` stream:
    :meth:`on_state` gives, per joint state, the 4N message data (upper, lower, their rates; the
    funnel is symmetric) or None when nothing needs to be sent.

    ``enabled`` False: the analytic funnel and its rate at every state (for comparison)."""

    def __init__(self, seq: Sequencer, params: SendOnDeltaParams, enabled: bool = True) -> None:
        self.seq = seq
        self.enabled = enabled
        self.sender = BoundSender(params)
        self._target: Optional[AnyWaypoint] = None
        self._t_prev = math.nan
        self._qd_prev: List[float] = []
        self._qdd: List[float] = []

    @property
    def sent(self) -> Dict[str, int]:
        """Messages sent, per reason."""
        return self.sender.sent

    def acceleration(self, stamp_s: float, q_dot: Sequence[float]) -> List[float]:
        """The joint accelerations (rad/s^2): the difference of the last two velocities over
        their stamps (kept at a repeated stamp, zero at the first state or after the stamps went
        backwards)."""
        if self._qd_prev and stamp_s > self._t_prev:
            dt = stamp_s - self._t_prev
            self._qdd = [(v - u) / dt for v, u in zip(q_dot, self._qd_prev)]
        elif not self._qd_prev or stamp_s < self._t_prev:
            self._qdd = [0.0] * len(q_dot)
        self._t_prev = stamp_s
        self._qd_prev = list(q_dot)
        return self._qdd

    def on_state(self, stamp_s: float, wall_s: float, q: Sequence[float], q_dot: Sequence[float],
                 force: Optional[str] = None) -> Optional[List[float]]:
        """The message data to publish for this joint state (positions rad, velocities rad/s,
        stamp and monotonic wall time s), or None; ``force``: send, for this reason (of
        :data:`REASONS`; a state may be given again for it)."""
        seq = self.seq
        if not self.enabled:
            bounds, rates = seq.funnel(q, q_dot)  # eq. (61), analytic rate
            self.sender.sent["every_state"] += 1
            return bounds + bounds + rates + rates
        bounds, rates, curvatures = seq.funnel_curved(q, q_dot, self.acceleration(stamp_s, q_dot))
        target = seq.target
        if force is None and self._target is not None and target is not self._target:
            force = "target"
        self._target = target
        out = self.sender.update(stamp_s, wall_s, bounds, rates, curvatures, force)
        if out is None:
            return None
        b, r = out
        return b + b + r + r
