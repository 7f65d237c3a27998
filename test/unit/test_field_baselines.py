"""The field's baselines of benchmarks/field_baselines (issue 21): the real libraries are called every
cycle, the limiters follow ros2_control's rules, TOPP-RA meets the bang-bang closed form, and this
controller holds the bound in the comparison's loop exactly as in the offline loop."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benchmarks.field_baselines.cases import Case, paper_rig
from benchmarks.field_baselines.limiters import clamp, saturation_effort_limits, soft_effort_limits
from benchmarks.field_baselines.loop import run_case
from benchmarks.field_baselines.methods import METHODS, soft_k_velocity
from benchmarks.field_baselines.toppra_limit import bang_bang_time, segment_time
from constrained_smc_ros.core.paper import DEG
from sim_node.loops.paper import ScenarioConfig, run_scenario

SHORT_S = 0.2  # a short run: 201 control periods at 1 kHz


class Counting:
    """Delegates to ``inner`` and counts the calls of method ``name``."""

    def __init__(self, inner: object, name: str) -> None:
        self._inner = inner
        self._name = name
        self.calls = 0

    def __getattr__(self, attr: str):
        target = getattr(self._inner, attr)
        if attr != self._name:
            return target

        def counted(*args, **kwargs):
            self.calls += 1
            return target(*args, **kwargs)

        return counted


def _run_counting(method: str, attr: str, name: str):
    built = []

    def make(rig, case):
        c = METHODS[method](rig, case)
        setattr(c, attr, Counting(getattr(c, attr), name))
        steps = Counting(c, "step")
        built.append((c, steps))
        return steps

    run_case(paper_rig(SHORT_S), Case("base"), make)
    c, steps = built[0]
    return getattr(c, attr).calls, steps.calls


def test_ruckig_is_updated_every_control_period():
    updates, steps = _run_counting("ruckig_ct", "otg", "update")
    assert steps == round(SHORT_S * 1000) + 1
    assert updates == steps


def test_cbf_qp_is_solved_every_control_period():
    solves, steps = _run_counting("cbf_qp", "qp", "solve")
    assert steps == round(SHORT_S * 1000) + 1
    assert solves == steps


def _enforce(desired: float, v: float, k=None, vmax: float = 1.0, effort: float = 200.0) -> float:
    lo, hi = (saturation_effort_limits(v, vmax, vmax, effort) if k is None
              else soft_effort_limits(v, vmax, vmax, effort, k))
    return clamp(desired, lo, hi)


@pytest.mark.parametrize("v", [0.4, -0.2])
@pytest.mark.parametrize("desired,expected", [(20.0, 20.0), (200.0, 200.0), (201.0, 200.0), (0.0, 0.0),
                                              (-20.0, -20.0), (-200.0, -200.0), (-201.0, -200.0)])
def test_saturation_limiter_inside_the_velocity_limit(v, desired, expected):
    # ros2_control joint_limits/test/test_joint_range_limiter.cpp:469-475 (max_velocity 1, max_effort 200)
    assert _enforce(desired, v) == expected


@pytest.mark.parametrize("v,desired,expected", [(1.2, 30.0, 0.0), (1.2, -30.0, -30.0), (-1.2, -30.0, 0.0),
                                                (-1.2, 400.0, 200.0), (1.0, 30.0, 30.0)])
def test_saturation_limiter_beyond_the_velocity_limit(v, desired, expected):
    # joint_limits_helpers.cpp:221-231: the effort toward further motion is 0 once |v| > max_velocity (strict)
    assert _enforce(desired, v) == expected


@pytest.mark.parametrize("v,desired,expected", [
    (0.5, 20.0, 20.0), (0.5, 200.0, 150.0), (0.5, 201.0, 150.0), (0.5, 0.0, 0.0), (0.5, -20.0, -20.0),
    (0.5, -200.0, -200.0), (0.5, -201.0, -200.0), (-0.5, 20.0, 20.0), (-0.5, 200.0, 200.0),
    (-0.5, 201.0, 200.0), (-0.5, 0.0, 0.0), (-0.5, -20.0, -20.0), (-0.5, -200.0, -150.0),
    (-0.5, -201.0, -150.0)])
def test_soft_limiter_worked_cases_of_its_source(v, desired, expected):
    # ros2_control joint_limits/test/test_joint_soft_limiter.cpp:801-825: k_velocity 300, max_velocity 1,
    # max_effort 200: the upper effort is -k (v - 1) = 150 at v = 0.5
    assert _enforce(desired, v, k=300.0) == pytest.approx(expected)


def test_soft_limiter_with_a_high_k_velocity_is_the_hard_clamp():
    # test_joint_soft_limiter.cpp:777-799 (k_velocity 5000)
    for v in (0.5, -0.2):
        assert _enforce(201.0, v, k=5000.0) == 200.0
        assert _enforce(-201.0, v, k=5000.0) == -200.0
        assert _enforce(20.0, v, k=5000.0) == 20.0


def test_soft_limiter_beyond_the_bound_brakes():
    # joint_soft_limiter.cpp:243-252: beyond the bound the upper effort is -k (v - v_max) < 0
    lo, hi = soft_effort_limits(1.1, 1.0, 1.0, 200.0, 300.0)
    assert (lo, hi) == (-200.0, pytest.approx(-30.0))
    lo, hi = soft_effort_limits(-1.1, 1.0, 1.0, 200.0, 300.0)
    assert (lo, hi) == (pytest.approx(30.0), 200.0)


@pytest.mark.parametrize("distance", [1.0, 0.05])  # cruising at the bound, and bang-bang without reaching it
def test_toppra_time_is_the_bang_bang_closed_form(distance):
    inertia, effort, v_max = 2.0, 4.0, 0.5
    t = segment_time(lambda q, v, a: inertia * np.asarray(a), [0.0], [distance], 0.0, v_max / DEG,
                     [math.inf], [effort])
    assert t == pytest.approx(bang_bang_time(distance, v_max, effort / inertia), rel=2e-3)


def test_bang_bang_time():
    assert bang_bang_time(1.0, 0.5, 2.0) == pytest.approx(2.25)
    assert bang_bang_time(0.05, 0.5, 2.0) == pytest.approx(2.0 * math.sqrt(0.025))


def test_smc_in_the_comparison_loop_is_the_offline_run():
    metrics, _ = run_case(paper_rig(), Case("base"), METHODS["smc"])
    ref, _ = run_scenario(ScenarioConfig())
    assert metrics["states_over"] == ref["violation_plant_steps"] == 0
    assert metrics["t_waypoints"] == ref["t_waypoints"]
    assert metrics["max_velocity_ratio"] == max(ref["max_velocity_ratio"])
    assert metrics["peak_torque_nm"] == ref["peak_torque_nm"]


@pytest.mark.parametrize("case", [Case("asymmetric", lower_fraction=0.5), Case("delay2ms", delay_ms=2.0)])
def test_smc_holds_the_bound_in_the_cases(case):
    metrics, _ = run_case(paper_rig(), case, METHODS["smc"], predict=True)
    assert metrics["reached"]
    assert metrics["states_over"] == 0
    assert metrics["max_velocity_ratio"] < 1.0


def test_soft_k_velocity_is_the_effort_over_the_funnel_floor_below_the_deadbeat_gain():
    rig = paper_rig(SHORT_S)
    b = rig.funnel_b * DEG
    minv = [np.linalg.inv(np.asarray(rig.model.mass_matrix(q))) for q in rig.waypoints_q]
    for j, k in enumerate(soft_k_velocity(rig)):
        deadbeat = min(1.0 / m[j, j] for m in minv) / rig.period_s
        assert k == pytest.approx(min(rig.effort_limits[j] / b, deadbeat))


def test_compare_command_prints_one_row_per_method(capsys):
    from benchmarks import compare

    assert compare.main(["--robot", "paper", "--methods", "smc,saturation_limiter", "--duration-s", "0.3",
                         "--json"]) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [(r["case"], r["method"]) for r in rows] == [("base", "smc"), ("base", "saturation_limiter")]
    for r in rows:
        assert r["reached"] is False and r["t_finish_s"] is None and r["t_over_t_toppra"] is None
        assert r["t_toppra_s"] > 0.0 and r["us_per_cycle_p99"] >= r["us_per_cycle_median"] > 0.0
        for key in ("states_over", "time_over_s", "max_velocity_ratio", "peak_torque_ratio",
                    "torque_variation_per_s"):
            assert r[key] >= 0.0
