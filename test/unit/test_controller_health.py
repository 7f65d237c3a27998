"""The controller's /diagnostics status as a pure function of its counters (core/controller_health.py)."""

from __future__ import annotations

import math
from array import array

import pytest

from constrained_smc_ros.core.controller_health import (
    ERROR,
    OK,
    WARN,
    HealthSnapshot,
    LawHealth,
    PredictionHealth,
    SourceHealth,
    controller_health,
    loop_periods,
)

JOINTS = ("joint1", "joint2")


def snapshot(**changes) -> HealthSnapshot:
    base = dict(joints=JOINTS, state_received=True, stale=False, reference_received=True, state_age_s=0.001,
                sources=(SourceHealth("velocity_bounds", False, False, 0.01),
                         SourceHealth("velocity_bounds_override", False, False, math.inf)),
                fallback=0.2, incidents=(), model_error="",
                law=LawHealth(("tracking", "upper"), (1.0, 2.0), (math.inf, math.inf),
                              ((1.0, 1.0), (-1.0, -1.0), (0.0, 0.0), (0.0, 0.0)), (0.9, -0.9, 0.9, -0.9),
                              ("funnel", "funnel")),
                ticks=1000, saturations=0, clamps=0, prev=(0, 0, 0), loop=(0.001, 0.002, 999), prediction=None,
                rejected=(("joint_states", 0),))
    base.update(changes)
    return HealthSnapshot(**base)


def test_all_well_is_ok_with_the_keys():
    h = controller_health(snapshot())
    assert h.level == OK and h.message == "ok" and h.log == ()
    values = dict(h.values)
    assert values["loop_period_median_ms"] == "1.0000" and values["loop_steps_last_s"] == "999"
    assert values["mode.joint2"] == "upper" and values["bound.joint1.upper"] == "1"
    assert values["eta.joint2.lower"] == "-0.9" and values["bound.limiting"] == "funnel,funnel"
    assert values["delay_compensation"] == "false" and values["velocity_bounds.waiting"] == "false"
    assert values["rejected.joint_states"] == "0"


def test_waiting_stale_and_incidents_raise_the_level():
    assert controller_health(snapshot(state_received=False)).level == WARN
    h = controller_health(snapshot(stale=True))
    assert h.level == ERROR and "stale" in h.message
    h = controller_health(snapshot(sources=(SourceHealth("velocity_bounds", True, False, math.inf),)))
    assert h.level == WARN and "waiting for its first bound, fallback 0.2 rad/s" in h.message
    h = controller_health(snapshot(incidents=("x: publisher of type a, not B",)))
    assert h.level == ERROR and dict(h.values)["incident.0"] == "x: publisher of type a, not B"
    h = controller_health(snapshot(law=None, model_error="waiting for robot_description"))
    assert h.level == WARN and "waiting for robot_description: no command" in h.message
    assert controller_health(snapshot(law=None, model_error="robot_description rejected: x")).level == ERROR


def test_counts_in_the_period_and_log_lines():
    h = controller_health(snapshot(ticks=2000, saturations=5, clamps=3, prev=(1000, 2, 3)))
    assert h.level == WARN and "effort saturated in 3 of 1000 steps" in h.message and h.log == ()
    h = controller_health(snapshot(clamps=4, prev=(0, 0, 3)))
    assert "eta clamped in 1 steps" in h.message and h.log[0][0] == "warn"
    pred = PredictionHealth(3, 1, 0.02, 0.5, (0.001, 0.002), 0.003, 0.002)
    h = controller_health(snapshot(prediction=pred))
    assert h.level == WARN and "2 joint states older than max_prediction_horizon" in h.message
    assert dict(h.values)["prediction_horizon_ms"] == "3.0000" and "2 joint states were older" in h.log[0][1]


def test_peak_torque_above_the_effort_limit_warns():
    law = LawHealth(("tracking", "tracking"), (60.0, 1.0), (50.0, 50.0), None, (0.0,) * 4, ())
    h = controller_health(snapshot(law=law))
    assert h.level == WARN and "joint1 60 > 50 N m" in h.message and "bound.limiting" not in dict(h.values)


def test_loop_periods_of_the_last_second():
    ticks = array("d", [0.0] * 8)
    median, worst, n = loop_periods(ticks, 2)
    assert math.isnan(median) and math.isnan(worst) and n == 0
    for k, t in enumerate((10.0, 10.001, 10.002, 10.003, 10.008)):
        ticks[k] = t
    median, worst, n = loop_periods(ticks, 5)
    assert n == 4 and median == pytest.approx(0.001) and worst == pytest.approx(0.005)
    for k in range(8, 13):  # the ring wrapped: ticks older than 1 s before the newest are left out
        ticks[k & 7] = 12.0 + 0.001 * k
    assert loop_periods(ticks, 13)[2] == 4
