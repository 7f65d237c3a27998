"""A fieldbus's timing, emulated (no ROS): items that take effect a delay after they are sent.

:class:`DelayLine` is a first-in first-out line: an item pushed at time ``t`` becomes due at
``t + delay + U(0, jitter)``, but never before the item pushed ahead of it (a bus delivers in
order; a jittered item that would overtake waits for the one before it).  The simulators use one
line for torque commands (``actuation_delay_s``, ``actuation_jitter_s``) and one for joint states
(``sensor_delay_s``); the offline runs use the same class, so the delay a test measures offline
is the delay the ROS simulators apply.

Times are in seconds on any one clock (simulated time in the simulators and offline runs).
"""

from __future__ import annotations

import math
import random
from collections import deque
from typing import Deque, Generic, List, Optional, Tuple, TypeVar

T = TypeVar("T")


def check_delay(name: str, value: float) -> float:
    """``value`` as a float if it is a finite delay >= 0 s (``ValueError`` naming ``name`` otherwise)."""
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be a finite delay >= 0 s, got {value!r}")
    return v


class DelayLine(Generic[T]):
    """In-order delay of ``delay_s`` plus a uniform random ``0..jitter_s`` per item (s).

    ``seed`` makes the jitter reproducible.  With both delays zero an item is due when pushed.
    """

    def __init__(self, delay_s: float = 0.0, jitter_s: float = 0.0, seed: Optional[int] = 0) -> None:
        self.delay_s = check_delay("delay_s", delay_s)
        self.jitter_s = check_delay("jitter_s", jitter_s)
        self._rng = random.Random(seed)
        self._line: Deque[Tuple[float, T]] = deque()
        self._last_due = -math.inf

    @property
    def active(self) -> bool:
        """True if the line delays anything (a zero line can be bypassed)."""
        return self.delay_s > 0.0 or self.jitter_s > 0.0

    def __len__(self) -> int:
        return len(self._line)

    def push(self, t_s: float, item: T) -> float:
        """Send ``item`` at ``t_s``; returns the time it becomes due."""
        due = t_s + self.delay_s
        if self.jitter_s > 0.0:
            due += self._rng.uniform(0.0, self.jitter_s)
        if due < self._last_due:  # in order: never overtake the item ahead
            due = self._last_due
        self._last_due = due
        self._line.append((due, item))
        return due

    def next_due(self) -> float:
        """When the oldest item in the line becomes due (``inf`` if the line is empty)."""
        return self._line[0][0] if self._line else math.inf

    def pop_due(self, t_s: float) -> List[Tuple[float, T]]:
        """Remove and return, oldest first, every ``(due, item)`` due at or before ``t_s``."""
        line = self._line
        out: List[Tuple[float, T]] = []
        while line and line[0][0] <= t_s + 1e-12:
            out.append(line.popleft())
        return out

    def clear(self) -> None:
        """Drop everything in flight (e.g. the brake engaged)."""
        self._line.clear()
