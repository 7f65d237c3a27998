"""The actuation delay of a real drive in the offline runs (no ROS), and its compensation.

Offline timing (``docs/timing.md``): the state is sampled at ``t_k = k / rate_hz`` exactly (age 0),
the controller sends its torque at ``t_k``, and the command takes effect at its due time from a
:class:`sim_node.drive.fieldbus.DelayLine` (``delay_s`` plus a seeded uniform ``0..jitter_s``, in
order), rounded UP to the plant's step grid (0.1 ms for the two-link plant, the MuJoCo timestep
for an arm): the plant integrates whole steps with a constant torque.  Until then the plant
applies the previous command; before the first command takes effect it holds its brake (as the
simulators do until their first command).  With ``delay_s = jitter_s = 0`` every command is due
when sent and the runs take the undelayed path.

Compensation (:class:`constrained_smc_ros.core.delay_compensation.StatePredictor`): the controller
runs on the state predicted ``compensation_s`` ahead (default ``delay_s + jitter_s``, the upper
estimate a user would configure).

Units: s, N m.
"""

from __future__ import annotations

import argparse
import math
from collections import deque
from dataclasses import dataclass
from typing import Callable, Deque, Dict, List, Optional, Sequence, Tuple, TypeVar

from constrained_smc_ros.core.delay_compensation import DEFAULT_MAX_HORIZON_S, StatePredictor
from constrained_smc_ros.models import RobotModel
from sim_node.drive.fieldbus import DelayLine, check_delay

#: a due time within this fraction of a plant step above a grid point is on that grid point
GRID_TOLERANCE = 1e-6


@dataclass(frozen=True)
class DelaySettings:
    """The emulated drive's delay and the controller's compensation of it (s).

    ``compensation_s`` is the delay the controller is told (``None``: ``delay_s + jitter_s``).
    """

    delay_s: float = 0.0
    jitter_s: float = 0.0
    seed: int = 0
    compensation: bool = True
    compensation_s: Optional[float] = None

    def validate(self) -> None:
        """``ValueError`` naming the setting if a value is not a finite delay >= 0 s."""
        check_delay("delay_s", self.delay_s)
        check_delay("jitter_s", self.jitter_s)
        if self.compensation_s is not None:
            check_delay("compensation_s", self.compensation_s)

    @property
    def active(self) -> bool:
        """True if commands are delayed at all."""
        return self.delay_s > 0.0 or self.jitter_s > 0.0

    @property
    def horizon_s(self) -> float:
        """The delay the controller compensates (0 without compensation), s."""
        if not self.compensation:
            return 0.0
        return self.delay_s + self.jitter_s if self.compensation_s is None else float(self.compensation_s)

    def predictor(self, model: RobotModel, step_s: float) -> Optional[StatePredictor]:
        """The controller's predictor, or ``None`` when it would predict nothing (horizon 0)."""
        h = self.horizon_s
        if h <= 0.0:
            return None
        return StatePredictor(model, h, max_horizon_s=max(DEFAULT_MAX_HORIZON_S, h), step_s=step_s)

    def metrics(self) -> Dict[str, object]:
        """The settings for a run's JSON output (ms)."""
        return {"delay_ms": self.delay_s * 1e3, "jitter_ms": self.jitter_s * 1e3, "seed": self.seed,
                "compensation": self.compensation,
                "compensation_ms": round(self.horizon_s * 1e3, 9)}


class DelayedActuation:
    """Torque commands through a :class:`DelayLine`, applied on the plant's step grid.

    Args:
        settings: the delay (its ``delay_s``, ``jitter_s``, ``seed``).
        plant_step_s: the plant's integration step, s; due times are rounded up to its multiples.
    """

    def __init__(self, settings: DelaySettings, plant_step_s: float) -> None:
        self.line: DelayLine[Sequence[float]] = DelayLine(settings.delay_s, settings.jitter_s, settings.seed)
        self.h = float(plant_step_s)
        self.applied: Optional[Sequence[float]] = None  # the torque acting now (None: none yet)
        self._sent: Deque[float] = deque()  # send times of the commands in the line, oldest first
        self.min_delay_s = math.inf  # applied delays (send -> first plant step with it), s
        self.max_delay_s = 0.0
        self._sum_delay_s = 0.0
        self.n_applied = 0

    def send(self, t_s: float, tau: Sequence[float]) -> None:
        """The controller sends ``tau`` (N m) at ``t_s`` (s)."""
        self.line.push(t_s, tau)
        self._sent.append(t_s)

    def chunks(self, step0: int, n: int) -> List[Tuple[Optional[Sequence[float]], int]]:
        """Plant steps ``step0 .. step0 + n - 1`` as runs ``(torque, steps)`` of constant applied torque
        (``None``: no command has taken effect yet, the brake holds)."""
        out: List[Tuple[Optional[Sequence[float]], int]] = []
        line, h = self.line, self.h
        s, end = step0, step0 + n
        while s < end:
            due = line.next_due()
            g = math.ceil(due / h - GRID_TOLERANCE) if due < math.inf else end
            if g <= s:  # due by this step: it acts from here (one due with it, sent later, replaces it)
                for _, tau in line.pop_due(due):
                    d = s * h - self._sent.popleft()
                    self.min_delay_s = min(self.min_delay_s, d)
                    self.max_delay_s = max(self.max_delay_s, d)
                    self._sum_delay_s += d
                    self.n_applied += 1
                    self.applied = tau
                continue
            stop = g if g < end else end
            out.append((self.applied, stop - s))
            s = stop
        return out

    def metrics(self) -> Dict[str, object]:
        """The delays the plant saw (send to effect, on the step grid), ms."""
        n = self.n_applied
        return {"applied_delay_ms": {"min": round(self.min_delay_s * 1e3, 6) if n else None,
                                     "mean": round(self._sum_delay_s / n * 1e3, 6) if n else None,
                                     "max": round(self.max_delay_s * 1e3, 6) if n else None}}


def delay_metrics(settings: DelaySettings, actuation: Optional[DelayedActuation],
                  predictor: Optional[StatePredictor]) -> Dict[str, object]:
    """The JSON ``delay`` entry of a run: the settings, the delays applied, the horizon used (ms)."""
    out = settings.metrics()
    if actuation is not None:
        out.update(actuation.metrics())
    out["horizon_ms"] = round(predictor.last_horizon_s * 1e3, 9) if predictor is not None else 0.0
    return out


def add_delay_arguments(ap: argparse.ArgumentParser) -> None:
    """``--delay-ms``, ``--jitter-ms``, ``--seed``, ``--no-delay-compensation``, ``--compensation-ms``
    (shared by ``sim_node.loops.paper`` and ``sim_node.loops.arm``)."""
    ap.add_argument("--delay-ms", type=float, default=0.0, help="actuation delay of every torque command (ms)")
    ap.add_argument("--jitter-ms", type=float, default=0.0, help="plus a random delay uniform in 0..J (ms), in order")
    ap.add_argument("--seed", type=int, default=0, help="seed of the jitter (default 0)")
    ap.add_argument("--no-delay-compensation", action="store_true",
                    help="the controller does not predict the state over the delay")
    ap.add_argument("--compensation-ms", type=float, default=None,
                    help="the delay the controller compensates (ms), default delay + jitter")


def delay_from_args(args: argparse.Namespace) -> DelaySettings:
    """The :class:`DelaySettings` of the flags of :func:`add_delay_arguments` (validated)."""
    comp = None if args.compensation_ms is None else args.compensation_ms * 1e-3
    settings = DelaySettings(delay_s=args.delay_ms * 1e-3, jitter_s=args.jitter_ms * 1e-3, seed=args.seed,
                             compensation=not args.no_delay_compensation, compensation_s=comp)
    settings.validate()
    return settings


Torques = TypeVar("Torques")


def control_step(step: Callable[..., Torques], predictor: Optional[StatePredictor], t_s: float,
                 q: Sequence[float], qd: Sequence[float], w: Sequence[float], *bounds: Sequence[float]) -> Torques:
    """One controller step at ``t_s`` on the state sampled then (age 0): ``step(q, qd, w, *bounds)``
    (Algorithm 1; ``bounds`` the effective upper, lower and their rates), or with a
    ``predictor``, Algorithm 1 on the state predicted to the instant this torque takes effect,
    the torque then recorded for the next predictions."""
    if predictor is None:
        return step(q, qd, w, *bounds)
    pq, pv = predictor.predict(q, qd, t_s, t_s)
    tau = step(pq, pv, w, *bounds)
    predictor.record(t_s, tau)
    return tau
