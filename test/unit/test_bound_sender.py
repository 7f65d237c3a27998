"""Send-on-delta of the funnel bound (constrained_smc_ros.core.bound_sender): the receiver model is the
arbiter's own rule, what a message carries, when one is sent, and, over synthetic funnels and the
offline paper scenario, that the controller's bound never rises above the true funnel."""

from __future__ import annotations

import math
import random
from collections import deque
from typing import Callable, Deque, Dict, List, Tuple

import pytest

from benchmarks.section_scenario_cpu import OFFLINE_START_S, offline_bound_stream
from constrained_smc_ros.core.bound_sender import (
    GUARD_RAD_S,
    MAX_CHORD_RATE_RAD_S2,
    BoundSender,
    FunnelStream,
    SendOnDeltaParams,
)
from constrained_smc_ros.core.bounds import BoundArbiter, follow_bound
from constrained_smc_ros.core.funnel import funnel_bound, funnel_bound_curvature, funnel_bound_rate
from constrained_smc_ros.core.paper import PAPER_FUNNEL_A_C, PAPER_WAYPOINTS
from constrained_smc_ros.core.sequencers import WaypointSequencer, make_waypoints
from constrained_smc_ros.models.two_link_equations import TwoLinkParams

P = SendOnDeltaParams()  # heartbeat 20 ms, tolerance 2 mrad/s, latency 1 ms
DT = 0.001


def test_follow_bound_is_the_arbiters_rule() -> None:
    """The arbiter follows a 4N message exactly as follow_bound says: falling bounds along their
    rate by the data clock, not below half; rising and constant bounds held."""
    bounds, rates = [1.0, 0.8, 0.5, 0.3], [-3.0, 0.7, -0.01, 0.0]
    a = BoundArbiter(2, [5.0, 5.0], 6.0, {"f": 0.0}, fallback=0.2)
    a.update("f", 0.0, bounds + rates, data_time=10.0)
    for lag in (0.0, 0.003, 0.1, 0.5, 2.0):
        up, lo, _, _ = a.effective(0.0, data_time=10.0 + lag)  # t_s fixed: no rise limit in the way
        lag_s = (10.0 + lag) - 10.0  # as the arbiter computes it
        assert up + lo == [follow_bound(b, r, lag_s) for b, r in zip(bounds, rates)]
    assert follow_bound(1.0, -3.0, 0.1) == pytest.approx(0.7)
    assert follow_bound(1.0, -3.0, 1.0) == 0.5 and follow_bound(1.0, 2.0, 1.0) == 1.0
    assert follow_bound(1.0, -3.0, -0.1) == 1.0


def test_funnel_curvature_is_the_second_derivative_along_a_motion() -> None:
    """funnel_bound_curvature against a central difference of eq. (61) along q(t) = q0 + v t + a t^2 / 2."""
    w, q0, v, acc, h = 1.2, 0.3, 0.8, -2.5, 1e-4

    def l_at(t: float) -> float:
        return funnel_bound(w, q0 + v * t + 0.5 * acc * t * t)

    numeric = (l_at(h) - 2.0 * l_at(0.0) + l_at(-h)) / (h * h)
    assert funnel_bound_curvature(w, q0, v, acc) == pytest.approx(numeric, rel=1e-5)
    assert funnel_bound_rate(w, q0, v) == pytest.approx((l_at(h) - l_at(-h)) / (2 * h), rel=1e-6)
    # accelerating toward the set-point from rest: concave in time
    assert funnel_bound_curvature(w, q0, 0.0, 3.0) < 0.0 < funnel_bound_curvature(w, q0, 0.5, -3.0)
    # the sequencer's written-out form is the same
    seq = _paper_seq()
    q, qd, qdd = [0.1, -0.4], [0.7, -0.2], [-1.5, 4.0]
    bounds, rates, curvatures = seq.funnel_curved(q, qd, qdd)
    assert (bounds, rates) == seq.funnel(q, qd)
    assert curvatures == pytest.approx([funnel_bound_curvature(seq.target.q[j], q[j], qd[j], qdd[j]) for j in range(2)],
                                       rel=1e-14)


def test_a_message_is_the_chord_over_the_heartbeat_shifted_by_the_latency() -> None:
    s = BoundSender(P)
    out = s.update(1.0, 50.0, [1.0, 0.5, 0.4], [-1.5, -0.2, 0.3], [-20.0, 4.0, -2.0])
    assert out is not None and s.sent["first"] == 1
    b, r = out
    # concave: the chord of the second-order expansion over 20 ms; convex: the tangent
    assert r == pytest.approx([-1.5 - 10.0 * 0.02, -0.2, 0.3 - 0.02])
    # falling: shifted by what it falls in the 1 ms reception allowance; all below by the guard
    assert b == pytest.approx([1.0 - 1.7 * 0.001 - GUARD_RAD_S, 0.5 - 0.2 * 0.001 - GUARD_RAD_S, 0.4 - GUARD_RAD_S])
    # the receiver model: held for the allowance, then falling along the rate
    assert s.model(0, 1.0005) == b[0] and s.model(0, 1.011) == pytest.approx(b[0] - 1.7 * 0.01)
    # a chord never steeper than eq. (11)'s 6 rad/s^2 unless the funnel is (a noisy acceleration)
    _, r = s.update(1.001, 50.001, [1.0, 1.0], [-1.0, -7.0], [-1e4, -1e4], force="target")
    assert r == [-MAX_CHORD_RATE_RAD_S2, -7.0]


def test_heartbeat_by_stamps_and_by_wall_time() -> None:
    s = BoundSender(P)
    flat = ([0.5], [0.0], [0.0])
    assert s.update(0.0, 0.0, *flat) is not None
    sent = [k for k in range(1, 100) if s.update(k * DT, k * DT, *flat) is not None]
    assert sent == [20, 40, 60, 80] and s.sent["heartbeat"] == 4
    # the world paused: stamps stand still, wall time goes on (the controller's timeout is wall time)
    assert s.update(0.0995, 0.0995, *flat) is None and s.update(0.0995, 0.0999, *flat) is None
    assert s.update(0.0995, 0.1001, *flat) is not None and s.sent["heartbeat"] == 5


def test_forced_reasons_and_stamps_going_back() -> None:
    s = BoundSender(P)
    flat = ([0.5], [0.0], [0.0])
    s.update(1.0, 0.0, *flat)
    assert s.update(1.001, 0.001, *flat, force="target") is not None and s.sent["target"] == 1
    assert s.update(0.5, 0.002, *flat) is not None and s.sent["stamp"] == 1  # a restarted robot
    assert s.update(0.501, 0.003, *flat) is None


def test_conservative_once_the_view_is_the_tolerance_below_the_truth() -> None:
    """A rising truth (the view holds): sent at the first state where the gap exceeds the tolerance."""
    s = BoundSender(P)
    rate = 0.5  # rad/s^2: the gap grows 0.5 mrad/s per period
    s.update(0.0, 0.0, [0.5], [rate], [0.0])
    first = next(k for k in range(1, 20) if s.update(k * DT, k * DT, [0.5 + rate * k * DT], [rate], [0.0]))
    gap_at = [0.5 + rate * k * DT - (0.5 - GUARD_RAD_S) for k in (first - 1, first)]
    assert gap_at[0] <= P.tolerance_rad_s < gap_at[1] and s.sent["conservative"] == 1


def test_unsafe_is_sent_as_soon_as_the_truth_bends_away() -> None:
    """The truth starts to fall faster than the message said (its curvature steps to -400 rad/s^3
    after 5 ms): sent at the first state that shows it, not at the one before, where the
    look-ahead (one period plus the allowance) still had room."""
    s = BoundSender(P)
    l0, r0, c = 1.0, -0.5, -400.0

    def truth(t: float) -> Tuple[List[float], List[float], List[float]]:
        u = max(0.0, t - 0.0055)
        return [l0 + r0 * t + 0.5 * c * u * u], [r0 + c * u], [c if u > 0.0 else 0.0]

    s.update(0.0, 0.0, *truth(0.0))
    sent = [k for k in range(1, 20) if s.update(k * DT, k * DT, *truth(k * DT)) is not None]
    assert sent[0] == 6 and s.sent["unsafe"] >= 1


def _run_synthetic(funnel: Callable[[float], Tuple[float, float, float]], lag: int, seconds: float
                   ) -> Tuple[float, Dict[str, float]]:
    """Sender and arbiter on a synthetic funnel (value, rate, curvature of time), 1 kHz states,
    messages taken when the receiver's newest state is ``lag`` periods newer; the worst
    (receiver bound - truth) and the messages sent."""
    s = BoundSender(P)
    a = BoundArbiter(1, [10.0], 6.0, {"f": 0.1}, fallback=0.2)
    queue: Deque[Tuple[int, List[float], float]] = deque()
    worst = -math.inf
    for k in range(int(round(seconds / DT))):
        t = k * DT
        lb, ld, ldd = funnel(t)
        out = s.update(t, t, [lb], [ld], [ldd])
        if out is not None:
            queue.append((k + lag + 1, out[0] + out[0] + out[1] + out[1], (k + lag) * DT) if k
                         else (0, out[0] * 2 + out[1] * 2, 0.0))
        while queue and queue[0][0] <= k:
            _, data, td = queue.popleft()
            a.update("f", td, data, td)
        up, lo, _, _ = a.effective(t, t)
        worst = max(worst, up[0] - lb, lo[0] - lb)
    return worst, {reason: n / seconds for reason, n in s.sent.items() if n}


def _waves(seed: int, omega_max: float) -> Callable[[float], Tuple[float, float, float]]:
    """A random smooth funnel: 1 rad/s plus three sines (0.05 to 0.3 rad/s, up to ``omega_max``
    rad/s): value, rate and curvature of time, concave and convex stretches."""
    rng = random.Random(seed)
    waves = [(rng.uniform(0.05, 0.3), rng.uniform(0.5, omega_max), rng.uniform(0.0, 6.3)) for _ in range(3)]

    def funnel(t: float) -> Tuple[float, float, float]:
        return (1.0 + sum(a * math.sin(w * t + p) for a, w, p in waves),
                sum(a * w * math.cos(w * t + p) for a, w, p in waves),
                -sum(a * w * w * math.sin(w * t + p) for a, w, p in waves))

    return funnel


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("lag", [0, 1])
def test_the_receiver_never_rises_above_a_smooth_funnel(seed: int, lag: int) -> None:
    """Funnels as smooth as the paper's (rates up to 1.5 rad/s^2, curvature up to 3 rad/s^3):
    with messages taken up to the allowance late, the arbiter's bound stays below the truth at
    every state.  The heartbeat sets the rate while the funnel falls; while it rises the arbiter
    holds the bound (it never extrapolates upward), so a message follows every
    ``tolerance / rate`` (``conservative``: about half the time here, rare in the paper's run)."""
    worst, per_s = _run_synthetic(_waves(seed, 3.0), lag, 4.0)
    print(f"seed {seed} lag {lag}: worst {worst:.2e} rad/s, messages/s {per_s}")
    assert worst < 0.0
    assert per_s["heartbeat"] + per_s.get("unsafe", 0.0) < 60.0


@pytest.mark.parametrize("seed", range(4))
def test_a_jerky_funnel_gets_more_messages_and_stays_safe(seed: int) -> None:
    """Curvature up to 40 rad/s^3 that changes sign within tens of milliseconds: the chord goes
    stale before the heartbeat (too low: ``conservative``, or too high: ``unsafe``), more messages
    make up the difference, and the bound stays below."""
    worst, per_s = _run_synthetic(_waves(seed, 12.0), 1, 4.0)
    print(f"seed {seed}: worst {worst:.2e} rad/s, messages/s {per_s}")
    assert worst < 0.0 and sum(per_s.values()) > 100.0


def test_a_stream_that_ignores_the_latency_is_caught() -> None:
    """The same check with messages taken later than the allowance: the bound does rise above the
    truth (the test can see what it guards against)."""
    worst, _ = _run_synthetic(lambda t: (2.0 - 1.5 * t, -1.5, 0.0), 3, 1.0)  # 3 periods, allowance 1
    assert worst > 1e-3


def _paper_seq() -> WaypointSequencer:
    model = TwoLinkParams()
    return WaypointSequencer(make_waypoints(PAPER_WAYPOINTS, model), model)


def test_funnel_stream_off_is_the_analytic_funnel_at_every_state() -> None:
    seq = _paper_seq()
    stream = FunnelStream(seq, P, enabled=False)
    q, qd = [0.4, -0.8], [0.3, -0.2]
    lb, r = seq.funnel(q, qd)
    for k in range(5):
        assert stream.on_state(k * DT, k * DT, q, qd) == lb + lb + r + r
    assert stream.sent["every_state"] == 5 and stream.sender.total == 5


def test_funnel_stream_sends_on_a_new_waypoint_and_estimates_the_acceleration() -> None:
    seq = _paper_seq()
    stream = FunnelStream(seq, P)
    q = list(seq.waypoints[0].q)
    assert stream.on_state(0.0, 0.0, q, [0.0, 0.0]) is not None and stream.sent["first"] == 1
    assert stream.on_state(0.0, 0.0005, q, [0.0, 0.0]) is None  # a repeated state
    assert stream.on_state(0.0, 0.0006, q, [0.0, 0.0], force="start") is not None  # right before the set-point
    assert stream.sent["start"] == 1
    stream.on_state(0.001, 0.001, q, [0.002, -0.001])
    assert stream.acceleration(0.002, [0.004, -0.002]) == pytest.approx([2.0, -1.0])
    seq.index += 1  # the sequencer switched to C
    data = stream.on_state(0.003, 0.003, q, [0.006, -0.003])
    assert data is not None and stream.sent["target"] == 1
    w = seq.target.q
    expected = [funnel_bound(w[j], q[j]) for j in range(2)]
    assert data[:2] == pytest.approx(expected, abs=2e-4) and data[:2] == data[2:4]
    c = funnel_bound_curvature(w[0], q[0], 0.006, 2.0, PAPER_FUNNEL_A_C)  # (0.006 - 0.004) / 1 ms
    assert data[4] == pytest.approx(funnel_bound_rate(w[0], q[0], 0.006) + (0.5 * c * P.heartbeat_s if c < 0 else 0.0))


@pytest.mark.parametrize("kwargs, match", [
    ({"heartbeat_s": 0.0}, "heartbeat_s"), ({"tolerance_rad_s": -1.0}, "tolerance_rad_s"),
    ({"tolerance_rad_s": GUARD_RAD_S}, "above the guard"), ({"latency_s": -0.001}, "latency_s"),
    ({"latency_s": 0.02}, "below heartbeat_s"), ({"heartbeat_s": math.nan}, "heartbeat_s"),
])
def test_parameter_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SendOnDeltaParams(**kwargs)


# -- the offline paper scenario, closed loop --------------------------------------------------------
@pytest.fixture(scope="module")
def offline_runs():
    return {(on, lag): offline_bound_stream(send_on_delta=on, lag=lag) for on, lag in
            ((False, 0), (True, 0), (True, 1), (False, 1))}


@pytest.mark.parametrize("lag", [0, 1])
def test_offline_scenario_the_controllers_bound_never_exceeds_the_funnel(offline_runs, lag: int) -> None:
    """The paper scenario with the controller obeying the send-on-delta stream through its
    arbiter, messages taken up to the 1 ms allowance late.  After the first 10 ms the controller's
    bound is below the true funnel at every state by at least the guard; in the first
    milliseconds, before any acceleration is known (the first message is computed at rest), it
    can be above by ``|l_ddot| ((lag + 1) T)^2 / 2`` minus the guard: documented at <= 2.5e-4 rad/s,
    while |qdot| is still far below l."""
    r = offline_runs[(True, lag)]
    print(r)
    assert r["completed"] and max(r["max_velocity_ratio"]) < 1.0
    assert r["worst_excess_after_start_rad_s"] <= -GUARD_RAD_S + 1e-12
    assert r["worst_excess_rad_s"] <= 2.5e-4 and r["worst_excess_t_s"] < OFFLINE_START_S
    assert r["messages_per_s"] < 60.0  # 1000 before
    assert r["sent"]["heartbeat"] > 0.9 * r["messages"]  # the heartbeat sets the rate


def test_offline_scenario_finishes_as_fast_as_with_bounds_at_every_state(offline_runs) -> None:
    """Within 10 ms of the every-state stream to C, B likewise."""
    off, on = offline_runs[(False, 0)], offline_runs[(True, 0)]
    assert abs(on["t_c_s"] - off["t_c_s"]) <= 0.010 and abs(on["t_b_s"] - off["t_b_s"]) <= 0.010


def test_offline_scenario_every_state_stream_is_above_the_funnel_when_late(offline_runs) -> None:
    """What the allowance buys: the every-state stream, taken one period late, leaves the controller
    above the funnel by |l_dot| T (milli-rad/s)."""
    assert offline_runs[(False, 1)]["worst_excess_after_start_rad_s"] > 1e-3
    assert offline_runs[(True, 1)]["worst_excess_after_start_rad_s"] < 0.0
