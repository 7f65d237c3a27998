"""A synthetic N-joint trace (a Panda-like arm through two joint-space waypoints) for the
plotting and bag tests: every field distinct per joint, so a column mix-up shows."""

from __future__ import annotations

import math
from typing import Optional, Sequence

from constrained_smc_ros.analysis.trace import Trace
from constrained_smc_ros.core.paper import DEG

PANDA_JOINTS = [f"panda_joint{j}" for j in range(1, 8)]


def synthetic_trace(joints: Sequence[str] = PANDA_JOINTS, duration_s: float = 3.0, dt_s: float = 0.002,
                    payload_link: Optional[str] = "panda_link8") -> Trace:
    """From ``start`` to B (reached at half time, payload there) to C (reached at the last sample)."""
    n = len(joints)
    start = [0.1 * j for j in range(n)]
    b = [s + 0.4 + 0.05 * j for j, s in enumerate(start)]
    c = [v - 0.6 + 0.03 * j for j, v in enumerate(b)]
    steps = int(round(duration_s / dt_s))
    t_b = steps // 2 * dt_s
    tr = Trace.empty(["start", "B", "C"], [], joint_names=joints, waypoint_q=[start, b, c])
    tr.payload_link = payload_link
    for k in range(steps + 1):
        t = k * dt_s
        first = t < t_b
        w = b if first else c
        a, z = (start, b) if first else (b, c)
        s = (t if first else t - t_b) / t_b  # 0 .. 1 in the segment
        blend = 0.5 - 0.5 * math.cos(math.pi * s)
        q = [a[j] + (z[j] - a[j]) * blend for j in range(n)]
        qd = [(z[j] - a[j]) * 0.5 * math.pi * math.sin(math.pi * s) / t_b for j in range(n)]
        lu = [(26.26 * (w[j] - q[j]) ** 2 + 10.0) * DEG for j in range(n)]
        ll = [v * (1.0 + 0.01 * j) for j, v in enumerate(lu)]
        eu = [v - 4.0 * DEG for v in lu]
        el = [v - 4.0 * DEG for v in ll]
        tau = [math.sin(t + j) * (10.0 + j) for j in range(n)]
        mode = [(k // 50 + j) % 3 for j in range(n)]
        sr = [0.01 * math.cos(3 * t + j) for j in range(n)]
        s1 = [qd[j] - eu[j] for j in range(n)]
        s2 = [-qd[j] - el[j] for j in range(n)]
        tr.append(t, q, qd, w, lu, ll, eu, el, tau, mode, sr, s1, s2)
    tr.t_waypoints = {"B": t_b, "C": steps * dt_s}
    tr.t_payload = t_b
    return tr
