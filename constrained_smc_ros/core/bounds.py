"""Velocity bounds from several sources, merged into the bound the controller obeys.

Message layout (``std_msgs/Float64MultiArray.data``, joint order, rad/s, positive magnitudes):
``N`` values: one symmetric bound per joint; ``2N``: upper bounds then lower-bound magnitudes;
``4N``: upper, lower, then their time derivatives (rad/s^2); empty: clear the source.  A magnitude
of 0 is a stop: the joint holds its position (:mod:`constrained_smc_ros.core.stop_hold`).

The effective bound per joint and side is the minimum over the active sources and
``max_velocity``.  Its rate goes with it:

* a rate carried by the message is used as is;
* a message without rates gets a finite-difference estimate from the previous message of the
  same source, limited to ``+-eta_dot_max`` and reset to zero once the source has been quiet for
  twice its last interval (a held bound is constant);
* a rise of the effective bound is limited to ``rise_rate`` (rad/s^2, at most ``etadot_M``) so
  ``eta`` rises no faster than eq. (11) allows; a fall is passed through at once (the
  constraint law recovers from it in finite time, proof of Theorem III.4);
* a source silent for longer than its timeout (``0`` = never) counts as the smaller of
  ``fallback`` and its own last bound (a silent safety monitor must not unlock full speed, nor
  may a conservative fallback raise a tighter bound);
* a source that is *expected* (:meth:`BoundArbiter.expect`: named as required, or it has a
  publisher) and has not delivered its first valid message counts as ``fallback``, exactly as
  a timed-out source: a bound the controller has not heard yet is never "no bound".  An empty
  message (clear) is a valid first message;
* a falling bound that carries its rate (4N layout) is followed along that rate until the next
  message (first-order hold, conservative: only downward, at most to half its value;
  :func:`follow_bound`), so a late message never leaves the controller with a bound above the
  true one.

No ROS and no I/O in this module; times are seconds on any monotonic clock.
"""

from __future__ import annotations

import math
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple


class Bounds(NamedTuple):
    """The velocity bounds of every joint at one instant, in joint order, as positive magnitudes:
    joint ``j`` may move with ``-lower[j] < q_dot_j < upper[j]``."""

    upper: List[float]
    """upper bound ``l`` per joint, rad/s"""
    lower: List[float]
    """magnitude of the lower bound per joint, rad/s"""
    upper_dot: List[float]
    """time derivative of ``upper`` per joint, rad/s^2"""
    lower_dot: List[float]
    """time derivative of ``lower`` per joint, rad/s^2"""


class BoundMessage(NamedTuple):
    """A decoded bound message (:func:`parse_bounds`): the fields of :class:`Bounds`, with
    ``upper_dot`` and ``lower_dot`` ``None`` when the message carries no rates (N or 2N layout)."""

    upper: List[float]
    """rad/s per joint"""
    lower: List[float]
    """magnitude, rad/s per joint"""
    upper_dot: Optional[List[float]]
    """rad/s^2 per joint, or None"""
    lower_dot: Optional[List[float]]
    """rad/s^2 per joint, or None"""


_new_bounds = tuple.__new__  # Bounds(...) without the keyword-argument handling of NamedTuple.__new__


def _parse_2n(data: Sequence[float], n_joints: int) -> Optional[Tuple[List[float], Optional[List[float]]]]:
    """A bound message as ``(bounds, rates)``: the 2N magnitudes (upper then lower) and their 2N
    rates, or ``None`` when it carries none; ``None`` for clear.  Raises ``ValueError``."""
    n = len(data)
    if n == 0:
        return None
    m = 2 * n_joints
    if n not in (n_joints, m, 2 * m):
        raise ValueError(
            f"bound message has {n} values; expected 0, {n_joints}, {m} or {2 * m}"
        )
    values = list(map(float, data))
    if not math.isfinite(sum(values)):  # one test on the fast path; find the culprit only if needed
        for i, v in enumerate(values):
            if not math.isfinite(v):
                raise ValueError(f"bound message value {i} is not finite ({v})")
        raise ValueError("bound message values are too large (their sum overflows)")
    if n == n_joints:
        bounds, rates = values + values, None
    elif n == m:
        bounds, rates = values, None
    else:
        bounds, rates = values[:m], values[m:]
    if min(bounds) < 0.0:
        for i, v in enumerate(bounds):
            if v < 0.0:
                raise ValueError(f"bound magnitude {i} must be >= 0 rad/s (0 = stop), got {v}")
    return bounds, rates


def parse_bounds(data: Sequence[float], n_joints: int) -> Optional[BoundMessage]:
    """Decode a bound message; ``None`` means clear.  Raises ``ValueError`` with the reason."""
    parsed = _parse_2n(data, n_joints)
    if parsed is None:
        return None
    bounds, rates = parsed
    upper, lower = bounds[:n_joints], bounds[n_joints:]
    if rates is None:
        return BoundMessage(upper, lower, None, None)
    return BoundMessage(upper, lower, rates[:n_joints], rates[n_joints:])


def follow_bound(bound: float, rate: float, lag_s: float) -> float:
    """What a bound message of the 4N layout stands for ``lag_s`` seconds of measurement time
    after it was received (rad/s): a falling bound (``rate`` < 0, rad/s^2) is followed along its
    rate (first-order hold), never below half its value; a rising or constant bound is held, and
    so is any bound at ``lag_s <= 0``.

    The one place of this rule: :meth:`BoundArbiter.effective` applies it, and the manager's
    send-on-delta (:mod:`constrained_smc_ros.core.bound_sender`) models the controller with it."""
    if rate < 0.0 and lag_s > 0.0:
        return max(bound + rate * lag_s, 0.5 * bound)
    return bound


class _Source:
    __slots__ = ("name", "timeout_s", "bounds", "rates", "t_last", "t_prev", "estimated", "received", "t_data",
                 "expected")

    def __init__(self, name: str, timeout_s: float) -> None:
        self.name = name
        self.timeout_s = timeout_s
        self.bounds: Optional[List[float]] = None  # upper then lower, 2N
        self.rates: List[float] = []
        self.t_last = -math.inf
        self.t_prev = -math.inf
        self.estimated = False
        self.received = 0
        self.t_data = -math.inf
        self.expected = False


class BoundArbiter:
    """Merges bound sources into the per-joint :class:`Bounds` the controller obeys.

    Args:
        n_joints: number of joints.
        max_velocity: the always-active ceiling per joint (rad/s), > 0.
        eta_dot_max: ``etadot_M`` of eq. (11), caps estimated rates (rad/s^2).
        rise_rate: largest rise of the effective bound (rad/s^2); default ``eta_dot_max``.
        fallback: bound a timed-out source counts as (rad/s), > 0.
        sources: name -> timeout in s (0 = holds until replaced).
    """

    def __init__(
        self,
        n_joints: int,
        max_velocity: Sequence[float],
        eta_dot_max: float,
        sources: Dict[str, float],
        fallback: float,
        rise_rate: Optional[float] = None,
    ) -> None:
        if n_joints < 1:
            raise ValueError("n_joints must be >= 1")
        maxv = [float(v) for v in max_velocity]
        if len(maxv) != n_joints or not all(math.isfinite(v) and v > 0.0 for v in maxv):
            raise ValueError(f"max_velocity must be {n_joints} positive numbers, got {list(max_velocity)}")
        if not (math.isfinite(eta_dot_max) and eta_dot_max > 0.0):
            raise ValueError(f"eta_dot_max must be > 0, got {eta_dot_max!r}")
        if not (math.isfinite(fallback) and fallback > 0.0):
            raise ValueError(f"fallback velocity bound must be > 0, got {fallback!r}")
        if rise_rate is None:
            rise_rate = eta_dot_max
        if not (math.isfinite(rise_rate) and 0.0 < rise_rate <= eta_dot_max):
            raise ValueError(f"rise_rate must be in (0, eta_dot_max={eta_dot_max}], got {rise_rate!r}")
        for name, timeout in sources.items():
            if not (math.isfinite(timeout) and timeout >= 0.0):
                raise ValueError(f"timeout of bound source {name!r} must be >= 0 s, got {timeout!r}")
        self.n = n_joints
        self.ceiling = maxv + list(maxv)
        #: what each of the 2N ceilings is called in ``limiting`` (a node sets "urdf_limit" where
        #: the URDF's velocity limit is below ``max_velocity``)
        self.ceiling_names: List[str] = ["max_velocity"] * (2 * n_joints)
        self.eta_dot_max = float(eta_dot_max)
        self.rise_rate = float(rise_rate)
        self.fallback = float(fallback)
        self.sources = {name: _Source(name, float(t)) for name, t in sources.items()}
        self._out: Optional[List[float]] = None
        self._t_out = 0.0
        self.rejected = {name: 0 for name in sources}
        self._who: List[str] = ["max_velocity"] * (2 * n_joints)  # who sets each bound (see limiting)
        self._rising = 0  # bit i: bound i was limited by the rise rate

    def update(self, name: str, t_s: float, data: Sequence[float], data_time: Optional[float] = None) -> None:
        """Take a message of source ``name`` received at ``t_s``; bad messages raise ``ValueError``
        (and are counted) and leave the source's last valid bound in place.

        ``data_time`` is the time of the newest measurement at reception (e.g. the joint-state
        stamp); a falling bound is followed along its rate by the advance of that clock, so a
        pause of the whole machine (which stops the measurements too) does not lower it."""
        src = self.sources[name]
        try:
            parsed = _parse_2n(data, self.n)
        except ValueError:
            self.rejected[name] += 1
            raise
        src.received += 1
        if parsed is None:
            src.bounds = None
            src.rates = []
            src.t_last = t_s
            src.t_prev = -math.inf
            return
        new, rates = parsed
        if rates is not None:
            src.rates = rates
            src.estimated = False
        elif src.bounds is not None and t_s > src.t_last:
            dt = t_s - src.t_last
            cap = self.eta_dot_max
            src.rates = [max(-cap, min(cap, (a - b) / dt)) for a, b in zip(new, src.bounds)]
            src.estimated = True
        else:
            src.rates = [0.0] * (2 * self.n)
            src.estimated = True
        src.bounds = new
        src.t_prev = src.t_last
        src.t_last = t_s
        # no measurement yet: nan, so that the bound is not extrapolated against it
        src.t_data = t_s if data_time is None else (data_time if math.isfinite(data_time) else math.nan)

    def set_state_bounds(self, name: str, t_s: float, bounds: List[float], rates: List[float]) -> None:
        """Source ``name`` is a law of the state (the position limits): its 2N bounds (upper then
        lower, rad/s, inf = none on that side) and their 2N rates (rad/s^2), computed at ``t_s``
        from the state the step runs on.  They are used as given, never estimated or followed
        along their rate; the lists are read, not copied, by the next :meth:`effective`."""
        src = self.sources[name]
        src.bounds = bounds
        src.rates = rates
        src.estimated = False
        src.received += 1
        src.t_prev = src.t_last
        src.t_last = t_s
        src.t_data = math.nan  # never extrapolated: the bound is of the state itself

    def expect(self, name: str, expected: bool) -> None:
        """Mark source ``name`` as expected (required by configuration, or it has a publisher):
        until its first valid message it counts as ``fallback``."""
        self.sources[name].expected = bool(expected)

    def waiting(self, name: str) -> bool:
        """True while source ``name`` is expected and has delivered no valid message yet."""
        src = self.sources[name]
        return src.expected and src.received == 0

    def age_s(self, name: str, t_s: float) -> float:
        """Seconds since the source's last message (inf if none)."""
        return t_s - self.sources[name].t_last

    def timed_out(self, name: str, t_s: float) -> bool:
        """True if the source has bounds and has been silent longer than its timeout."""
        src = self.sources[name]
        return src.bounds is not None and src.timeout_s > 0.0 and t_s - src.t_last > src.timeout_s

    @property
    def limiting(self) -> List[str]:
        """Name of what sets each of the 2N effective bounds of the last :meth:`effective`:
        ``max_velocity`` (or a ceiling name), a source's name, ``"<source> (waiting)"`` or
        ``"<source> (timed out)"``, with ``" (rising)"`` where the rise limit held it back."""
        r = self._rising
        return [w + " (rising)" if r >> i & 1 else w for i, w in enumerate(self._who)]

    def effective(self, t_s: float, data_time: Optional[float] = None) -> Bounds:
        """The bounds to obey at ``t_s``, per joint: :class:`Bounds` ``(upper, lower, upper_dot, lower_dot)``.

        ``data_time``: the newest measurement's time, on the clock given to :meth:`update`."""
        m = 2 * self.n
        target = list(self.ceiling)
        rate = [0.0] * m
        limiting = list(self.ceiling_names)
        fallback = self.fallback
        for src in self.sources.values():
            if src.bounds is None:
                if src.expected and src.received == 0:  # expected, never heard: its fallback
                    for i in range(m):
                        if fallback < target[i]:
                            target[i] = fallback
                            rate[i] = 0.0
                            limiting[i] = src.name + " (waiting)"
                continue
            age = t_s - src.t_last
            if src.timeout_s > 0.0 and age > src.timeout_s:
                for i in range(m):
                    # a silent source never raises the bound: min of its last value and the fallback
                    b = min(self.fallback, src.bounds[i])
                    if b < target[i]:
                        target[i] = b
                        rate[i] = 0.0
                        limiting[i] = src.name + " (timed out)"
                continue
            hold = src.estimated and src.t_prev > -math.inf and age > 2.0 * (src.t_last - src.t_prev)
            lag = (t_s if data_time is None else data_time) - src.t_data
            predict = not src.estimated and lag > 0.0
            for i in range(m):
                b = src.bounds[i]
                if predict and src.rates[i] < 0.0:  # a falling bound whose message is late
                    b = follow_bound(b, src.rates[i], lag)
                if b < target[i]:
                    target[i] = b
                    rate[i] = 0.0 if hold else src.rates[i]
                    limiting[i] = src.name
        out = self._out
        rising = 0
        if out is not None:
            dt = max(0.0, t_s - self._t_out)
            step = self.rise_rate * dt
            for i in range(m):
                if target[i] > out[i] + step:  # limit the rise (eq. 11)
                    target[i] = out[i] + step
                    rate[i] = self.rise_rate
                    rising |= 1 << i
        self._out = target
        self._t_out = t_s
        self._who = limiting  # names only; `limiting` adds " (rising)" when read
        self._rising = rising
        n = self.n
        return _new_bounds(Bounds, (target[:n], target[n:], rate[:n], rate[n:]))
