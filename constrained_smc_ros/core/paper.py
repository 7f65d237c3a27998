"""The paper's numbers, once: Table I (waypoints), eq. (61) (funnel), eq. (66) (margin), g.

Units: m, rad, rad/s, deg/s as named.  Table II (the two-link robot's parameters) is
:class:`~constrained_smc_ros.models.two_link_equations.TwoLinkParams`.
"""

from __future__ import annotations

import math
from typing import Tuple

DEG = math.pi / 180.0  # rad per degree; the paper's 2 pi / 360
GRAVITY_M_S2 = 9.81  # the paper's g (eq. 70 and the payload's weight at WP-B)

#: Table I: name, x (m), y (m).
PAPER_WAYPOINTS: Tuple[Tuple[str, float, float], ...] = (
    ("A", 0.9, 0.1),
    ("B", -0.7, 0.5),
    ("C", 0.1, 0.4),
)
PAPER_FUNNEL_A_C = 26.26  # deg/s per rad^2, eq. (61)
PAPER_FUNNEL_B_C = 10.0  # deg/s, eq. (61)
PAPER_MARGIN_RAD_S = 4.0 * DEG  # eq. (66): eta = l - 4 deg/s
PAPER_PAYLOAD_FORCE_N = 80.0 * GRAVITY_M_S2  # F_y at WP-B (Section IV: an 80 kg payload)
PAPER_SWITCH_DISTANCE_M = 0.005  # a Cartesian waypoint counts as reached within this distance
