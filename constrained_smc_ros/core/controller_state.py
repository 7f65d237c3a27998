"""The layout of ``controller_state`` (std_msgs/Float64MultiArray): one row of these fields per joint.

The message's ``layout.dim[0].label`` lists the field names in this order; its data is the rows
concatenated, joint after joint (docs/topics.md).  ``mode`` is the index of the active law in
:data:`~constrained_smc_ros.core.smc.MODE_NAMES` (0 tracking, 1 the upper constraint c1, 2 the lower
constraint c2; Algorithm 1); sigma_* in rad/s; l_*, eta_* in rad/s
(eqs. 61, 66); nu in rad/s^2 (eq. 62); tau in N m; ``position_limited`` 1 where the upper bound
in force is the position limit's (docs/position_limits.md), 2 where the lower one is, 3 both, 0
neither.
"""

from __future__ import annotations

from typing import Tuple

STATE_FIELDS: Tuple[str, ...] = ("mode", "sigma_r", "sigma_c1", "sigma_c2", "l_upper", "l_lower", "eta_upper",
                                 "eta_lower", "nu", "tau", "position_limited")
