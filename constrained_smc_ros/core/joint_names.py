"""Joints by name: where each controlled joint stands in a message's list of names.

No ROS and no I/O in this module.
"""

from __future__ import annotations

from typing import Sequence, Tuple


def joint_indices(names: Sequence[str], joints: Sequence[str]) -> Tuple[int, ...]:
    """Where each of ``joints`` stands in a message's ``names`` (extra names are fine).

    Raises:
        ValueError: a joint of ``joints`` is missing from ``names`` or named more than once there
            (the message names the joints).
    """
    names = list(names)
    out = []
    missing = []
    for j in joints:
        k = [i for i, n in enumerate(names) if n == j]
        if not k:
            missing.append(j)
        elif len(k) > 1:
            raise ValueError(f"joint {j!r} is named {len(k)} times")
        else:
            out.append(k[0])
    if missing:
        raise ValueError(f"joints {missing} are missing")
    return tuple(out)
