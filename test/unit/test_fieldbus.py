"""Tests of the emulated fieldbus delay line (sim_node.drive.fieldbus)."""

from __future__ import annotations

import math

import pytest

from sim_node.drive.fieldbus import DelayLine


def test_an_item_is_due_exactly_delay_later_and_not_before():
    line = DelayLine(0.002)
    assert line.push(1.0, "a") == pytest.approx(1.002)
    assert line.pop_due(1.0019) == []
    assert line.pop_due(1.002) == [(pytest.approx(1.002), "a")]
    assert len(line) == 0 and line.next_due() == math.inf


def test_zero_line_is_inactive_and_due_at_once():
    line = DelayLine()
    assert not line.active
    line.push(0.5, 1)
    assert [i for _, i in line.pop_due(0.5)] == [1]


def test_jitter_stays_in_range_keeps_order_and_is_reproducible():
    def dues(seed):
        line = DelayLine(0.001, 0.002, seed=seed)
        return [line.push(k * 1e-3, k) for k in range(2000)]

    d = dues(7)
    assert d == dues(7) and d != dues(8)
    extra = [due - k * 1e-3 - 0.001 for k, due in enumerate(d)]
    assert min(extra) >= 0.0 and max(extra) <= 0.002 + 1e-3  # in-order wait adds at most one period
    assert all(b >= a for a, b in zip(d, d[1:]))  # never overtakes
    # the in-order rule is really exercised: some jittered items waited for the one ahead
    assert sum(1 for k in range(1, 2000) if d[k] == d[k - 1]) > 0
    line = DelayLine(0.001, 0.002, seed=7)
    for k in range(2000):
        line.push(k * 1e-3, k)
    popped = [i for _, i in line.pop_due(10.0)]
    assert popped == list(range(2000))


@pytest.mark.parametrize("bad", [-1e-3, math.nan, math.inf])
def test_bad_delays_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="delay_s"):
        DelayLine(bad)
    with pytest.raises(ValueError, match="jitter_s"):
        DelayLine(0.0, bad)


def test_clear_drops_what_is_in_flight():
    line = DelayLine(0.01)
    line.push(0.0, "x")
    line.clear()
    assert line.pop_due(1.0) == [] and line.next_due() == math.inf
