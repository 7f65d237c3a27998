"""End-to-end tests of the offline closed loop of Section IV (``python -m sim_node.offline``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import List, Tuple

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
KEYS = {"reached", "t_waypoints", "max_velocity_ratio", "max_violation_deg_s", "peak_torque_nm", "wall_time_s"}


def run_offline(*args: str) -> Tuple[int, List[str], str]:
    proc = subprocess.run([sys.executable, "-m", "sim_node.loops.paper", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    return proc.returncode, proc.stdout.strip().splitlines(), proc.stderr


@pytest.mark.parametrize("rate_hz", ["1000", "500"])
def test_reaches_b_then_c_within_bounds(rate_hz: str) -> None:
    """A -> B -> C with friction and the 80 kg payload, |qdot_j| < l_j throughout (eqs. 37, 61)."""
    rc, lines, err = run_offline("--json", "--rate-hz", rate_hz)
    assert rc == 0, err
    metrics = json.loads(lines[-1])  # JSON is the last stdout line
    assert KEYS <= set(metrics)
    assert metrics["reached"] == ["B", "C"]
    t = metrics["t_waypoints"]
    assert 0.0 < t["B"] < t["C"] < 30.0
    assert len(metrics["max_velocity_ratio"]) == 2
    assert all(0.5 < r < 1.0 for r in metrics["max_velocity_ratio"])
    assert metrics["max_violation_deg_s"] == 0.0
    assert all(v > 0.0 for v in metrics["peak_torque_nm"])
    assert metrics["wall_time_s"] > 0.0
    assert metrics["rate_hz"] == float(rate_hz)


@pytest.mark.parametrize("flags, word", [
    (["--rate-hz", "0"], "rate_hz"),
    (["--eps-c", "-1"], "eps_c"),
    (["--gamma-min", "3"], "gamma_min"),
    (["--rate-hz", "3000"], "plant steps"),
    (["--plant-step-s", "1e-3"], "plant_step_s"),
])
def test_bad_flags_exit_nonzero_with_one_error_line(flags: List[str], word: str) -> None:
    rc, lines, err = run_offline("--json", *flags)
    assert rc != 0
    assert lines == []  # no run, no JSON
    err_lines = err.strip().splitlines()
    assert len(err_lines) == 1 and err_lines[0].startswith("error:") and word in err_lines[0]


def test_unparsable_flag_exits_nonzero() -> None:
    rc, lines, err = run_offline("--rate-hz", "fast")
    assert rc != 0 and lines == [] and "--rate-hz" in err


def test_the_table2_urdf_model_reaches_b_and_c_within_1_percent_of_the_built_in_model() -> None:
    """Cross-check of the urdf model: config/two_link_table2.urdf with armature (0, 99)."""
    from pathlib import Path

    from sim_node.loops.paper import ScenarioConfig, run_scenario

    urdf = (Path(__file__).resolve().parents[2] / "config" / "two_link_table2.urdf").read_text()
    built_in, _ = run_scenario(ScenarioConfig())
    via_urdf, _ = run_scenario(ScenarioConfig(nominal_urdf=urdf, nominal_armature=(0.0, 99.0)))
    assert via_urdf["completed"] and via_urdf["reached"] == ["B", "C"]
    for name in ("B", "C"):
        assert via_urdf["t_waypoints"][name] == pytest.approx(built_in["t_waypoints"][name], rel=0.01)
    assert max(via_urdf["max_velocity_ratio"]) < 1.0


def test_a_3_ms_actuation_delay_breaks_the_bound_and_the_prediction_keeps_it() -> None:
    """A torque that acts 3 ms after its state was sampled; the first 2 s toward B hold the
    worst of it (ratio 1.45 on joint 2 uncompensated)."""
    from sim_node.loops.delay import DelaySettings
    from sim_node.loops.paper import ScenarioConfig, run_scenario

    runs = {}
    for comp in (False, True):
        cfg = ScenarioConfig(duration_s=2.0, payload_at=None, delay=DelaySettings(delay_s=3e-3, compensation=comp))
        runs[comp], _ = run_scenario(cfg)
        d = runs[comp]["delay"]
        assert d["applied_delay_ms"] == {"min": 3.0, "mean": 3.0, "max": 3.0}
        assert d["horizon_ms"] == (3.0 if comp else 0.0)
    assert max(runs[False]["max_velocity_ratio"]) > 1.2 and runs[False]["violation_plant_steps"] > 0
    assert max(runs[True]["max_velocity_ratio"]) < 0.98 and runs[True]["violation_plant_steps"] == 0


def test_delayed_commands_take_effect_on_the_plant_step_grid() -> None:
    """Due times are rounded up to the 0.1 ms grid; the previous torque acts until then, the brake
    before the first one."""
    from sim_node.loops.delay import DelayedActuation, DelaySettings

    line = DelayedActuation(DelaySettings(delay_s=1.25e-3), 1e-4)
    line.send(0.0, (1.0, 1.0))
    assert line.chunks(0, 10) == [(None, 10)]  # period 0: nothing has arrived, the brake holds
    line.send(1e-3, (2.0, 2.0))
    assert line.chunks(10, 10) == [(None, 3), ((1.0, 1.0), 7)]  # due 1.25 ms: from the step at 1.3 ms
    line.send(2e-3, (3.0, 3.0))
    assert line.chunks(20, 10) == [((1.0, 1.0), 3), ((2.0, 2.0), 7)]
    assert line.metrics()["applied_delay_ms"] == {"min": 1.3, "mean": 1.3, "max": 1.3}
    jittered = DelayedActuation(DelaySettings(delay_s=1e-3, jitter_s=2e-3, seed=4), 1e-4)
    for k in range(200):
        jittered.send(k * 1e-3, (float(k), 0.0))
        runs = jittered.chunks(10 * k, 10)
        assert sum(n for _, n in runs) == 10 and all(n > 0 for _, n in runs)
    delays = jittered.metrics()["applied_delay_ms"]
    assert 1.0 <= delays["min"] < 1.2 and 2.8 < delays["max"] <= 3.0 + 1e-9


@pytest.mark.parametrize("flags, word", [
    (["--delay-ms", "-1"], "delay_s"),
    (["--jitter-ms", "nan"], "jitter_s"),
    (["--delay-ms", "1", "--compensation-ms", "-2"], "compensation_s"),
])
def test_bad_delay_flags_exit_with_one_error_line(flags: List[str], word: str) -> None:
    rc, lines, err = run_offline("--json", "--duration-s", "0.01", *flags)
    assert rc == 2 and lines == []
    err_lines = err.strip().splitlines()
    assert len(err_lines) == 1 and err_lines[0].startswith("error:") and word in err_lines[0], err


def test_delay_flags_reach_the_json() -> None:
    rc, lines, err = run_offline("--json", "--duration-s", "0.5", "--delay-ms", "1", "--jitter-ms", "2",
                                 "--seed", "7", "--compensation-ms", "2.5")
    assert rc == 1, err  # 0.5 s: not at B yet
    d = json.loads(lines[-1])["delay"]
    assert (d["delay_ms"], d["jitter_ms"], d["seed"], d["compensation"]) == (1.0, 2.0, 7, True)
    assert d["compensation_ms"] == 2.5 and d["horizon_ms"] == 2.5
    assert 1.0 <= d["applied_delay_ms"]["min"] <= d["applied_delay_ms"]["max"] <= 3.0 + 1e-9
