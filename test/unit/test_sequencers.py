"""Tests of the Cartesian waypoint sequencer of Section IV and the joint-space sequencer
(constrained_smc_ros.core.sequencers)."""

from __future__ import annotations

import dataclasses
import math
from typing import Tuple

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constrained_smc_ros.core.funnel import funnel_bound, funnel_bound_rate
from constrained_smc_ros.core.paper import DEG, PAPER_FUNNEL_A_C, PAPER_FUNNEL_B_C, PAPER_WAYPOINTS
from constrained_smc_ros.core.sequencers import (
    JointSpaceSequencer,
    JointSpaceTask,
    JointWaypoint,
    Payload,
    WaypointSequencer,
    make_waypoints,
)
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, forward_kinematics, inverse_kinematics

MODEL = TwoLinkParams()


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


# ---------------------------------------------------------------- the Cartesian sequencer's shared interface


def test_cartesian_sequencer_interface() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    seq = WaypointSequencer(wps, MODEL, funnel_a_c=1.0, funnel_b_c=2.0, payload_force_n=100.0)
    assert seq.distance_unit == "m" and seq.distance(wps[0].q) == seq.distance_m(wps[0].q)
    assert seq.payload == Payload("B", (0.0, 100.0, 0.0)) and seq.payload.link is None
    q, qd = (0.2, -0.4), (0.3, -0.1)
    assert seq.bounds(q) == pytest.approx([funnel_bound(wps[1].q[j], q[j], 1.0, 2.0) for j in range(2)])
    bounds, rates = seq.funnel(q, qd)
    assert rates == pytest.approx([funnel_bound_rate(wps[1].q[j], q[j], qd[j], 1.0) for j in range(2)])
    # the offline loop's call with an explicit funnel still works
    assert seq.funnel(q, qd, PAPER_FUNNEL_A_C, PAPER_FUNNEL_B_C)[0] == pytest.approx(
        [funnel_bound(wps[1].q[j], q[j]) for j in range(2)])
    assert seq.describe().startswith("A (0.900, 0.100) m, B (-0.700, 0.500) m")
    assert seq.distance_text(0.0123) == "   12.3 mm"
    assert WaypointSequencer(wps, MODEL, payload_at=None).payload is None


# ---------------------------------------------------------------- the joint-space sequencer

JOINTS3 = ("a1", "a2", "a3")
#: what test_waypoint_file's valid 3-joint file parses to
TASK3 = JointSpaceTask(JOINTS3, (0.0, 0.5, -0.5), 0.01, 26.26, 10.0,
                       (JointWaypoint("B", (0.5, 0.0, 0.0)), JointWaypoint("C", (0.0, -0.5, 0.5))),
                       Payload("B", (0.0, 0.0, -2.0 * 9.81), "tool", 2.0))


def test_joint_sequencer_reach_tolerance_funnel_payload() -> None:
    seq = JointSpaceSequencer(TASK3)
    assert seq.distance_unit == "rad" and seq.joints == tuple(JOINTS3)
    assert [w.name for w in seq.waypoints] == ["start", "B", "C"] and seq.target.name == "B"
    assert seq.payload_at == "B" and seq.payload.link == "tool"
    b = (0.5, 0.0, 0.0)
    # one joint 0.0101 rad away: not reached (max over joints), even though the others are exact
    assert seq.distance((0.5, 0.0, 0.0101)) == pytest.approx(0.0101)
    assert seq.update(1.0, (0.5, 0.0, 0.0101)) is None
    # a NaN position is never "reached", wherever it stands
    for bad in ((math.nan, 0.0, 0.0), (0.5, 0.0, math.nan)):
        assert math.isnan(seq.distance(bad)) and seq.update(1.05, bad) is None
    # C's proximity does not count while B is the goal
    assert seq.update(1.1, (0.0, -0.5, 0.5)) is None
    q = (0.2, -0.3, 0.1)
    qd = (0.1, -0.2, 0.3)
    bounds, rates = seq.funnel(q, qd)
    assert bounds == pytest.approx([(26.26 * (b[j] - q[j]) ** 2 + 10.0) * DEG for j in range(3)])  # eq. (61)
    assert rates == pytest.approx([-2.0 * 26.26 * (b[j] - q[j]) * qd[j] * DEG for j in range(3)])
    assert seq.bounds(q) == bounds
    assert seq.update(2.0, (0.5 - 0.0099, 0.0099, -0.0099)) == "B"
    assert seq.target.name == "C" and not seq.done
    assert seq.update(3.0, (0.0, -0.5, 0.5)) == "C" and seq.done
    assert seq.reached == [("B", 2.0), ("C", 3.0)]
    assert seq.update(4.0, (0.0, -0.5, 0.5)) is None
    assert seq.distance_text(0.01234) == " 0.0123 rad"
    assert "B [0.500, 0.000, 0.000] rad (payload 2 kg at tool)" in seq.describe()


@given(st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=8).flatmap(
    lambda w: st.tuples(st.just(w), st.lists(st.floats(-3.0, 3.0), min_size=len(w), max_size=len(w)),
                        st.lists(st.floats(-5.0, 5.0), min_size=len(w), max_size=len(w)),
                        st.floats(1e-4, 0.5), st.floats(0.0, 100.0), st.floats(0.1, 50.0))))
@settings(max_examples=200, deadline=None)
def test_joint_sequencer_properties(case) -> None:
    """For any N, goal, state and funnel: reached iff max_j |w_j - q_j| < tol; each bound is at
    least b deg/s and equals eq. (61); the rate is the derivative of eq. (61) along qdot."""
    w, q, qd, tol, a, b = case
    n = len(w)
    task = JointSpaceTask(tuple(f"j{i}" for i in range(n)), tuple(q), tol, a, b,
                          (JointWaypoint("B", tuple(w)),), None)
    seq = JointSpaceSequencer(task)
    bounds, rates = seq.funnel(q, qd)
    assert len(bounds) == len(rates) == n
    for j in range(n):
        assert bounds[j] >= b * DEG * (1 - 1e-12)
        assert bounds[j] == pytest.approx((a * (w[j] - q[j]) ** 2 + b) * DEG)
        assert rates[j] == pytest.approx(-2.0 * a * (w[j] - q[j]) * qd[j] * DEG, abs=1e-12)
    err = max(abs(x - y) for x, y in zip(w, q))
    assert (seq.update(0.0, q) == "B") == (err < tol)
    assert seq.done == (err < tol)


def test_joint_sequencer_rejects_bad_task() -> None:
    base = TASK3
    with pytest.raises(ValueError, match="tolerance_rad"):
        JointSpaceSequencer(dataclasses.replace(base, tolerance_rad=0.0))
    with pytest.raises(ValueError, match="funnel b"):
        JointSpaceSequencer(dataclasses.replace(base, funnel_b=0.0))
    with pytest.raises(ValueError, match="funnel a"):
        JointSpaceSequencer(dataclasses.replace(base, funnel_a=-1.0))
