"""python -m sim_node.offline_arm: the presets with the mismatch on (mass x 1.1, 0.1 N m friction,
0.1 N m s/rad damping, a payload at B), no ROS."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from rosutil import REPO
from sim_node.loops.arm import build_parser, run_arm, scenario_from_args

KEYS = {"completed", "reached", "t_waypoints", "max_velocity_ratio", "peak_torque_nm", "wall_time_s"}


@pytest.mark.parametrize("robot, n", [("panda", 7), ("ur5", 6)])
def test_preset_with_mismatch_reaches_every_waypoint_inside_every_bound(robot, n) -> None:
    sc = scenario_from_args(build_parser().parse_args(["--robot", robot]))
    assert sc.sim["mismatch.mass_scale"] == 1.1 and sc.sim["mismatch.friction_loss"] == [0.1]
    metrics, _ = run_arm(sc)
    assert KEYS <= set(metrics)
    assert metrics["completed"] and metrics["reached"] == ["B", "C"], metrics
    assert metrics["t_payload_s"] == metrics["t_waypoints"]["B"]
    assert len(metrics["max_velocity_ratio"]) == n and max(metrics["max_velocity_ratio"]) < 1.0
    # the funnels are not vacuous: every joint rode close to its bound
    assert min(metrics["max_velocity_ratio"]) > 0.5
    assert all(p < lim for p, lim in zip(metrics["peak_torque_nm"], metrics["effort_limits_nm"]))
    assert metrics["saturation_steps"] == 0 and metrics["violation_plant_steps"] == 0


def test_friction_far_beyond_the_stated_one_stops_the_tracking_not_the_bound() -> None:
    """10 N m of unknown friction per joint, 100 x what the Panda preset states: the wrist sticks,
    B (reached at 4 s without it) is not reached in 8 s, the run fails, and friction only slows a
    joint: every velocity stays inside its bound."""
    sc = scenario_from_args(build_parser().parse_args(["--robot", "panda", "--joint-friction-nm", "10"]))
    sc.duration_s = 8.0
    metrics, _ = run_arm(sc)
    assert not metrics["completed"] and metrics["reached"] == []
    assert max(metrics["max_velocity_ratio"]) < 1.0


def test_command_line_json_and_errors(tmp_path) -> None:
    cmd = [sys.executable, "-m", "sim_node.loops.arm"]
    run = subprocess.run(cmd + ["--robot", "ur5", "--json", "--plot", str(tmp_path / "ur5.png")], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    metrics = json.loads(run.stdout.strip().splitlines()[-1])
    assert metrics["joints"][0] == "shoulder_pan_joint" and (tmp_path / "ur5.png").stat().st_size > 10_000
    for args, text in ((["--robot", "panda", "--urdf", "x.urdf"], "not both"),
                       (["--urdf", "x.urdf"], "--waypoints"),
                       (["--urdf", str(tmp_path / "none.urdf"), "--waypoints", "config/panda_waypoints.yaml"],
                        "No such file")):
        bad = subprocess.run(cmd + args, cwd=REPO, capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and text in bad.stderr, (args, bad.stderr)


def test_a_3_ms_actuation_delay_on_the_panda_breaks_the_bound_and_the_prediction_keeps_it() -> None:
    """The 3 ms actuation delay on 7 joints (Pinocchio's forward dynamics in the predictor, MuJoCo's plant): the first
    1.5 s toward B hold the worst of it (joint 3 at 1.2 of its bound uncompensated)."""
    ratios = {}
    for flag in ("--no-delay-compensation", ""):
        args = ["--robot", "panda", "--duration-s", "1.5", "--delay-ms", "3"] + ([flag] if flag else [])
        metrics, _ = run_arm(scenario_from_args(build_parser().parse_args(args)))
        assert metrics["delay"]["applied_delay_ms"]["max"] == 3.0
        ratios[bool(flag)] = max(metrics["max_velocity_ratio"])
    assert ratios[True] > 1.1 and ratios[False] < 0.9
