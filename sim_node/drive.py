"""What every simulated drive does, for any plant and any number of joints; no ROS.

:class:`Drive` sits between a plant (the simulated robot) and the node that publishes its joint
states and receives torque commands:

* **Holding brake and watchdog.**  The brake is engaged until the first command and after
  ``command_timeout_s`` of wall clock without one; the plant brakes its joints (each velocity
  to zero at the brake's deceleration, then locked).  The next accepted command releases it.
* **Zero-order hold.**  The newest accepted command is applied until the next one.
* **Soft lock-step.**  One command is never held longer than ``max_command_hold_s`` of
  simulated time past the state it was built from: a late controller pauses the simulated world
  (like a fieldbus that expects a command every cycle).  A scheduling stall of this process
  integrates at most ``max_catch_up_s``.  Both pauses are counted in :attr:`Drive.dropped_time`.
* **Command/state pairing.**  A joint state is tagged with the low 32 bits of its stamp in
  microseconds (never 0); a controller writes the tag of the state it used into the command
  (``layout.data_offset``), and the drive counts the hold from that state's simulated time.  An
  untagged command (tag 0, or a tag no longer known) counts from its arrival.
* **Stamps and publish schedule.**  One joint state per publish period of simulated time,
  stamped ``stamp0_ns + simulated time``; a world paused for 5 ticks republishes its state so
  that a controller that is behind can answer the current one.

The plant is anything with the members of :class:`DrivePlant`; the drive calls
``advance_steps`` once per tick with the whole number of steps that tick integrates.

Seams for later work (not implemented): a command takes effect only through
:meth:`Drive._apply` (an actuation delay or jitter line queues there), the lock-step limit is
:meth:`Drive._steps_allowed` (a ``sync: realtime`` mode returns the catch-up limit), and every
joint state leaves through the :class:`JointSample` that :meth:`Drive.tick` returns (a sensor
delay line holds samples back).  Units: s, rad, rad/s, N m.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Dict, Optional, Protocol, Sequence, Tuple


class DrivePlant(Protocol):
    """What :class:`Drive` needs from a simulated robot."""

    #: simulated time (s)
    t: float
    #: True while the holding brake drives the joints (set by the drive)
    brake_engaged: bool

    def advance_steps(self, tau: Sequence[float], h: float, n: int) -> None:
        """``n`` steps of ``h`` seconds with the torques ``tau`` (N m, command order) held; while
        the brake is engaged, ``n`` brake steps instead (torques ignored)."""

    def positions(self) -> Sequence[float]:
        """Positions of every published joint (rad or m)."""

    def velocities(self) -> Sequence[float]:
        """Velocities of every published joint (rad/s or m/s)."""

    def efforts(self, tau: Sequence[float]) -> Sequence[float]:
        """Generalized forces applied to every published joint while ``tau`` is commanded
        (0 on the commanded joints while the brake is engaged)."""


@dataclass(frozen=True)
class DriveParams:
    """Timing of a drive (s).  ``max_command_hold_s`` 0 means one publish period."""

    step_s: float
    publish_period_s: float
    command_timeout_s: float = 0.5
    max_command_hold_s: float = 0.0
    max_catch_up_s: float = 0.003

    def __post_init__(self) -> None:
        for name in ("step_s", "publish_period_s", "command_timeout_s", "max_catch_up_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if not (math.isfinite(self.max_command_hold_s) and self.max_command_hold_s >= 0.0):
            raise ValueError(f"max_command_hold_s must be >= 0, got {self.max_command_hold_s!r}")


@dataclass(slots=True)
class JointSample:
    """One joint state to publish: simulated time (s), stamp (ns), tag, and the plant's values."""

    t: float
    stamp_ns: int
    tag: int
    position: Sequence[float]
    velocity: Sequence[float]
    effort: Sequence[float]


def state_tag(stamp_ns: int) -> int:
    """The tag of a joint state: the low 32 bits of its stamp in microseconds, never 0."""
    return ((stamp_ns // 1000) & 0xFFFFFFFF) or 1


def _ignore(*_args) -> None:
    pass


class Drive:
    """The drive logic of a simulator node; see the module docstring.

    ``plant``: a :class:`DrivePlant`; ``n_commands``: the length of a command; ``stamp0_ns``:
    the stamp of simulated time 0 (the ROS clock at start-up); ``clock``: wall clock in s
    (monotonic).  ``on_brake(engaged)`` is called when the watchdog engages the brake and when
    a command releases it; ``on_pause(paused_s, total_s)`` when one tick paused the world by
    more than ``max_catch_up_s``.
    """

    #: joint states whose tags are remembered (the oldest half is forgotten beyond that)
    TAGS_KEPT = 256

    def __init__(self, plant: DrivePlant, n_commands: int, params: DriveParams, stamp0_ns: int = 0,
                 clock: Callable[[], float] = time.monotonic,
                 on_brake: Callable[[bool], None] = _ignore,
                 on_pause: Callable[[float, float], None] = _ignore) -> None:
        if n_commands < 1:
            raise ValueError(f"n_commands must be >= 1, got {n_commands}")
        self.plant = plant
        self.n_commands = int(n_commands)
        self.params = params
        self.h = params.step_s
        self.command_timeout = params.command_timeout_s
        # One period: the interval after state k is integrated with the command that came after
        # state k (the offline loop's timing), or the world waits for it.
        self.max_command_hold = params.max_command_hold_s or params.publish_period_s
        self._max_steps = max(1, int(round(params.max_catch_up_s / self.h)))
        self._clock = clock
        self._on_brake = on_brake
        self._on_pause = on_pause
        self.tau: Tuple[float, ...] = (0.0,) * self.n_commands
        self.dropped_time = 0.0
        self._t_cmd_wall = -math.inf
        self._t_cmd_plant = -math.inf
        self._t_wall = clock()
        self._rest = 0.0
        self._tag_time: Dict[int, float] = {}  # tag of each recent joint state -> its simulated time
        self._waiting_ticks = 0
        self._pub_period = params.publish_period_s
        self._next_pub = 0.0
        self._stamp0_ns = int(stamp0_ns)

    # -- commands ------------------------------------------------------------------------------
    def command(self, tau: Sequence[float], tag: int = 0) -> bool:
        """A command arrived: ``n_commands`` torques (N m) and the tag of the state it was built
        from (0: none).  Returns False, and changes nothing, unless all torques are finite and
        there are ``n_commands`` of them."""
        if len(tau) != self.n_commands or not all(map(math.isfinite, tau)):
            return False
        self._t_cmd_wall = self._clock()
        # a command tagged with the state it was built from counts from that state's simulated
        # time; an untagged one from its arrival
        t_state = self._tag_time.get(tag) if tag else None
        self._apply(tuple(tau), self.plant.t if t_state is None else t_state)
        return True

    def _apply(self, tau: Tuple[float, ...], t_state: float) -> None:
        """The command takes effect: held from now on, counted from simulated time ``t_state``
        by the lock-step; the brake is released.  (The one place a delay line would wrap.)"""
        self.tau = tau
        self._t_cmd_plant = t_state
        if self.plant.brake_engaged:
            self.plant.brake_engaged = False
            self._on_brake(False)

    # -- time ----------------------------------------------------------------------------------
    def _steps_allowed(self, limit: int) -> int:
        """Soft lock-step: never hold one command for more than ``max_command_hold`` of
        simulated time past its state (at most ``limit`` steps)."""
        allowed = int((self._t_cmd_plant + self.max_command_hold - self.plant.t) / self.h + 1e-9)
        if allowed < limit:
            return allowed if allowed > 0 else 0
        return limit

    def tick(self) -> Optional[JointSample]:
        """Integrate the wall-clock time since the last tick (within the limits above) and
        return the joint state to publish now, if any."""
        now = self._clock()
        plant = self.plant
        h = self.h
        if not plant.brake_engaged and now - self._t_cmd_wall > self.command_timeout:
            plant.brake_engaged = True
            self._on_brake(True)
        self._rest += now - self._t_wall
        self._t_wall = now
        n = int(self._rest / h)
        self._rest -= n * h
        limit = self._max_steps  # a long scheduling gap of this process: integrate only max_catch_up
        if not plant.brake_engaged:
            limit = self._steps_allowed(limit)
        if n > limit:
            self.dropped_time += (n - limit) * h
            if n - limit > self._max_steps:
                self._on_pause((n - limit) * h, self.dropped_time)
            n = limit
        tau = self.tau
        if n > 0:
            plant.advance_steps(tau, h, n)
        # one joint state per publish period of simulated time, on a regular grid of stamps: a
        # tick that integrated less (waiting for the controller) publishes nothing new, except
        # that a world paused for 5 ticks republishes its state, so that a controller that is
        # behind (e.g. it answered states of the braked world) can answer the current one
        t = plant.t
        if t < self._next_pub - 0.5 * h:
            if n > 0 or plant.brake_engaged:
                self._waiting_ticks = 0
                return None
            self._waiting_ticks += 1
            if self._waiting_ticks % 5:
                return None
        else:
            self._waiting_ticks = 0
            self._next_pub += self._pub_period
            if self._next_pub <= t:
                self._next_pub = t + self._pub_period
        stamp_ns = self._stamp0_ns + int(t * 1e9)
        tag = ((stamp_ns // 1000) & 0xFFFFFFFF) or 1  # state_tag(), inlined: this is the hot path
        tag_time = self._tag_time
        tag_time[tag] = t
        if len(tag_time) > self.TAGS_KEPT:
            for old_tag in list(tag_time)[:self.TAGS_KEPT // 2]:
                del tag_time[old_tag]
        return JointSample(t, stamp_ns, tag, plant.positions(), plant.velocities(), plant.efforts(tau))
