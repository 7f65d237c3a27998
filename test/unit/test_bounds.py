"""Tests of the bound merging (constrained_smc_ros.core.bounds): layouts, minimum, rates (eq. 11), timeouts."""

from __future__ import annotations

import math

import pytest

from constrained_smc_ros.core.bounds import BoundArbiter, BoundMessage, Bounds, parse_bounds

ETA_DOT_MAX = 6.0


def arb(**kw: object) -> BoundArbiter:
    args = dict(n_joints=2, max_velocity=[2.0, 3.0], eta_dot_max=ETA_DOT_MAX,
                sources={"a": 0.0, "b": 0.0}, fallback=0.3)
    args.update(kw)
    return BoundArbiter(**args)  # type: ignore[arg-type]


def test_parse_layouts() -> None:
    assert parse_bounds([], 2) is None
    assert parse_bounds([0.5, 0.6], 2) == ([0.5, 0.6], [0.5, 0.6], None, None)
    assert parse_bounds([0.5, 0.6, 0.7, 0.8], 2) == ([0.5, 0.6], [0.7, 0.8], None, None)
    assert parse_bounds([0.5, 0.6, 0.7, 0.8, 1, -2, 3, -4], 2) == ([0.5, 0.6], [0.7, 0.8], [1.0, -2.0], [3.0, -4.0])
    assert parse_bounds([0.0, 0.6], 2) == ([0.0, 0.6], [0.0, 0.6], None, None)  # 0: a stop


@pytest.mark.parametrize("data, match", [
    ([0.5], "3 values|1 values"),
    ([0.5, 0.6, 0.7], "3 values"),
    ([0.5, math.nan], "not finite"),
    ([0.5, math.inf, 1.0, 1.0], "not finite"),
    ([0.5, -0.0001], "must be >= 0"),
    ([0.5, 0.6, -0.1, 0.8], "must be >= 0"),
    ([0.5, 0.6, 0.7, 0.8, 0.0, math.nan, 0.0, 0.0], "not finite"),
])
def test_parse_rejects(data: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        parse_bounds(data, 2)


def test_named_bounds_unpack_as_four_lists() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6, 0.7, 0.8, 0.1, -0.2, 0.3, -0.4])
    eff = a.effective(0.0)
    assert type(eff) is Bounds and eff._fields == ("upper", "lower", "upper_dot", "lower_dot")
    up, lo, upd, lod = eff
    assert (eff.upper, eff.lower, eff.upper_dot, eff.lower_dot) == (up, lo, upd, lod)
    assert eff.lower == [0.7, 0.8] and eff.lower_dot == [0.3, -0.4]
    msg = parse_bounds([0.5, 0.6], 2)
    assert type(msg) is BoundMessage and msg.upper_dot is None and msg.lower == [0.5, 0.6]


def test_no_source_gives_ceiling() -> None:
    assert arb().effective(0.0) == ([2.0, 3.0], [2.0, 3.0], [0.0, 0.0], [0.0, 0.0])


def test_n_layout_symmetric() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6])
    assert a.effective(0.0) == ([0.5, 0.6], [0.5, 0.6], [0.0, 0.0], [0.0, 0.0])
    assert a.limiting == ["a"] * 4


def test_2n_layout_and_ceiling() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 5.0, 0.7, 0.8])  # 5.0 is above the ceiling 3.0 of joint 2
    up, lo, _, _ = a.effective(0.0)
    assert up == [0.5, 3.0] and lo == [0.7, 0.8]
    assert a.limiting == ["a", "max_velocity", "a", "a"]


def test_4n_layout_rates_used_as_is() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6, 0.7, 0.8, 0.1, -0.2, 0.3, -9.0])
    assert a.effective(0.0) == ([0.5, 0.6], [0.7, 0.8], [0.1, -0.2], [0.3, -9.0])  # not capped: given rates


def test_minimum_over_sources() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 1.0, 0.9, 1.2, 0.1, 0.2, 0.3, 0.4])
    a.update("b", 0.0, [0.8, 0.7])
    up, lo, upd, lod = a.effective(0.0)
    assert up == [0.5, 0.7] and lo == [0.8, 0.7]
    assert upd == [0.1, 0.0] and lod == [0.0, 0.0]  # the rate goes with the limiting source
    assert a.limiting == ["a", "b", "b", "b"]


def test_empty_message_clears_source() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6])
    a.effective(0.0)
    a.update("a", 0.1, [])
    up, _, upd, _ = a.effective(0.1)
    # the ceiling comes back, but no faster than the rise limit
    assert up == pytest.approx([0.5 + ETA_DOT_MAX * 0.1, 0.6 + ETA_DOT_MAX * 0.1])
    assert upd == [ETA_DOT_MAX, ETA_DOT_MAX]
    assert a.effective(10.0)[0] == [2.0, 3.0]


@pytest.mark.parametrize("bad", [[math.nan, 0.5], [math.inf, 0.5], [-1e-12, 0.5], [-1.0, 0.5], [0.5], [0.1] * 3])
def test_bad_message_rejected_and_last_valid_kept(bad: list) -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6])
    with pytest.raises(ValueError):
        a.update("a", 0.01, bad)
    assert a.rejected == {"a": 1, "b": 0}
    assert a.sources["a"].received == 1
    assert a.effective(0.01)[0] == [0.5, 0.6]


def test_rise_rate_limit_and_fall_immediate() -> None:
    a = arb(rise_rate=2.0)
    a.update("a", 0.0, [0.5, 0.6])
    a.effective(0.0)
    a.update("a", 0.01, [1.5, 0.2, 1.5, 0.2, 0.0, 0.0, 0.0, 0.0])
    up, lo, upd, lod = a.effective(0.01)
    assert up == pytest.approx([0.5 + 2.0 * 0.01, 0.2]) and upd == [2.0, 0.0]  # rise limited, fall at once
    assert a.limiting[0] == "a (rising)"
    up, _, _, _ = a.effective(0.11)
    assert up[0] == pytest.approx(0.52 + 0.2)
    assert a.effective(2.0)[0] == [1.5, 0.2]


@pytest.mark.parametrize("rise", [0.0, -1.0, 6.5, math.nan])
def test_rise_rate_validation(rise: float) -> None:
    with pytest.raises(ValueError, match="rise_rate"):
        arb(rise_rate=rise)


def test_finite_difference_rate_and_cap() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6])
    a.update("a", 0.01, [0.52, 0.59])
    _, _, upd, lod = a.effective(0.01)
    assert upd == pytest.approx([2.0, -1.0]) and lod == pytest.approx([2.0, -1.0])
    a.update("a", 0.02, [0.3, 1.59])  # -22 and +100 rad/s^2: capped at +-eta_dot_max
    _, _, upd, _ = a.effective(0.02)
    assert upd[0] == -ETA_DOT_MAX
    assert a.sources["a"].rates[1] == ETA_DOT_MAX


def test_held_bound_rate_resets_to_zero() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6])
    a.update("a", 0.01, [0.49, 0.61])
    assert a.effective(0.015)[2] == pytest.approx([-1.0, 1.0])
    assert a.effective(0.0299)[2] == pytest.approx([-1.0, 1.0])  # quiet for < 2 intervals
    assert a.effective(0.031)[2] == [0.0, 0.0]  # quiet for > 2 intervals: held, constant


def test_given_rates_are_not_reset_when_quiet() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6, 0.5, 0.6, 0.1, 0.1, 0.1, 0.1])
    a.update("a", 0.01, [0.5, 0.6, 0.5, 0.6, 0.1, 0.1, 0.1, 0.1])
    assert a.effective(1.0)[2] == [0.1, 0.1]


def test_timeout_gives_fallback() -> None:
    a = arb(sources={"a": 0.1}, rise_rate=1.0)
    a.update("a", 0.0, [0.5, 0.6])
    assert not a.timed_out("a", 0.1)
    assert a.effective(0.1)[0] == [0.5, 0.6]
    assert a.timed_out("a", 0.11)
    assert a.effective(0.11) == ([0.3, 0.3], [0.3, 0.3], [0.0, 0.0], [0.0, 0.0])
    assert a.limiting == ["a (timed out)"] * 4
    assert a.age_s("a", 0.11) == pytest.approx(0.11)
    a.update("a", 0.2, [0.5, 0.6])  # back: the bound rises from the fallback at the rise limit
    up = a.effective(0.2)[0]
    assert up == pytest.approx([0.3 + 1.0 * 0.09, 0.3 + 1.0 * 0.09])


def test_zero_timeout_never_times_out() -> None:
    a = arb()
    a.update("a", 0.0, [0.5, 0.6])
    assert not a.timed_out("a", 1e6)
    assert a.effective(1e6)[0] == [0.5, 0.6]


@pytest.mark.parametrize("kwargs, match", [
    ({"n_joints": 0}, "n_joints"),
    ({"max_velocity": [2.0]}, "max_velocity"),
    ({"max_velocity": [2.0, 0.0]}, "max_velocity"),
    ({"max_velocity": [2.0, math.inf]}, "max_velocity"),
    ({"eta_dot_max": 0.0}, "eta_dot_max"),
    ({"fallback": -1.0}, "fallback"),
    ({"sources": {"a": -1.0}}, "timeout"),
    ({"sources": {"a": math.nan}}, "timeout"),
])
def test_arbiter_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        arb(**kwargs)


def test_timed_out_source_never_raises_a_tighter_bound() -> None:
    # fallback 0.3 is above this source's 0.2: the silent source keeps 0.2, not 0.3
    a = arb(sources={"a": 0.1})
    a.update("a", 0.0, [0.2, 0.5])
    up, lo, _, _ = a.effective(0.5)
    assert up == [0.2, 0.3] and lo == [0.2, 0.3]


def test_falling_bound_with_rate_is_followed_until_the_next_message() -> None:
    a = arb()
    a.update("a", 0.0, [1.0, 1.0, 1.0, 1.0, -2.0, 0.5, -2.0, 0.5])
    up, lo, upd, _ = a.effective(0.05)  # 50 ms late: 1.0 - 2.0 * 0.05 on joint 1; rising joint 2 is held
    assert up == pytest.approx([0.9, 1.0]) and lo == pytest.approx([0.9, 1.0])
    assert upd == [-2.0, 0.5]
    # never below half the message's value
    assert a.effective(10.0)[0] == pytest.approx([0.5, 1.0])


def test_estimated_rates_are_not_extrapolated() -> None:
    a = arb()
    a.update("a", 0.0, [1.0, 1.0])
    a.update("a", 0.01, [0.99, 1.0])  # estimated rate -1 rad/s^2
    assert a.effective(0.015)[0] == pytest.approx([0.99, 1.0])


def test_extrapolation_follows_the_data_clock_not_the_wall_clock() -> None:
    a = arb()
    a.update("a", 0.0, [1.0, 1.0, 1.0, 1.0, -2.0, 0.0, -2.0, 0.0], data_time=100.0)
    # the whole machine paused 50 ms (wall clock) but no new measurement: no extrapolation
    assert a.effective(0.05, data_time=100.0)[0] == pytest.approx([1.0, 1.0])
    # measurements moved on 20 ms without a new bound: follow the rate
    assert a.effective(0.06, data_time=100.02)[0] == pytest.approx([0.96, 1.0])


def test_a_bound_received_before_any_measurement_is_not_extrapolated() -> None:
    a = arb()
    a.update("a", 0.0, [1.0, 1.0, 1.0, 1.0, -2.0, 0.0, -2.0, 0.0], data_time=-math.inf)
    assert a.effective(0.01, data_time=5.0)[0] == pytest.approx([1.0, 1.0])


# -- expected sources: a bound not heard yet is never "no bound" ---------------------------
def test_an_expected_source_counts_as_the_fallback_until_its_first_valid_message() -> None:
    a = arb(fallback=0.3)
    a.expect("a", True)
    assert a.waiting("a") and not a.waiting("b")
    assert a.effective(0.0) == ([0.3, 0.3], [0.3, 0.3], [0.0, 0.0], [0.0, 0.0])
    assert a.limiting == ["a (waiting)"] * 4
    with pytest.raises(ValueError):  # an invalid message is not a first bound
        a.update("a", 0.1, [math.nan, 1.0])
    assert a.waiting("a") and a.effective(0.1)[0] == [0.3, 0.3]
    a.update("a", 0.2, [1.0, 0.1])
    assert not a.waiting("a")
    up, lo, _, _ = a.effective(0.2)  # the rise from the fallback is rate limited (eq. 11)
    assert up == pytest.approx([0.3 + ETA_DOT_MAX * 0.1, 0.1]) and lo == up
    assert a.effective(10.0)[0] == [1.0, 0.1]


def test_a_clear_is_a_valid_first_message_and_an_unexpected_source_is_no_bound() -> None:
    a = arb(fallback=0.3)
    assert a.effective(0.0)[0] == [2.0, 3.0]  # nobody expected: the ceiling
    a.expect("b", True)
    assert a.effective(0.0)[0] == [0.3, 0.3]
    a.update("b", 0.0, [])
    assert not a.waiting("b")
    assert a.effective(100.0)[0] == [2.0, 3.0]


def test_a_fallback_above_the_ceiling_or_a_tighter_source_is_not_raised() -> None:
    a = arb(fallback=2.5)  # above joint 1's ceiling 2.0
    a.expect("a", True)
    a.update("b", 0.0, [0.1, 0.2])
    assert a.effective(0.0)[0] == [0.1, 0.2]
    a.update("b", 1.0, [])
    assert a.effective(100.0)[0] == [2.0, 2.5]
    assert a.limiting[:2] == ["max_velocity", "a (waiting)"]


def test_a_source_no_longer_expected_before_it_spoke_releases_the_fallback() -> None:
    a = arb(fallback=0.3)
    a.expect("a", True)
    assert a.effective(0.0)[0] == [0.3, 0.3]
    a.expect("a", False)  # its publisher left without a word
    assert not a.waiting("a")
    assert a.effective(100.0)[0] == [2.0, 3.0]


def test_a_zero_bound_is_a_stop_and_passes_through_the_minimum() -> None:
    a = arb()
    a.update("a", 0.0, [0.0, 0.6])
    assert a.effective(0.0)[0] == [0.0, 0.6] and a.limiting[0] == "a"
    a.update("a", 0.01, [0.5, 0.6])  # released: the bound rises from 0 at the rise limit
    up = a.effective(0.02)[0]
    assert up[0] == pytest.approx(ETA_DOT_MAX * 0.02)
