"""The drive of a simulator node, built for its sync mode (no ROS).

:func:`make_drive` is the one place a drive is built: ``params.sync`` ``lockstep``
(:class:`~sim_node.drive.lockstep.LockstepDrive`, or
:class:`~sim_node.drive.lockstep.LockstepBusDrive` with an emulated fieldbus delay) or
``realtime`` (:class:`~sim_node.drive.realtime.RealtimeDrive`).  They share the interface and
the logic of :class:`sim_node.drive.base.Drive` (brake, watchdog, command validity and hold,
stamps and tags, the fieldbus of :mod:`sim_node.drive.fieldbus`, counters), whose module
docstring has the details.
"""

from __future__ import annotations

import time
from typing import Callable

from sim_node.drive.base import Drive, DriveParams, DrivePlant, _ignore
from sim_node.drive.lockstep import LockstepBusDrive, LockstepDrive
from sim_node.drive.realtime import RealtimeDrive


def make_drive(plant: DrivePlant, n_commands: int, params: DriveParams, stamp0_ns: int = 0,
               clock: Callable[[], float] = time.monotonic,
               on_brake: Callable[[bool], None] = _ignore,
               on_pause: Callable[[float, float], None] = _ignore) -> Drive:
    """The drive of ``params.sync`` for ``plant``; the arguments are :class:`Drive`'s."""
    if params.sync == "realtime":
        cls = RealtimeDrive
    elif params.delays_active:
        cls = LockstepBusDrive
    else:
        cls = LockstepDrive
    return cls(plant, n_commands, params, stamp0_ns, clock, on_brake, on_pause)
