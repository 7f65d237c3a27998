"""An independent check of a run with people: the least S - S_p over recorded joint states, with
Pinocchio forward kinematics of the Panda's link origins and their midpoints, each point's
velocity by finite differences, the capsule and ISO/TS 15066's S_p written out here (not the
package's own arithmetic in core/separation.py)."""

from __future__ import annotations

import math
from typing import Callable, List, Sequence, Tuple

import numpy as np
import pinocchio as pin

from constrained_smc_ros.models.presets import preset_urdf

#: (x, y, radius, height) of each person present at a time (m)
PeopleAt = Callable[[float], List[Tuple[float, float, float, float]]]


def least_margin(times: Sequence[float], qs: Sequence[Sequence[float]], people_at: PeopleAt, *,
                 person_speed: float = 1.6, reaction_time: float = 0.15, deceleration: float = 1.0,
                 uncertainty: float = 0.1, link_radius: float = 0.08, step: int = 5,
                 stamps: Sequence[float] = ()) -> float:
    """min over samples, points and people of S - S_p(v_r) (m), every ``step``-th sample.
    ``times`` place the samples against the people; ``stamps`` (default ``times``), on the arm's
    own clock, give the points' velocities (a recorder's receive times come in bursts)."""
    stamps = stamps or times
    model = pin.buildModelFromXML(preset_urdf("panda"))
    data = model.createData()
    frames = [model.getFrameId(f"panda_link{i}") for i in range(1, 9)]
    q_full = pin.neutral(model)
    least, prev = math.inf, None
    for k in range(0, len(times), step):
        q_full[:7] = qs[k]
        pin.framesForwardKinematics(model, data, q_full)
        origins = [np.array(data.oMf[f].translation) for f in frames]
        pts = np.array(origins + [(x + y) / 2 for x, y in zip(origins, origins[1:])])
        if prev is not None and stamps[k] > prev[0]:
            vel = (pts - prev[1]) / (stamps[k] - prev[0])
            for x, y, radius, height in people_at(times[k]):
                for p, v in zip(pts, vel):
                    gap = np.array([x, y, min(max(p[2], 0.0), height)]) - p
                    s = float(np.linalg.norm(gap)) - radius - link_radius
                    v_r = max(0.0, float(v @ gap) / float(np.linalg.norm(gap)))
                    s_p = (person_speed * (reaction_time + v_r / deceleration) + v_r * reaction_time
                           + v_r ** 2 / (2 * deceleration) + uncertainty)
                    least = min(least, s - s_p)
        prev = (stamps[k], pts)
    return least
