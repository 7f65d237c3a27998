"""Tests of the funnel bound (eq. 61) and the waypoint sequencer of Section IV (constrained_smc_ros.waypoints)."""

from __future__ import annotations

import math
from typing import Tuple

import pytest

from constrained_smc_ros.two_link import TwoLinkParams, forward_kinematics, inverse_kinematics
from constrained_smc_ros.waypoints import (
    DEG,
    PAPER_MARGIN_RAD_S,
    PAPER_PAYLOAD_FORCE_N,
    PAPER_SWITCH_DISTANCE_M,
    PAPER_WAYPOINTS,
    WaypointSequencer,
    funnel_bound,
    funnel_bound_rate,
    make_waypoints,
)

MODEL = TwoLinkParams()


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


def _q_at_distance(target_xy: Tuple[float, float], d: float) -> Tuple[float, float]:
    return inverse_kinematics(target_xy[0] + d, target_xy[1], MODEL)


def test_make_waypoints_table_i() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    assert [w.name for w in wps] == ["A", "B", "C"]
    for w in wps:
        assert forward_kinematics(w.q[0], w.q[1], MODEL) == pytest.approx((w.x, w.y), abs=1e-12)
        assert w.q[1] < 0.0


@pytest.mark.parametrize("spec, match", [
    ((("A", 0.9, 0.1),), "at least two"),
    ((("A", 0.9, 0.1), ("A", 0.1, 0.4)), "unique"),
    ((("A", 0.9, 0.1), ("Z", 2.0, 0.0)), "waypoint Z"),
])
def test_make_waypoints_rejects(spec: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_waypoints(spec, MODEL)


def test_sequencer_switches_below_5_mm_in_order() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    seq = WaypointSequencer(wps, MODEL)
    assert seq.target.name == "B" and not seq.done
    b, c = (wps[1].x, wps[1].y), (wps[2].x, wps[2].y)
    # 5.1 mm from B: not yet; and C's proximity does not count while B is the goal
    assert seq.update(1.0, _q_at_distance(b, 0.0051)) is None
    assert seq.update(1.1, wps[2].q) is None
    assert seq.distance_m(_q_at_distance(b, 0.0051)) == pytest.approx(0.0051, abs=1e-9)
    # 4.9 mm: reached
    assert seq.update(2.0, _q_at_distance(b, 0.0049)) == "B"
    assert seq.target.name == "C"
    assert seq.update(2.5, _q_at_distance(c, 0.0049)) == "C"
    assert seq.done
    assert seq.reached == [("B", 2.0), ("C", 2.5)]
    assert seq.update(3.0, wps[2].q) is None  # done: nothing more
    assert seq.target.name == "C"


def test_sequencer_custom_switch_distance() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    seq = WaypointSequencer(wps, MODEL, switch_distance_m=0.02)
    assert seq.update(0.0, _q_at_distance((wps[1].x, wps[1].y), 0.015)) == "B"


def test_sequencer_funnel_toward_active_goal() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    seq = WaypointSequencer(wps, MODEL)
    q, qd = (0.2, -0.4), (0.3, -0.1)
    bounds, rates = seq.funnel(q, qd)
    assert bounds == pytest.approx([funnel_bound(wps[1].q[j], q[j]) for j in range(2)])
    assert rates == pytest.approx([funnel_bound_rate(wps[1].q[j], q[j], qd[j]) for j in range(2)])


@pytest.mark.parametrize("payload_at", ["A", "Z", ""])
def test_sequencer_rejects_payload_at(payload_at: str) -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    with pytest.raises(ValueError, match="payload_at"):
        WaypointSequencer(wps, MODEL, payload_at=payload_at)


@pytest.mark.parametrize("payload_at", ["B", "C", None])
def test_sequencer_accepts_payload_at(payload_at: str) -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    assert WaypointSequencer(wps, MODEL, payload_at=payload_at).payload_at == payload_at


@pytest.mark.parametrize("d", [0.0, -0.005, math.nan, math.inf])
def test_sequencer_rejects_switch_distance(d: float) -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    with pytest.raises(ValueError, match="switch_distance_m"):
        WaypointSequencer(wps, MODEL, switch_distance_m=d)
