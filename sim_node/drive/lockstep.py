"""The ``lockstep`` drive (the default sync mode): a late controller pauses the simulated world.

The world never runs more than ``max_command_hold_s`` (0: one publish period) of simulated time
past the ``t_ref`` of the newest command received (:mod:`sim_node.drive.base`), like a fieldbus
that expects a command every cycle.  A scheduling stall of this process integrates at most
``max_catch_up_s``.  The world never applies a stale torque, but it runs slower than the wall
clock whenever it waits; the lock-step bounds a command's age, so ``command_validity_s`` is not
used (a command never expires).

:class:`LockstepDrive` has no delay line: a command acts on arrival, and the joint state is
sampled and returned at the end of the tick (the direct path, the cheapest per tick).
:class:`LockstepBusDrive` adds the emulated fieldbus (an actuation or a sensor delay): the world
waits for a command's *arrival*, and the delays run in simulated time.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

from sim_node.drive.base import Drive, JointSample


class LockstepDrive(Drive):
    """The lockstep drive without delay lines; see the module docstring."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        params = self.params
        # One period: the interval after state k is integrated with the command that came after
        # state k (the offline loop's timing), or the world waits for it.
        self.max_command_hold = params.max_command_hold_s or params.publish_period_s
        self._max_steps = max(1, int(round(params.max_catch_up_s / self.h)))
        self._t_cmd_plant = -math.inf  # the hold counts from here (simulated time)

    # -- commands ------------------------------------------------------------------------------
    def command(self, tau: Sequence[float], tag: int = 0, valid_for_s: Optional[float] = None) -> bool:
        """See :meth:`Drive.command`; the command takes effect at once (``valid_for_s`` is not
        used in lockstep)."""
        if not self._accepts(tau):
            return False
        self._t_cmd_wall = self._clock()
        self._apply(tuple(tau), self._t_ref(tag, self.plant.t))
        return True

    def _apply(self, tau: Tuple[float, ...], t_state: float) -> None:
        """The command takes effect at once, held from now on, counted from simulated time
        ``t_state`` by the lock-step; the brake is released."""
        self.tau = tau
        self._t_cmd_plant = t_state
        if self.plant.brake_engaged:
            self._release()

    # -- time ----------------------------------------------------------------------------------
    def _steps_allowed(self, limit: int) -> int:
        """Soft lock-step: never hold one command for more than ``max_command_hold`` of
        simulated time past its state (at most ``limit`` steps)."""
        allowed = int((self._t_cmd_plant + self.max_command_hold - self.plant.t) / self.h + 1e-9)
        if allowed < limit:
            return allowed if allowed > 0 else 0
        return limit

    def _drop(self, n: int, limit: int) -> int:
        """``n`` steps are due but only ``limit`` allowed; count the rest and return ``limit``.
        ``limit`` below the catch-up limit: the world waits for a command."""
        h = self.h
        c = self.counts
        gap = n - self._max_steps
        if gap > 0:
            c.paused_in_gaps_s += gap * h
        c.paused_for_commands_s += (min(n, self._max_steps) - limit) * h
        c.dropped_s += (n - limit) * h
        if n - limit > self._max_steps:
            self._on_pause((n - limit) * h, c.dropped_s)
        return limit

    def _steps_to_integrate(self, now: float) -> int:
        """The whole plant steps of the wall-clock time since the last tick (``now``, s) that the
        catch-up limit and the lock-step allow; the rest is counted (:meth:`_drop`)."""
        h = self.h
        self._rest += now - self._t_wall
        self._t_wall = now
        n = int(self._rest / h)
        self._rest -= n * h
        limit = self._max_steps  # a long scheduling gap of this process: integrate only max_catch_up
        if not self.plant.brake_engaged:
            limit = self._steps_allowed(limit)
        if n > limit:
            n = self._drop(n, limit)
        return n

    def tick(self) -> Optional[JointSample]:
        """See :meth:`Drive.tick`: the joint state sampled at the end of the integration."""
        now = self._clock()
        plant = self.plant
        h = self.h
        if not plant.brake_engaged and now - self._t_cmd_wall > self.command_timeout:
            self._engage("watchdog")
        n = self._steps_to_integrate(now)
        tau = self.tau
        if n > 0:
            plant.advance_steps(tau, h, n)
        # one joint state per publish period of simulated time, on a regular grid of stamps: a
        # tick that integrated less (waiting for the controller) publishes nothing new, except
        # that a world paused for 5 ticks republishes its state, so that a controller that is
        # behind (e.g. it answered states of the braked world) can answer the current one
        t = plant.t
        if t < self._next_pub - 0.5 * h:
            if not self._republish_now(n):
                return None
        else:
            self._waiting_ticks = 0
            self._next_pub += self._pub_period
            if self._next_pub <= t:
                self._next_pub = t + self._pub_period
        # Drive._sample(t, tau), inlined on this 1 kHz path
        stamp_ns = self._stamp0_ns + int(t * 1e9)
        tag = ((stamp_ns // 1000) & 0xFFFFFFFF) or 1  # state_tag()
        self._tag_time[tag] = t
        if len(self._tag_time) > self.TAGS_KEPT:
            self._forget_tags()
        return JointSample(t, stamp_ns, tag, plant.positions(), plant.velocities(), plant.efforts(tau))


class LockstepBusDrive(LockstepDrive):
    """The lockstep drive with an emulated fieldbus (an actuation or a sensor delay)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._bus = self._open_bus(math.inf, always_act=False)

    def command(self, tau: Sequence[float], tag: int = 0, valid_for_s: Optional[float] = None) -> bool:
        """See :meth:`Drive.command`: through the actuation line (at once with a sensor delay
        only); the lock-step counts from the newest command received, not the one applied."""
        if not self._accepts(tau):
            return False
        self._t_cmd_wall = self._clock()
        t_arrival = self.plant.t
        t_ref = self._t_ref(tag, t_arrival)
        bus = self._bus
        if bus.act is None:
            self._apply(tuple(tau), t_ref)
            return True
        self._t_cmd_plant = t_ref
        bus.act.push(t_arrival, (tuple(tau), t_ref + bus.validity_s))
        return True

    def tick(self) -> Optional[JointSample]:
        """See :meth:`Drive.tick`: the integration split at every due command, the joint state
        through the sensor line."""
        now = self._clock()
        self._watchdog(now)
        return self._bus_tick_end(self._steps_to_integrate(now))
