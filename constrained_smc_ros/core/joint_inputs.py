"""The controller's newest accepted joint state and set-point, and why a message is rejected.

Messages name their joints: the controlled ``joints`` are picked by name (other joints may be
there); a message in which one is missing or named twice, a non-finite value, or a stamp older
than the last accepted one is rejected.  No rclpy here: values come as name, position and
velocity sequences and stamps (s, ns).
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence, Tuple


class JointInputs:
    """Newest state ``q`` (rad), ``qd`` (rad/s), its stamp (s) and tag, newest set-point ``w`` (rad),
    each in ``joints`` order; None before the first accepted one."""

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = list(joints)
        self._cache: Dict[Tuple[str, ...], Optional[Tuple[int, ...]]] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the accepted values (the name cache stays)."""
        self.q: Optional[List[float]] = None
        self.qd: List[float] = []
        self.stamp_state = -math.inf
        self.tag = 0
        self.w: Optional[List[float]] = None
        self.stamp_ref = -math.inf

    def index(self, names: Sequence[str]) -> Optional[Tuple[int, ...]]:
        """Where each controlled joint is in a message's ``name`` list; ``None`` if one is missing
        or named twice (cached for 16 name lists)."""
        key = tuple(names)
        if key in self._cache:
            return self._cache[key]
        idx: Optional[Tuple[int, ...]] = None
        if all(key.count(j) == 1 for j in self.joints):
            idx = tuple(key.index(j) for j in self.joints)
        if len(self._cache) < 16:
            self._cache[key] = idx
        return idx

    def names_problem(self, names: Sequence[str]) -> str:
        """Why :meth:`index` gave None for ``names``."""
        missing = [j for j in self.joints if j not in names]
        twice = sorted({j for j in self.joints if list(names).count(j) > 1})
        return (f"missing {missing}" if missing else f"named twice {twice}") + f" of joints {self.joints}"

    def accept_state(self, names: Sequence[str], pos: Sequence[float], vel: Sequence[float],
                     idx: Optional[Tuple[int, ...]], sec: int, nanosec: int) -> str:
        """Take a joint state (``idx`` = :meth:`index` of ``names``); '' if accepted, else why not."""
        if idx is None:
            return self.names_problem(names)
        n = len(names)
        if len(pos) != n or len(vel) != n:
            return f"{n} names but {len(pos)} positions, {len(vel)} velocities"
        q = [pos[i] for i in idx]
        qd = [vel[i] for i in idx]
        if not math.isfinite(math.fsum(q) + math.fsum(qd)):  # NaN or inf anywhere in a controlled joint
            return "non-finite position or velocity"
        stamp = sec + 1e-9 * nanosec
        if stamp < self.stamp_state:
            return f"stamp {stamp:.6f} older than the last accepted one"
        self.stamp_state = stamp
        # tag of the state a command is built from (low 32 bits of its stamp in us), sent in the
        # command's layout.data_offset: lets a simulator pair each command with its state
        self.tag = ((sec * 1_000_000 + nanosec // 1000) & 0xFFFFFFFF) or 1
        self.q = q
        self.qd = qd
        return ""

    def accept_reference(self, names: Sequence[str], positions: Sequence[float], stamp: float) -> str:
        """Take a set-point (stamp in s); '' if accepted, else why not."""
        idx = self.index(names)
        if idx is None:
            return self.names_problem(names)
        if len(positions) != len(names):
            return f"{len(names)} names but {len(positions)} positions"
        w = [positions[i] for i in idx]
        if not math.isfinite(math.fsum(w)):
            return "non-finite set-point"
        if stamp < self.stamp_ref:
            return "stamp older than the last accepted one"
        self.stamp_ref = stamp
        self.w = w
        return ""


class StateWatchdog:
    """Control-timer ticks since the last accepted joint state; the state is stale after more than
    ``limit`` of them.  Ticks, not wall time: a pause of the whole machine (which also pauses the
    publisher) is not mistaken for lost feedback."""

    def __init__(self) -> None:
        self.steps = 0
        self.stale = False

    def fed(self) -> None:
        """A joint state was accepted."""
        self.steps = 0

    def tick(self, limit: int) -> Optional[bool]:
        """One timer tick: True when the state has just become stale, False when it has just come
        back, None when nothing changed."""
        self.steps += 1
        if self.steps > limit:
            if self.stale:
                return None
            self.stale = True
            return True
        return False if self.resume() else None

    def resume(self) -> bool:
        """Not stale any more; True if it was."""
        was, self.stale = self.stale, False
        return was
