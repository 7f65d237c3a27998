"""The ``realtime`` drive: the world runs on the wall clock and never waits.

Every tick integrates the whole wall-clock gap since the last one (a real robot's time does not
stop), up to ``realtime_max_catch_up_s`` (anything beyond is dropped and counted, a sanity cap
for a suspended process).  A late command is simply late.

Fail-safe: a command is valid until ``command_validity_s`` past the time it would take effect
had the controller answered at once, i.e. until
``t_ref + actuation_delay_s + actuation_jitter_s + command_validity_s`` (the delays the emulated
bus adds on purpose never expire a prompt command); a command that carries its own validity
(``valid_for_s``) expires that long past its state's sample time, never later than that rule.
When the applied command expires the holding brake engages (each velocity to zero at the
brake's deceleration) until a command that is still valid takes effect; a command already
expired when it becomes due is discarded (counted).  The expiry splits the integration, also
inside a long catch-up after this process itself was not scheduled: the stale torque is applied
up to its expiry, never beyond.

Every command goes through the actuation line (:mod:`sim_node.drive.base`, the bus path), so
that it acts from its arrival (or its due time), not from the last tick.
"""

from __future__ import annotations

from typing import Optional, Sequence

from sim_node.drive.base import Drive, JointSample


class RealtimeDrive(Drive):
    """The realtime drive; see the module docstring."""

    realtime = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        p = self.params
        # validity counted from the state's publication (or the command's arrival)
        self._bus = self._open_bus(p.actuation_delay_s + p.actuation_jitter_s + p.command_validity_s,
                                   always_act=True)

    def command(self, tau: Sequence[float], tag: int = 0, valid_for_s: Optional[float] = None) -> bool:
        """See :meth:`Drive.command`: through the actuation line, expiring at :meth:`_expiry`."""
        if not self._accepts(tau):
            return False
        now = self._clock()
        self._t_cmd_wall = now
        # simulated time runs with the wall clock since the last tick
        t_arrival = self.plant.t + (self._rest + min(max(now - self._t_wall, 0.0),
                                                     self.params.realtime_max_catch_up_s))
        t_ref = self._t_ref(tag, t_arrival)
        self._bus.act.push(t_arrival, (tuple(tau), self._expiry(tag, valid_for_s, t_ref)))
        return True

    def _expiry(self, tag: int, valid_for_s: Optional[float], t_ref: float) -> float:
        """When a command expires (simulated time).  One that carries its validity (the
        controller's ``valid_for``: the age of its state plus its prediction horizon, one period
        and a margin) expires that long after the sample time of its state (known from the tag:
        the low 32 bits of the stamp in us, within the last ~71 min); any other command
        ``validity_s`` after ``t_ref`` (the module docstring's rule)."""
        bus = self._bus
        if valid_for_s is None or not tag:
            return t_ref + bus.validity_s
        now_us = (self._stamp0_ns + int(self.plant.t * 1e9)) // 1000
        age_s = ((now_us - tag) & 0xFFFFFFFF) * 1e-6  # of the state the command was built from
        # never longer than the drive's own rule: a late loop or a skewed clock cannot make a
        # stale command valid
        return min(self.plant.t - age_s + valid_for_s, t_ref + bus.validity_s)

    def tick(self) -> Optional[JointSample]:
        """See :meth:`Drive.tick`: the whole wall-clock gap (up to the cap), split at every due
        command and expiry; the joint state through the sensor line."""
        now = self._clock()
        self._watchdog(now)
        gap = now - self._t_wall
        self._t_wall = now
        cap = self.params.realtime_max_catch_up_s
        if gap > cap:  # a suspended process: integrate the cap only
            c = self.counts
            c.paused_in_gaps_s += gap - cap
            c.dropped_s += gap - cap
            self._on_pause(gap - cap, c.dropped_s)
            gap = cap
        h = self.h
        self._rest += gap
        n = int(self._rest / h)
        self._rest -= n * h
        return self._bus_tick_end(n)
