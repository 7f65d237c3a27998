"""What every simulated drive does, for any plant and any number of joints; no ROS.

:class:`Drive` sits between a plant (the simulated robot) and the node that publishes its joint
states and receives torque commands.  The two ways to run the world (``sync``) are its
subclasses :class:`~sim_node.drive.lockstep.LockstepDrive` and
:class:`~sim_node.drive.realtime.RealtimeDrive`; :func:`sim_node.drive.drive.make_drive` picks
one from :class:`DriveParams`.  Every drive has:

* **Holding brake and watchdog.**  The brake is engaged until the first command and after
  ``command_timeout_s`` of wall clock without one; the plant brakes its joints (each velocity
  to zero at the brake's deceleration, then locked: braking never increases ``|qdot|``).  The
  next command that takes effect releases it.
* **Command validity and zero-order hold.**  A command is accepted only with ``n_commands``
  finite torques; the newest command that took effect is applied until the next one.
* **Command/state pairing.**  A joint state is tagged with the low 32 bits of its stamp in
  microseconds (never 0); a controller writes the tag of the state it used into the command
  (``layout.data_offset``), and the drive counts from the simulated time that state was
  published (its sample time; with ``sensor_delay_s``, when it left the sensor line, to a tick;
  a republished state from its republish).  An untagged command (tag 0, or a tag no longer
  known) counts from its arrival.  Call that time ``t_ref``.
* **Stamps and publish schedule.**  One joint state per publish period of simulated time,
  stamped ``stamp0_ns + simulated time`` (of the sample); a world paused for 5 ticks
  republishes its last state so that a controller that is behind can answer the current one.

The emulated fieldbus (both modes; :class:`sim_node.drive.fieldbus.DelayLine`, in order, seed 0),
run by the drive's *bus path* (:meth:`Drive._bus_tick_end`):

* ``actuation_delay_s`` + uniform ``0..actuation_jitter_s``: a command enters the line at its
  arrival (simulated time; in realtime simulated time is the wall clock) and takes effect when
  due.  Each tick splits its integration at every due time, so a command acts exactly its
  delay after its arrival, to one plant step (the step at or after its due time).  In
  lockstep the world waits for a command's *arrival*; the delay then runs in simulated time.
  The watchdog's brake clears the line (anything in flight is older than
  ``command_timeout_s``); the expiry brake does not: each command in flight is judged by its
  own validity when it becomes due, so a valid one releases the brake as soon as it acts.
* ``sensor_delay_s``: a joint state is sampled on the publish schedule (at the end of a tick)
  and returned by :meth:`Drive.tick` that delay later (to one tick), stamped with its sample
  time; when several are due after a gap, the newest.

Counters (:meth:`Drive.stats`): the real-time factor (simulated / wall time) and the time
paused (lock-step waits for a command, and gaps beyond the catch-up limit), since the first
command took effect; command expiries, the simulated time braked by them, and the commands
discarded as expired.

The plant is anything with the members of :class:`DrivePlant`; the drive calls
``advance_steps`` with the whole number of steps to integrate (several times per tick when
a command or an expiry falls inside it).  Units: s, rad, rad/s, N m.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable, Dict, Optional, Protocol, Sequence, Tuple

from sim_node.drive.fieldbus import DelayLine, check_delay

#: the values of ``sync``
SYNC_MODES = ("lockstep", "realtime")


class DrivePlant(Protocol):
    """What :class:`Drive` needs from a simulated robot."""

    #: simulated time (s)
    t: float
    #: True while the holding brake drives the joints (set by the drive)
    brake_engaged: bool

    def advance_steps(self, tau: Sequence[float], h: float, n: int) -> None:
        """``n`` steps of ``h`` seconds with the torques ``tau`` (N m, command order) held; while
        the brake is engaged, ``n`` brake steps instead (torques ignored; no ``|qdot|`` grows)."""

    def positions(self) -> Sequence[float]:
        """Positions of every published joint (rad or m)."""

    def velocities(self) -> Sequence[float]:
        """Velocities of every published joint (rad/s or m/s)."""

    def efforts(self, tau: Sequence[float]) -> Sequence[float]:
        """Generalized forces applied to every published joint while ``tau`` is commanded
        (0 on the commanded joints while the brake is engaged)."""


@dataclass(frozen=True)
class DriveParams:
    """Timing of a drive (s).  ``max_command_hold_s`` 0 means one publish period.

    ``max_command_hold_s`` and ``max_catch_up_s`` are lockstep's; ``command_validity_s`` (more
    than one publish period) and ``realtime_max_catch_up_s`` realtime's; the delays are both's.
    """

    step_s: float
    publish_period_s: float
    command_timeout_s: float = 0.5
    max_command_hold_s: float = 0.0
    max_catch_up_s: float = 0.003
    sync: str = "lockstep"
    actuation_delay_s: float = 0.0
    actuation_jitter_s: float = 0.0
    sensor_delay_s: float = 0.0
    command_validity_s: float = 0.01
    realtime_max_catch_up_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("step_s", "publish_period_s", "command_timeout_s", "max_catch_up_s",
                     "command_validity_s", "realtime_max_catch_up_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if not (math.isfinite(self.max_command_hold_s) and self.max_command_hold_s >= 0.0):
            raise ValueError(f"max_command_hold_s must be >= 0, got {self.max_command_hold_s!r}")
        for name in ("actuation_delay_s", "actuation_jitter_s", "sensor_delay_s"):
            check_delay(name, getattr(self, name))
        if self.sync not in SYNC_MODES:
            raise ValueError(f"sync must be one of {', '.join(SYNC_MODES)}, got {self.sync!r}")
        if self.sync == "realtime" and self.command_validity_s <= self.publish_period_s:
            raise ValueError(f"command_validity_s must exceed one publish period ({self.publish_period_s:g} s; "
                             f"else every command expires before the next one), got {self.command_validity_s!r}")

    @property
    def delays_active(self) -> bool:
        """True if the emulated fieldbus delays commands or joint states."""
        return self.actuation_delay_s > 0.0 or self.actuation_jitter_s > 0.0 or self.sensor_delay_s > 0.0


@dataclass(slots=True)
class JointSample:
    """One joint state to publish: simulated time of the sample (s), stamp (ns), tag, and the
    plant's values."""

    t: float
    stamp_ns: int
    tag: int
    position: Sequence[float]
    velocity: Sequence[float]
    effort: Sequence[float]


@dataclass(slots=True)
class DriveCounts:
    """What a drive counts since it started (s of simulated time, and numbers)."""

    #: simulated time not integrated: lock-step waits plus gaps beyond the catch-up limit
    dropped_s: float = 0.0
    #: lockstep: the world waited for a late command
    paused_for_commands_s: float = 0.0
    #: this process was not scheduled for longer than the catch-up limit
    paused_in_gaps_s: float = 0.0
    #: realtime: applied commands that expired (the brake engaged)
    expiries: int = 0
    #: realtime: simulated time braked because of an expiry
    braked_on_expiry_s: float = 0.0
    #: realtime: commands already expired when they became due (discarded)
    stale_commands: int = 0


@dataclass(slots=True)
class _Bus:
    """The emulated fieldbus of a drive on the bus path (simulated times, s)."""

    act: Optional[DelayLine]  # the actuation line; None: commands act on arrival
    sens: Optional[DelayLine]  # the sensor line; None: joint states leave when sampled
    validity_s: float  # a command expires this long after its reference time (inf: never)
    eps: float  # "at or after its due time", against the rounding of plant.t
    t_expire: float = math.inf  # when the applied command expires
    last_sample: Optional[JointSample] = None  # the newest joint state returned (republished)


def state_tag(stamp_ns: int) -> int:
    """The tag of a joint state: the low 32 bits of its stamp in microseconds, never 0."""
    return ((stamp_ns // 1000) & 0xFFFFFFFF) or 1


def _ignore(*_args) -> None:
    pass


class Drive(ABC):
    """The drive logic of a simulator node, shared by both sync modes; see the module docstring.

    ``plant``: a :class:`DrivePlant`; ``n_commands``: the length of a command; ``stamp0_ns``:
    the stamp of simulated time 0 (the ROS clock at start-up); ``clock``: wall clock in s
    (monotonic).  ``on_brake(engaged)`` is called when the brake engages (watchdog, or an
    expired command in realtime: :attr:`brake_cause` says which) and when a command releases
    it; ``on_pause(paused_s, total_s)`` when one tick paused the world by more than the
    catch-up limit (``max_catch_up_s``; realtime: ``realtime_max_catch_up_s``).

    A subclass implements :meth:`command` and :meth:`tick`; one on the bus path sets
    :attr:`_bus` (:meth:`_open_bus`) and ends its tick with :meth:`_bus_tick_end`.
    """

    #: joint states whose tags are remembered (the oldest half is forgotten beyond that)
    TAGS_KEPT = 256
    #: True for the realtime mode
    realtime = False
    # CPython shares the keys of instance dicts with at most 30 attributes, which keeps the
    # attribute accesses of the 1 kHz tick fast: the bus path's state lives in _Bus, the
    # counters in DriveCounts.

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
        self._clock = clock
        self._on_brake = on_brake
        self._on_pause = on_pause
        self.tau: Tuple[float, ...] = (0.0,) * self.n_commands
        self.counts = DriveCounts()
        #: why the brake is engaged: "start", "watchdog" or "expired"
        self.brake_cause = "start"
        self._t_cmd_wall = -math.inf
        self._t_wall = clock()
        self._rest = 0.0
        self._tag_time: Dict[int, float] = {}  # tag of each recent joint state -> its simulated time
        self._waiting_ticks = 0
        self._pub_period = params.publish_period_s
        self._next_pub = 0.0
        self._stamp0_ns = int(stamp0_ns)
        # the statistics' window: since when, and the wall clock, simulated time and pauses then
        self._window: Tuple[str, float, float, float, float] = ("start", self._t_wall, 0.0, 0.0, 0.0)
        self._bus: Optional[_Bus] = None  # None: no delay line, a command acts on arrival

    @property
    def dropped_time(self) -> float:
        """Simulated time not integrated (s): lock-step waits plus gaps beyond the catch-up limit."""
        return self.counts.dropped_s

    # -- the interface of both modes -----------------------------------------------------------
    @abstractmethod
    def command(self, tau: Sequence[float], tag: int = 0, valid_for_s: Optional[float] = None) -> bool:
        """A command arrived: ``n_commands`` torques (N m), the tag of the state it was built
        from (0: none) and, if the command carries it, how long past that state's sample time it
        is valid (s; realtime only).  Returns False, and changes nothing, unless
        :meth:`_accepts` it."""

    @abstractmethod
    def tick(self) -> Optional[JointSample]:
        """Integrate the wall-clock time since the last tick (within the mode's limits) and
        return the joint state to publish now, if any."""

    # -- commands ------------------------------------------------------------------------------
    def _accepts(self, tau: Sequence[float]) -> bool:
        """True if ``tau`` is a valid command: ``n_commands`` finite torques."""
        return len(tau) == self.n_commands and all(map(math.isfinite, tau))

    def _t_ref(self, tag: int, t_arrival: float) -> float:
        """A command's reference time: the simulated time the state ``tag`` was published, or
        ``t_arrival`` for an untagged command (tag 0, or a tag no longer known)."""
        t_pub = self._tag_time.get(tag) if tag else None
        return t_arrival if t_pub is None else t_pub

    # -- brake ---------------------------------------------------------------------------------
    def _watchdog(self, now: float) -> None:
        """A controller silent for ``command_timeout_s`` of wall clock (``now``, s) engages the
        brake, also over a brake engaged by an expiry."""
        if ((not self.plant.brake_engaged or self.brake_cause == "expired")
                and now - self._t_cmd_wall > self.command_timeout):
            self._engage("watchdog")

    def _release(self) -> None:
        self.plant.brake_engaged = False
        if self._window[0] == "start":  # the first command took effect: the statistics start here
            if self._bus is None:  # between ticks: plant.t is the world at the last tick
                self._open_window()
            else:  # inside a tick's integration: at its end, when simulated time matches the clock
                self._window = ("pending",) + self._window[1:]
        self._on_brake(False)

    def _open_window(self) -> None:
        """The statistics start now: at the last tick (wall clock) and its simulated time."""
        c = self.counts
        self._window = ("first command", self._t_wall, self.plant.t, c.paused_for_commands_s, c.paused_in_gaps_s)

    def _engage(self, cause: str) -> None:
        self.plant.brake_engaged = True
        self.brake_cause = cause
        bus = self._bus
        if bus is not None:
            bus.t_expire = math.inf
            if cause == "watchdog" and bus.act is not None:
                bus.act.clear()
        self._on_brake(True)

    # -- joint states --------------------------------------------------------------------------
    def _republish_now(self, n: int) -> bool:
        """No new joint state this tick, which integrated ``n`` steps: True on every 5th tick of
        a paused (not braked) world."""
        if n > 0 or self.plant.brake_engaged:
            self._waiting_ticks = 0
            return False
        self._waiting_ticks += 1
        return self._waiting_ticks % 5 == 0

    def _sample(self, t: float, tau: Sequence[float]) -> JointSample:
        """The plant's joint state now (simulated time ``t``), its tag remembered."""
        plant = self.plant
        stamp_ns = self._stamp0_ns + int(t * 1e9)
        tag = state_tag(stamp_ns)
        self._tag_time[tag] = t
        if len(self._tag_time) > self.TAGS_KEPT:
            self._forget_tags()
        return JointSample(t, stamp_ns, tag, plant.positions(), plant.velocities(), plant.efforts(tau))

    def _forget_tags(self) -> None:
        tag_time = self._tag_time
        for old_tag in list(tag_time)[:self.TAGS_KEPT // 2]:
            del tag_time[old_tag]

    # -- the bus path: delay lines, integration split at every event ----------------------------
    def _open_bus(self, validity_s: float, always_act: bool) -> _Bus:
        """The emulated fieldbus of :attr:`params`: an actuation line if it delays (or
        ``always_act``), a sensor line if it delays; commands expire ``validity_s`` past their
        ``t_ref`` (inf: never)."""
        p = self.params
        act = DelayLine(p.actuation_delay_s, p.actuation_jitter_s, seed=0)
        sens = DelayLine(p.sensor_delay_s)
        return _Bus(act if (always_act or act.active) else None, sens if sens.active else None,
                    validity_s, 1e-6 * self.h)

    def _take_due(self, t: float) -> None:
        """Every command of the actuation line due at ``t`` takes effect, oldest first; one
        already expired is discarded."""
        bus = self._bus
        for _due, (tau, t_expire) in bus.act.pop_due(t + bus.eps):
            if t_expire <= t + bus.eps:
                self.counts.stale_commands += 1
                continue
            self.tau = tau
            bus.t_expire = t_expire
            if self.plant.brake_engaged:
                self._release()

    def _integrate(self, n: int) -> None:
        """``n`` plant steps, split at every due command and at the applied command's expiry."""
        plant = self.plant
        h = self.h
        bus = self._bus
        eps = bus.eps
        act = bus.act
        while True:
            t = plant.t
            if act is not None and act.next_due() <= t + eps:
                self._take_due(t)
            if bus.t_expire <= t + eps:
                self.counts.expiries += 1
                self._engage("expired")
            if n <= 0:
                return
            event = min(act.next_due() if act is not None else math.inf, bus.t_expire)
            k = n if event == math.inf else min(n, math.ceil((event - eps - t) / h))
            plant.advance_steps(self.tau, h, k)
            if plant.brake_engaged and self.brake_cause == "expired":
                self.counts.braked_on_expiry_s += k * h
            n -= k

    def _bus_tick_end(self, n: int) -> Optional[JointSample]:
        """The end of a tick on the bus path: integrate ``n`` steps (:meth:`_integrate`), then
        the publish schedule, a joint state sampled at the tick's end and sent through the
        sensor line; returns the joint state that leaves the line now, if any."""
        self._integrate(n)
        if self._window[0] == "pending":
            self._open_window()
        plant = self.plant
        h = self.h
        t = plant.t
        bus = self._bus
        out = None
        if t >= self._next_pub - 0.5 * h:
            nxt = self._next_pub + self._pub_period
            self._next_pub = nxt if nxt > t else t + self._pub_period
            out = self._sample(t, self.tau)
            if bus.sens is not None:
                bus.sens.push(t, out)
                out = None
        if bus.sens is not None:
            due = bus.sens.pop_due(t + bus.eps)
            if due:  # after a gap several may be due: the newest is published
                out = due[-1][1]
                self._tag_time[out.tag] = t  # commands count from the state's publication
        if out is None:
            if not self._republish_now(n):
                return None
            # a world paused for 5 ticks republishes: the current state, or with a sensor
            # delay the last one published, which then counts as published now
            if bus.sens is None:
                out = self._sample(t, self.tau)
            elif bus.last_sample is not None:
                out = bus.last_sample
                self._tag_time[out.tag] = t
            else:
                return None
        else:
            self._waiting_ticks = 0
        bus.last_sample = out
        return out

    # -- statistics ----------------------------------------------------------------------------
    def stats(self) -> Dict[str, object]:
        """The drive's counters: ``sync``, the delays (s), ``since`` (``first command``, or
        ``start`` before one took effect), ``wall_s`` and ``sim_s`` elapsed up to the last tick,
        ``real_time_factor`` (sim_s / wall_s), ``paused_s`` = ``paused_for_commands_s`` (lockstep
        waits) + ``paused_in_gaps_s`` (beyond the catch-up limit), so that ``wall_s = sim_s +
        paused_s`` to one plant step, ``command_expiries``,
        ``braked_on_expiry_s``, ``stale_commands``, ``brake_engaged`` and ``brake_cause``."""
        p = self.params
        c = self.counts
        since, wall0, sim0, cmd0, gaps0 = self._window
        wall = self._t_wall - wall0  # as of the last tick, so that wall_s = sim_s + paused_s (to a step)
        sim = self.plant.t - sim0
        paused_cmd = c.paused_for_commands_s - cmd0
        paused_gaps = c.paused_in_gaps_s - gaps0
        return {
            "sync": p.sync,
            "actuation_delay_s": p.actuation_delay_s,
            "actuation_jitter_s": p.actuation_jitter_s,
            "sensor_delay_s": p.sensor_delay_s,
            "command_validity_s": p.command_validity_s if self.realtime else None,
            "since": since,
            "wall_s": round(wall, 6),
            "sim_s": round(sim, 6),
            "real_time_factor": round(sim / wall, 4) if wall > 0.0 else None,
            "paused_s": round(paused_cmd + paused_gaps, 6),
            "paused_for_commands_s": round(paused_cmd, 6),
            "paused_in_gaps_s": round(paused_gaps, 6),
            "command_expiries": c.expiries,
            "braked_on_expiry_s": round(c.braked_on_expiry_s, 6),
            "stale_commands": c.stale_commands,
            "brake_engaged": bool(self.plant.brake_engaged),
            "brake_cause": self.brake_cause if self.plant.brake_engaged else None,
        }
