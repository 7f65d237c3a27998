"""The funnel velocity bound of Section IV, eq. (61), and its time derivatives along the motion.

``l = (a_c (WP_q - q)^2 + b_c) * 2 pi / 360`` rad/s per joint toward its set-point ``WP_q``
(rad), with ``a_c`` in deg/s per rad^2 and ``b_c`` in deg/s (the paper: 26.26 and 10).
No ROS and no I/O in this module.
"""

from __future__ import annotations

from constrained_smc_ros.core.paper import DEG, PAPER_FUNNEL_A_C, PAPER_FUNNEL_B_C


def funnel_bound(target_rad: float, q_rad: float, a_c: float = PAPER_FUNNEL_A_C,
                 b_c: float = PAPER_FUNNEL_B_C) -> float:
    """Velocity bound of eq. (61), rad/s: ``(a_c (WP_q - q)^2 + b_c) * 2 pi / 360``."""
    e = target_rad - q_rad
    return (a_c * e * e + b_c) * DEG


def funnel_bound_rate(
    target_rad: float, q_rad: float, q_dot_rad_s: float, a_c: float = PAPER_FUNNEL_A_C
) -> float:
    """Analytic time derivative of eq. (61) along the motion, rad/s^2: ``-2 a_c (WP_q - q) q_dot * 2 pi/360``."""
    return -2.0 * a_c * (target_rad - q_rad) * q_dot_rad_s * DEG


def funnel_bound_curvature(
    target_rad: float, q_rad: float, q_dot_rad_s: float, q_ddot_rad_s2: float, a_c: float = PAPER_FUNNEL_A_C
) -> float:
    """Second time derivative of eq. (61) along the motion, rad/s^3:
    ``2 a_c (q_dot^2 - (WP_q - q) q_ddot) * 2 pi/360``.  Negative (the bound is concave in time,
    so its tangent runs above it) while the joint accelerates toward its set-point faster than
    ``q_dot^2 / (WP_q - q)``."""
    return 2.0 * a_c * (q_dot_rad_s * q_dot_rad_s - (target_rad - q_rad) * q_ddot_rad_s2) * DEG
