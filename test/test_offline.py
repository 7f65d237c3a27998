"""End-to-end tests of the offline closed loop of Section IV (``python -m sim_node.offline``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import List, Tuple

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = {"reached", "t_waypoints", "max_velocity_ratio", "max_violation_deg_s", "peak_torque_nm", "wall_time_s"}


def run_offline(*args: str) -> Tuple[int, List[str], str]:
    proc = subprocess.run([sys.executable, "-m", "sim_node.offline", *args], cwd=ROOT, capture_output=True,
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
    """Cross-check of the urdf model (issue 10): config/two_link_table2.urdf with armature (0, 99)."""
    from pathlib import Path

    from sim_node.offline import ScenarioConfig, run_scenario

    urdf = (Path(__file__).resolve().parents[1] / "config" / "two_link_table2.urdf").read_text()
    built_in, _ = run_scenario(ScenarioConfig())
    via_urdf, _ = run_scenario(ScenarioConfig(nominal_urdf=urdf, nominal_armature=(0.0, 99.0)))
    assert via_urdf["completed"] and via_urdf["reached"] == ["B", "C"]
    for name in ("B", "C"):
        assert via_urdf["t_waypoints"][name] == pytest.approx(built_in["t_waypoints"][name], rel=0.01)
    assert max(via_urdf["max_velocity_ratio"]) < 1.0
