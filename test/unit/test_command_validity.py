"""command_validity.command_hold_s: how long a command may act before a joint could reach its bound."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constrained_smc_ros.core.command_validity import command_hold_s
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S
from constrained_smc_ros.core.smc import SmcParams, law_step

finite = dict(allow_nan=False, allow_infinity=False)
joint = st.tuples(
    st.floats(-3.0, 3.0, **finite),  # v, rad/s
    st.floats(-200.0, 200.0, **finite),  # nu, rad/s^2
    st.floats(0.05, 3.5, **finite),  # l_c1
    st.floats(0.05, 3.5, **finite),  # l_c2
    st.floats(-10.0, 10.0, **finite),  # ldot_c1
    st.floats(-10.0, 10.0, **finite),  # ldot_c2
    st.floats(0.0, 30.0, **finite),  # psi
)


def _worst_excess(j, t: float, horizon: float, alt: float) -> float:
    """Largest of v(t) - l_c1(t) and -v(t) - l_c2(t) over every disturbance |d| <= psi, every
    error of the law's state up to psi * horizon, and a start from either velocity (v or alt)
    (rad/s; < 0: inside both bounds)."""
    v, a, lu, ll, du, dl, p = j
    slack = p * horizon
    return max(max(v, alt) + slack + (a + p) * t - (lu + du * t), -min(v, alt) + slack + (-a + p) * t - (ll + dl * t))


def _hold(joints, horizon: float, cap: float, alt=None) -> float:
    cols = list(zip(*joints))
    return command_hold_s(*cols, horizon_s=horizon, cap_s=cap, velocity_alt=alt)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(joint, st.floats(-3.0, 3.0, **finite)), min_size=1, max_size=7),
       st.floats(0.0, 0.02, **finite), st.floats(1e-4, 0.1, **finite), st.booleans())
def test_no_joint_can_reach_its_bound_within_the_hold_and_a_shorter_cap_would_not_bind(pairs, horizon, cap, two):
    """Inside the hold every joint stays within both bounds for every admissible disturbance,
    from either velocity; when the hold is below the cap, a slightly longer one lets the worst
    case reach a bound."""
    joints = [j for j, _ in pairs]
    alt = [w for _, w in pairs] if two else [j[0] for j in joints]
    hold = _hold(joints, horizon, cap, alt if two else None)
    assert 0.0 <= hold <= cap
    for j, w in zip(joints, alt):
        if _worst_excess(j, 0.0, horizon, w) < 0.0:  # admissible at the start: admissible throughout
            assert _worst_excess(j, hold, horizon, w) <= 1e-9 * (1.0 + abs(j[1]) + j[6])
    if 0.0 < hold < cap:  # tight: some joint reaches a bound at the hold
        assert max(_worst_excess(j, hold * (1 + 1e-6) + 1e-12, horizon, w) for j, w in zip(joints, alt)) > 0.0


def test_a_joint_far_from_its_bounds_or_moving_away_from_them_leaves_the_cap():
    assert _hold([(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0)], 0.0, 0.002) == 0.002
    # decelerating from just under the upper bound, harder than any disturbance: never reaches it
    assert _hold([(0.99, -50.0, 1.0, 1.0, 0.0, 0.0, 1.0)], 0.0, 0.002) == 0.002


def test_a_state_already_at_its_bound_and_pushing_on_gets_no_hold():
    assert _hold([(1.0, 10.0, 1.0, 1.0, 0.0, 0.0, 1.0)], 0.0, 0.002) == 0.0
    assert _hold([(-1.2, -10.0, 1.0, 1.0, 0.0, 0.0, 1.0)], 0.0, 0.002) == 0.0


def test_the_hold_is_the_headroom_over_the_closing_rate():
    # 0.07 rad/s of headroom, closing at nu + psi - ldot = 46 + 1 + 3 = 50 rad/s^2: 1.4 ms
    assert _hold([(0.43, 46.0, 0.5, 0.5, -3.0, 0.0, 1.0)], 0.0, 1.0) == pytest.approx(0.07 / 50.0, rel=1e-12)
    # the prediction's possible error (psi H = 1 * 0.01) comes off the headroom
    assert _hold([(0.43, 46.0, 0.5, 0.5, -3.0, 0.0, 1.0)], 0.01, 1.0) == pytest.approx(0.06 / 50.0, rel=1e-12)
    # from the nearer of two velocities: the sampled one 0.45 is nearer the upper bound than 0.43
    assert _hold([(0.43, 46.0, 0.5, 0.5, -3.0, 0.0, 1.0)], 0.0, 1.0, [0.45]) == pytest.approx(0.05 / 50.0, rel=1e-12)
    # the lower bound likewise, for a joint moving in -q
    assert _hold([(-0.43, -46.0, 0.5, 0.5, 0.0, -3.0, 1.0)], 0.0, 1.0) == pytest.approx(0.07 / 50.0, rel=1e-12)
    # the smallest over joints
    assert _hold([(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0), (0.43, 46.0, 0.5, 0.5, -3.0, 0.0, 1.0)], 0.0, 1.0) \
        == pytest.approx(0.0014, rel=1e-12)


@pytest.mark.parametrize("bound", [0.2, 0.5, 1.0, 3.0])
def test_at_the_paper_gains_a_law_tracking_below_its_manifold_may_be_held_longer_than_one_period(bound):
    """Algorithm 1 with the paper's gains, just below its manifold eta = l - 4 deg/s: the hold is
    at least margin / (k_r + Psi + |ldot|) > 1 ms, so a command on time at 1 kHz is never cut."""
    p = SmcParams()
    eta = bound - PAPER_MARGIN_RAD_S
    worst = math.inf
    for error in (-2.0, -0.5, -0.05, 0.0, 0.05, 0.5, 2.0):  # w - y, rad
        for ldot in (-p.eta_dot_max, 0.0, p.eta_dot_max):
            v = eta - 1e-6
            u = law_step(0.0, v, error, eta, eta, ldot, ldot, p)[0]
            worst = min(worst, command_hold_s((v,), (u,), (bound,), (bound,), (ldot,), (ldot,), (p.psi_max,),
                                              0.0, 1.0))
    assert worst > 0.001
    assert worst >= PAPER_MARGIN_RAD_S / (p.k_r + p.psi_max + p.eta_dot_max) * (1 - 1e-6)

