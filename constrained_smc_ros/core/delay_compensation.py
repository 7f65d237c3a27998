"""Actuation-delay compensation: the state at the moment a torque will act, predicted from the model.

A real drive applies a torque that was computed from a state sampled some time before: the
state's age when the controller runs (transport, scheduling) plus the actuation delay from the
controller's send to the torque acting (fieldbus, drive).  Algorithm 1 assumes neither; with the
paper's 4 deg/s margin (``l - eta``, eq. 66) the loop tolerates about one period of it
(``docs/timing.md``).  :class:`StatePredictor` removes most of it: it integrates the NOMINAL
forward dynamics (:meth:`RobotModel.forward_dynamics`, eq. 62 solved for ``qddot``) from the
sampled state over the torques still in flight, to the instant the next command takes effect,
and the controller runs Algorithm 1 (and computed torque) on that predicted state.

Timing model (all times in seconds on the controller's clock):

* a command sent at ``t_send`` (:meth:`StatePredictor.record`) acts on the plant from
  ``t_send + actuation_delay_s`` until the next command acts (piecewise constant torque);
* a state sampled at ``t_state`` and used at ``t_now`` (:meth:`StatePredictor.predict`) is
  predicted to ``t_now + actuation_delay_s``: the horizon is ``(t_now - t_state) + actuation_delay_s``.

Decisions (``docs/timing.md`` has the reasons):

* The horizon never exceeds ``max_horizon_s`` (it is clipped there and counted in
  ``clipped_horizon_count``).
* A negative age (the state's clock ahead of the controller's) counts as 0:
  the state is taken as of ``t_now`` (``negative_age_count``).
* An age above ``max_horizon_s`` is not usable (a simulator that stamps simulated time while
  its world was paused, unsynchronised clocks): the state is taken as of ``t_now`` and the
  prediction covers ``actuation_delay_s`` only (``stale_age_count``).
* Before the first recorded command takes effect (start-up, or after :meth:`reset`) the torque
  on the plant is unknown; the predictor assumes the drive holds the arm, the gravity-holding
  torque ``g(q)`` of the sampled state, which predicts no motion for an arm at rest (the
  simulators hold it with their brake until the first command).
* A horizon of 0 (no delay configured and a fresh state: the paper's lock-step scenario)
  returns the given ``q``, ``qd`` objects themselves, without any arithmetic.

Jitter: with a delay anywhere in ``[D, D + J]`` configure ``actuation_delay_s = D + J``; the
switches in flight then happen up to ``J`` earlier than predicted and the predicted velocity is
off by about ``J`` times the acceleration's changes over the horizon, which the constraint law's
small accelerations near its manifold keep well inside the margin (``docs/theory.md``, "Delay,
prediction and jitter"; the measurements: ``docs/studies/delay_compensation.md``).

No ROS and no I/O in this module.  Units: rad (m), rad/s, rad/s^2, N m (N), s.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence, Tuple

from constrained_smc_ros.models import RobotModel

#: two times closer than this (s) are the same instant (float rounding of ``k * period + delay``)
TIME_TOLERANCE_S = 1e-9
#: default bound on the prediction horizon (s)
DEFAULT_MAX_HORIZON_S = 0.02
#: how many recent state ages :meth:`StatePredictor.age_stats` summarises
DEFAULT_AGE_WINDOW = 1000


def _check(name: str, value: float, positive: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of seconds, got {value!r}") from None
    if not math.isfinite(v) or (v <= 0.0 if positive else v < 0.0):
        raise ValueError(f"{name} must be a finite time {'> 0' if positive else '>= 0'} s, got {value!r}")
    return v


class StatePredictor:
    """Predicts a sampled joint state to the instant the next torque command takes effect.

    Args:
        model: the controller's nominal model (its joint order is the command order).
        actuation_delay_s: from a command's send to its effect on the plant, s (>= 0): the
            configured upper estimate of the delay.
        max_horizon_s: bound on the prediction horizon, s (> 0, >= ``actuation_delay_s``).
        step_s: largest RK4 step, s (> 0); at most the control period (e.g. ``1 / rate_hz``).
        age_window: how many recent state ages :meth:`age_stats` summarises (>= 1).

    Raises:
        ValueError: a bad argument, named in the message.

    Attributes (for diagnostics; read-only for the caller):
        predict_count: calls of :meth:`predict`.
        negative_age_count: states whose age was negative (taken as 0).
        stale_age_count: states whose age exceeded ``max_horizon_s`` (predicted over the
            actuation delay only).
        clipped_horizon_count: horizons clipped to ``max_horizon_s``.
        last_age_s: the age ``t_now - t_state`` of the last state, as given (s).
        last_horizon_s: the horizon the last prediction used (s).
    """

    def __init__(self, model: RobotModel, actuation_delay_s: float, max_horizon_s: float = DEFAULT_MAX_HORIZON_S,
                 step_s: float = 1e-3, age_window: int = DEFAULT_AGE_WINDOW) -> None:
        if not isinstance(model, RobotModel):
            raise ValueError(f"model must be a RobotModel, got {type(model).__name__}")
        self.model = model
        self.n_joints = n = model.nv
        self.actuation_delay_s = _check("actuation_delay_s", actuation_delay_s, positive=False)
        self.max_horizon_s = _check("max_horizon_s", max_horizon_s, positive=True)
        if self.actuation_delay_s > self.max_horizon_s:
            raise ValueError(f"actuation_delay_s ({actuation_delay_s!r} s) must not exceed max_horizon_s "
                             f"({max_horizon_s!r} s)")
        self.step_s = _check("step_s", step_s, positive=True)
        if isinstance(age_window, bool) or not isinstance(age_window, int) or age_window < 1:
            raise ValueError(f"age_window must be an integer >= 1, got {age_window!r}")
        # commands in flight: a ring of effect times (s) and torques (N m), oldest at _head
        cap = 8
        self._eff = [0.0] * cap
        self._tau = [[0.0] * n for _ in range(cap)]
        self._head = 0
        self._count = 0
        # the state being integrated and the RK4 scratch (reused: no allocation per step)
        self._q = [0.0] * n
        self._v = [0.0] * n
        self._qs = [0.0] * n
        self._vs = [0.0] * n
        self._dq = [0.0] * n
        self._dv = [0.0] * n
        self._ages = [0.0] * age_window
        self._age_next = 0
        self._age_n = 0
        self.predict_count = 0
        self.negative_age_count = 0
        self.stale_age_count = 0
        self.clipped_horizon_count = 0
        self.last_age_s = 0.0
        self.last_horizon_s = 0.0
        self._joints = range(n)

    # -- commands -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget every recorded command (the drive stopped applying them: brake, deactivation)."""
        self._head = 0
        self._count = 0

    @property
    def commands_in_flight(self) -> int:
        """Recorded commands still kept (those a state within ``max_horizon_s`` may need)."""
        return self._count

    def record(self, t_send_s: float, tau: Sequence[float]) -> None:
        """A command the controller sent at ``t_send_s`` (s, its clock): torques ``tau`` (N m),
        acting from ``t_send_s + actuation_delay_s`` until the next command acts.

        Commands must be recorded in the order they were sent; one sent before the last
        recorded one replaces nothing and is ignored."""
        eff = t_send_s + self.actuation_delay_s
        cap = len(self._eff)
        times = self._eff
        if self._count:
            last = (self._head + self._count - 1) % cap
            if eff < times[last] - TIME_TOLERANCE_S:
                return
            # drop the oldest while its successor already acts at the oldest instant a usable state
            # can have (t_send - max_horizon): the oldest can never be needed again
            oldest_needed = t_send_s - self.max_horizon_s
            while self._count >= 2 and times[(self._head + 1) % cap] <= oldest_needed:
                self._head = (self._head + 1) % cap
                self._count -= 1
            if self._count == cap:
                self._grow()
                cap = len(self._eff)
                times = self._eff
        slot = (self._head + self._count) % cap
        times[slot] = eff
        dst = self._tau[slot]
        for j in self._joints:
            dst[j] = tau[j]
        self._count += 1

    def _grow(self) -> None:
        """Double the ring (more commands in flight than it held: rare, not per step)."""
        cap = len(self._eff)
        order = [(self._head + i) % cap for i in range(self._count)]
        self._eff = [self._eff[i] for i in order] + [0.0] * cap
        self._tau = [self._tau[i] for i in order] + [[0.0] * self.n_joints for _ in range(cap)]
        self._head = 0

    # -- prediction ------------------------------------------------------------------------------
    def predict(self, q: Sequence[float], qd: Sequence[float], t_state_s: float,
                t_now_s: float) -> Tuple[Sequence[float], Sequence[float]]:
        """The state ``(q, qd)`` sampled at ``t_state_s``, predicted to ``t_now_s + actuation_delay_s``.

        Integrates the nominal forward dynamics (RK4, steps <= ``step_s``, split where a recorded
        command takes effect) over the horizon described in the module docstring.  Returns two
        lists (rad, rad/s) owned by the predictor and overwritten by the next call (copy them to
        keep them); with a zero horizon, the given ``q`` and ``qd`` themselves.
        """
        self.predict_count += 1
        age = t_now_s - t_state_s
        self.last_age_s = age
        ages = self._ages
        ages[self._age_next] = age
        self._age_next = (self._age_next + 1) % len(ages)
        if self._age_n < len(ages):
            self._age_n += 1
        if age < 0.0:  # clock skew: the state is taken as of now
            self.negative_age_count += 1
            age = 0.0
            t_start = t_now_s
        elif age > self.max_horizon_s:  # not usable: predict over the actuation delay only
            self.stale_age_count += 1
            age = 0.0
            t_start = t_now_s
        else:
            t_start = t_state_s
        horizon = age + self.actuation_delay_s
        if horizon > self.max_horizon_s:
            horizon = self.max_horizon_s
            self.clipped_horizon_count += 1
        self.last_horizon_s = horizon
        if horizon <= 0.0:
            return q, qd
        return self._integrate(q, qd, t_start, t_start + horizon)

    def _integrate(self, q: Sequence[float], qd: Sequence[float], t0: float,
                   t1: float) -> Tuple[List[float], List[float]]:
        """RK4 of the nominal model from ``(q, qd)`` at ``t0`` to ``t1`` under the commands in flight."""
        x, v = self._q, self._v
        for j in self._joints:
            x[j] = q[j]
            v[j] = qd[j]
        cap = len(self._eff)
        times, taus = self._eff, self._tau
        head, count = self._head, self._count
        # the command acting at t0: the last one in effect by then (i is its index in the ring order,
        # searched from the newest: only the few in flight lie after t0)
        i = count - 1
        while i >= 0 and times[(head + i) % cap] > t0 + TIME_TOLERANCE_S:
            i -= 1
        tau = taus[(head + i) % cap] if i >= 0 else self.model.gravity(q)  # start-up: the drive holds the arm
        t = t0
        while True:
            nxt = i + 1
            t_switch = times[(head + nxt) % cap] if nxt < count else math.inf
            seg_end = t_switch if t_switch < t1 - TIME_TOLERANCE_S else t1
            span = seg_end - t
            if span > TIME_TOLERANCE_S:
                self._rk4(tau, span)
            if seg_end >= t1 - TIME_TOLERANCE_S:
                break
            t = seg_end
            i = nxt
            tau = taus[(head + i) % cap]
        return x, v

    def _rk4(self, tau: Sequence[float], span: float) -> None:
        """Advance ``self._q``, ``self._v`` by ``span`` s under the constant ``tau``: classical RK4
        in ``ceil(span / step_s)`` equal steps."""
        n_steps = int(math.ceil(span / self.step_s - 1e-9))
        if n_steps < 1:
            n_steps = 1
        h = span / n_steps
        hh = 0.5 * h
        h6 = h / 6.0
        fd = self.model.forward_dynamics
        x, v, xs, vs, dq, dv = self._q, self._v, self._qs, self._vs, self._dq, self._dv
        joints = self._joints
        for _ in range(n_steps):
            a1 = fd(x, v, tau)
            for j in joints:
                vj = v[j]
                aj = a1[j]
                dq[j] = vj
                dv[j] = aj
                xs[j] = x[j] + hh * vj
                vs[j] = vj + hh * aj
            for c in (hh, h):  # stages 2 and 3 (their slopes count twice); the next stage's point at t + c
                a = fd(xs, vs, tau)
                for j in joints:
                    vj = vs[j]
                    aj = a[j]
                    dq[j] += 2.0 * vj
                    dv[j] += 2.0 * aj
                    xs[j] = x[j] + c * vj
                    vs[j] = v[j] + c * aj
            a4 = fd(xs, vs, tau)
            for j in joints:
                x[j] += h6 * (dq[j] + vs[j])
                v[j] += h6 * (dv[j] + a4[j])

    # -- diagnostics -----------------------------------------------------------------------------
    def recent_ages(self) -> List[float]:
        """The ages ``t_now - t_state`` (s) of the most recent states (up to ``age_window``), oldest first."""
        n, ages = self._age_n, self._ages
        if n < len(ages):
            return ages[:n]
        k = self._age_next
        return ages[k:] + ages[:k]

    def age_stats(self) -> Optional[Tuple[float, float]]:
        """``(median, max)`` of the recent state ages (s), or ``None`` before the first :meth:`predict`."""
        ages = sorted(self.recent_ages())
        if not ages:
            return None
        m = len(ages)
        median = ages[m // 2] if m % 2 else 0.5 * (ages[m // 2 - 1] + ages[m // 2])
        return median, ages[-1]

    def diagnostics(self) -> Dict[str, float]:
        """The counters, the last horizon and age, and the recent ages' median and max (s), for a
        node's ``/diagnostics`` (ages are ``nan`` before the first :meth:`predict`)."""
        stats = self.age_stats()
        median, worst = stats if stats is not None else (math.nan, math.nan)
        return {"predict_count": self.predict_count, "negative_age_count": self.negative_age_count,
                "stale_age_count": self.stale_age_count, "clipped_horizon_count": self.clipped_horizon_count,
                "commands_in_flight": self.commands_in_flight, "last_horizon_s": self.last_horizon_s,
                "last_age_s": self.last_age_s, "age_median_s": median, "age_max_s": worst}
