"""The controller's health status (what ``/diagnostics`` carries) from a snapshot of its counters.

:func:`controller_health` is pure: the node gathers a :class:`HealthSnapshot` once per
``diagnostics_period`` and turns the :class:`Health` into a diagnostic_msgs/DiagnosticStatus.
Counts "in the period" are the differences to the previous snapshot's totals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

#: diagnostic_msgs/DiagnosticStatus levels
OK, WARN, ERROR = 0, 1, 2

#: one value per joint
PerJoint = Tuple[float, ...]


@dataclass(frozen=True)
class SourceHealth:
    """One bound topic: waiting for its first bound, timed out, age of its newest (s)."""

    name: str
    waiting: bool
    timed_out: bool
    age_s: float


@dataclass(frozen=True)
class PredictionHealth:
    """The delay compensation's counters (s); ``stale_logged``: stale stamps already reported."""

    stale_age_count: int
    stale_logged: int
    max_horizon_s: float
    last_age_s: float
    age_stats: Optional[Tuple[float, float]]  # median, max (s) of the recent stamp ages
    last_horizon_s: float
    actuation_delay_s: float


@dataclass(frozen=True)
class LawHealth:
    """The controller's state: per joint the law's mode name, peak torque, effort limit (N m);
    the effective bounds (upper, lower, their rates; rad/s, rad/s^2; None before the first step),
    eta (upper, lower per joint, rad/s) and which limits set the bounds."""

    modes: Tuple[str, ...]
    peak_torque: PerJoint
    effort_limits: PerJoint
    bounds: Optional[Tuple[PerJoint, PerJoint, PerJoint, PerJoint]]
    eta: PerJoint
    limiting: Tuple[str, ...]


@dataclass(frozen=True)
class HealthSnapshot:
    """The counters of the controller at one instant.  Totals since configure: ``ticks``,
    ``saturations``, ``clamps``; ``prev`` holds the totals of the previous report."""

    joints: Tuple[str, ...]
    state_received: bool
    stale: bool
    reference_received: bool
    state_age_s: float
    sources: Tuple[SourceHealth, ...]
    fallback: float
    incidents: Tuple[str, ...]
    model_error: str
    law: Optional[LawHealth]  # None while there is no controller (no model yet)
    ticks: int
    saturations: int
    clamps: int
    prev: Tuple[int, int, int]
    loop: Tuple[float, float, int]  # period median, max (s), periods in the last second
    prediction: Optional[PredictionHealth]
    rejected: Tuple[Tuple[str, int], ...]
    #: set-points clamped to the position ranges: (joint, total) per limited joint, and the joints
    #: of the set-point in force that were clamped
    position_clamps: Tuple[Tuple[str, int], ...] = ()
    clamped_now: Tuple[str, ...] = ()


@dataclass(frozen=True)
class Health:
    """A status: ``level`` (OK, WARN, ERROR), ``message``, ``values`` (key, value) and ``log``,
    the (level, text) lines to log once for this report."""

    level: int
    message: str
    values: Tuple[Tuple[str, str], ...]
    log: Tuple[Tuple[str, str], ...]


def loop_periods(ticks: Sequence[float], count: int, window_s: float = 1.0) -> Tuple[float, float, int]:
    """Median and largest period (s) between the tick times of the last ``window_s`` and their
    number; ``ticks`` is a ring buffer (its length a power of two) holding ``count`` ticks."""
    size = len(ticks)
    n = min(count, size)
    if n < 3:
        return math.nan, math.nan, 0
    now = ticks[(count - 1) & (size - 1)]
    times = sorted(ticks[i] for i in range(size) if i < n and now - ticks[i] <= window_s)
    periods = sorted(b - a for a, b in zip(times, times[1:]))
    if not periods:
        return math.nan, math.nan, 0
    return periods[len(periods) // 2], periods[-1], len(periods)


def controller_health(s: HealthSnapshot) -> Health:
    """The status of :class:`HealthSnapshot` ``s`` (keys and texts as ``docs/topics.md`` lists them)."""
    level = OK
    messages: List[str] = []
    log: List[Tuple[str, str]] = []
    if not s.state_received:
        level = WARN
        messages.append("waiting for joint_states")
    elif s.stale:
        level = ERROR
        messages.append("joint_states stale: safe hold")
    if not s.reference_received:
        level = max(level, WARN)
        messages.append("waiting for joint_reference")
    for src in s.sources:
        if src.waiting:
            level = max(level, WARN)
            messages.append(f"{src.name}: waiting for its first bound, fallback {s.fallback:g} rad/s meanwhile")
        elif src.timed_out:
            level = max(level, WARN)
            messages.append(f"{src.name} timed out: fallback bound")
    if s.incidents:
        level = ERROR
        messages += s.incidents
    law = s.law
    if law is None:
        level = max(level, ERROR if "rejected" in s.model_error else WARN)
        messages.append(s.model_error + ": no command")
    sat, clamp = (s.saturations, s.clamps) if law is not None else (0, 0)
    t0, s0, c0 = s.prev
    if sat > s0:
        level = max(level, WARN)
        messages.append(f"effort saturated in {sat - s0} of {s.ticks - t0} steps: guarantee void meanwhile")
    if clamp > c0:
        level = max(level, WARN)
        messages.append(f"bound too small for the margin: eta clamped in {clamp - c0} steps")
        log.append(("warn", f"eta clamped in {clamp - c0} steps: l - bound_margin <= eta_min; the manifold is held "
                            "above eta_min (eq. 10)"))
    if s.clamped_now:
        level = max(level, WARN)
        messages.append("joint_reference outside the position range of " + ", ".join(s.clamped_now)
                        + ": clamped to the range less position_limits.margin")
    median, worst, n = s.loop
    pred = s.prediction
    if pred is not None and pred.stale_age_count > pred.stale_logged:
        new = pred.stale_age_count - pred.stale_logged
        level = max(level, WARN)
        messages.append(f"{new} joint states older than max_prediction_horizon: predicted over actuation_delay only")
        log.append(("warn", f"{new} joint states were older than max_prediction_horizon {pred.max_horizon_s} s by "
                            f"their stamps (last {pred.last_age_s * 1e3:.1f} ms): their age is not used. A lock-step "
                            "simulator stamps simulated time (run the controller with delay_compensation false); "
                            "across hosts, synchronise the clocks (chrony, PTP)"))
    values = [("state_age_s", f"{s.state_age_s:.4f}"),
              ("loop_period_median_ms", f"{median * 1e3:.4f}"),
              ("loop_period_max_ms", f"{worst * 1e3:.4f}"),
              ("loop_steps_last_s", str(n)),
              ("saturation_count", str(sat)),
              ("saturation_steps_last_period", str(sat - s0)),
              ("eta_clamp_count", str(clamp)),
              ("delay_compensation", str(pred is not None).lower())]
    if pred is not None:
        ages = pred.age_stats
        values += [("state_stamp_age_median_ms", f"{ages[0] * 1e3:.4f}" if ages else "nan"),
                   ("state_stamp_age_max_ms", f"{ages[1] * 1e3:.4f}" if ages else "nan"),
                   ("prediction_horizon_ms", f"{pred.last_horizon_s * 1e3:.4f}"),
                   ("actuation_delay_ms", f"{pred.actuation_delay_s * 1e3:.4f}"),
                   ("stale_stamp_count", str(pred.stale_age_count))]
    if law is not None:
        over = []
        for joint, mode, peak, limit in zip(s.joints, law.modes, law.peak_torque, law.effort_limits):
            values += [(f"mode.{joint}", mode), (f"peak_torque.{joint}", f"{peak:.6g}"),
                       (f"effort_limit.{joint}", f"{limit:.6g}")]
            if peak > limit:
                over.append(f"{joint} {peak:.4g} > {limit:.4g} N m")
        if over:  # the URDF's <limit effort>: the drive cannot give what the law asked
            level = max(level, WARN)
            messages.append("peak torque above the effort limit: " + ", ".join(over))
        if law.bounds is not None:  # effective bounds and their rates (rad/s, rad/s^2)
            b, e = law.bounds, law.eta
            for j, joint in enumerate(s.joints):
                values += [(f"bound.{joint}.upper", f"{b[0][j]:.6g}"), (f"bound.{joint}.lower", f"{b[1][j]:.6g}"),
                           (f"bound.{joint}.upper_dot", f"{b[2][j]:.6g}"),
                           (f"bound.{joint}.lower_dot", f"{b[3][j]:.6g}"),
                           (f"eta.{joint}.upper", f"{e[2 * j]:.6g}"), (f"eta.{joint}.lower", f"{e[2 * j + 1]:.6g}")]
            values.append(("bound.limiting", ",".join(law.limiting)))
    for src in s.sources:
        values += [(f"{src.name}.age_s", f"{src.age_s:.4f}"), (f"{src.name}.waiting", str(src.waiting).lower())]
    values += [(f"incident.{k}", text) for k, text in enumerate(s.incidents)]
    values += [(f"rejected.{topic}", str(count)) for topic, count in s.rejected]
    values += [(f"position_clamp_count.{joint}", str(count)) for joint, count in s.position_clamps]
    return Health(level, "; ".join(messages) or "ok", tuple(values), tuple(log))
