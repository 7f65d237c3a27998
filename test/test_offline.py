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
