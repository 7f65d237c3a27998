"""Tests of the paper's constants and the funnel bound of eq. (61) (constrained_smc_ros.core.funnel)."""

from __future__ import annotations

import math

import pytest

from constrained_smc_ros.core.funnel import funnel_bound, funnel_bound_rate
from constrained_smc_ros.core.paper import DEG, PAPER_MARGIN_RAD_S, PAPER_PAYLOAD_FORCE_N, PAPER_SWITCH_DISTANCE_M


def test_paper_constants() -> None:
    assert DEG == 2.0 * math.pi / 360.0
    assert PAPER_MARGIN_RAD_S == pytest.approx(4.0 * 2.0 * math.pi / 360.0)  # eq. (66)
    assert PAPER_PAYLOAD_FORCE_N == pytest.approx(784.8)
    assert PAPER_SWITCH_DISTANCE_M == 0.005


@pytest.mark.parametrize("target", [-2.0, 0.0, 1.3])
def test_funnel_is_10_deg_s_at_waypoint(target: float) -> None:
    assert funnel_bound(target, target) == pytest.approx(10.0 * DEG)
    assert math.degrees(funnel_bound(target, target)) == pytest.approx(10.0)


@pytest.mark.parametrize("e", [-2.5, -1.0, 0.1, 0.5, 2.0])
def test_funnel_eq61(e: float) -> None:
    """l = (a_c (WP_q - q)^2 + b_c) 2 pi / 360, a_c = 26.26, b_c = 10."""
    assert funnel_bound(0.7 + e, 0.7) == pytest.approx((26.26 * e * e + 10.0) * 2.0 * math.pi / 360.0)
    assert funnel_bound(e, 0.0, a_c=1.0, b_c=2.0) == pytest.approx((e * e + 2.0) * DEG)


def test_funnel_rate_matches_finite_difference() -> None:
    """d/dt l(q(t)) along q(t) = q0 + A sin(omega t): analytic rate vs central difference."""
    target = 1.2

    def q(t: float) -> float:
        return 0.1 + 0.8 * math.sin(1.7 * t)

    def qd(t: float) -> float:
        return 0.8 * 1.7 * math.cos(1.7 * t)

    h = 1e-5
    for t in [0.0, 0.3, 0.9, 1.4, 2.2]:
        fd = (funnel_bound(target, q(t + h)) - funnel_bound(target, q(t - h))) / (2 * h)
        assert funnel_bound_rate(target, q(t), qd(t)) == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_funnel_rate_sign() -> None:
    """Moving toward the waypoint shrinks the funnel; moving away widens it."""
    assert funnel_bound_rate(1.0, 0.0, +0.5) < 0.0
    assert funnel_bound_rate(1.0, 0.0, -0.5) > 0.0
    assert funnel_bound_rate(1.0, 1.0, 3.0) == 0.0
