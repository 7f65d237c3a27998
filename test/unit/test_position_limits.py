"""Position limits as velocity bounds (core/position_limits.py, docs/position_limits.md): the law,
its rate, the clamp, the checks, the soft limits; and on the Panda and UR5 presets with their
mismatch, goals next to a limit are reached without passing it or the bound in force."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constrained_smc_ros.core.bounds import BoundArbiter
from constrained_smc_ros.core.position_limits import PositionLimitBounds, decelerations, law_floor
from constrained_smc_ros.formats.urdf_limits import position_range, soft_limits
from constrained_smc_ros.models.presets import preset_urdf
from constrained_smc_ros.models.urdf import UrdfModel
from sim_node.loops import arm

CONFIG = Path(__file__).resolve().parents[2] / "config"
INF = math.inf
FLOOR = 0.0698 + 0.102  # bound_margin + 1.02 eta_min of the presets (rad/s)


def one_joint(lo: float = -1.0, hi: float = 1.0, margin: float = 0.01, a: float = 6.0) -> PositionLimitBounds:
    return PositionLimitBounds(["j"], [lo], [hi], margin, [a], [FLOOR])


def test_the_bound_is_the_speed_that_decelerates_to_the_floor_at_the_stop_point() -> None:
    pl = one_joint()
    b, r = pl.bounds([0.5], [0.3])
    d_up, d_lo = 0.99 - 0.5, 0.5 - (-0.99)
    assert b[0] == pytest.approx(math.sqrt(FLOOR ** 2 + 12.0 * d_up))
    assert b[1] == pytest.approx(math.sqrt(FLOOR ** 2 + 12.0 * d_lo))
    assert r[0] == pytest.approx(-6.0 * 0.3 / b[0]) and r[1] == pytest.approx(6.0 * 0.3 / b[1])
    b, r = pl.bounds([0.995], [0.2])  # past the upper stop point: the floor, constant
    assert b[0] == FLOOR and r[0] == 0.0 and b[1] > 1.0
    b, r = pl.bounds([-1.5], [-0.2])  # outside the range below: creep outward, free inward
    assert b[1] == FLOOR and b[0] == pytest.approx(math.sqrt(FLOOR ** 2 + 12.0 * (0.99 + 1.5)))


@settings(max_examples=200, deadline=None)
@given(q=st.floats(-0.98, 0.98), v=st.floats(-2.0, 2.0), dt=st.floats(1e-6, 1e-4))
def test_the_rate_is_the_time_derivative_along_the_motion(q: float, v: float, dt: float) -> None:
    pl = one_joint()
    b0, r0 = (list(x) for x in pl.bounds([q], [v]))
    ahead = list(pl.bounds([q + v * dt], [v])[0])
    behind = list(pl.bounds([q - v * dt], [v])[0])
    for i in (0, 1):  # central difference: its error is O(dt^2)
        assert (ahead[i] - behind[i]) / (2.0 * dt) == pytest.approx(r0[i], rel=1e-3, abs=1e-3)
        if abs(v) <= b0[i]:  # obeying the bound: its rate is at most a (eq. 11 with a <= etadot_M)
            assert abs(r0[i]) <= 6.0 + 1e-9


def test_a_joint_at_its_bound_decelerates_at_a_and_crosses_the_stop_point_at_the_floor() -> None:
    pl = one_joint(a=4.0)
    q, dt = 0.0, 1e-5
    v_prev = None
    while q < 0.99:
        b, r = pl.bounds([q], [0.0])
        v = b[0]
        if v_prev is not None:
            assert (v_prev - v) / dt == pytest.approx(4.0, rel=2e-2)
        v_prev = v
        q += v * dt
    assert pl.bounds([0.99 + 1e-9], [0.0])[0][0] == FLOOR


def test_joints_without_limits_are_unbounded_and_the_arbiter_takes_the_minimum() -> None:
    pl = PositionLimitBounds(["a", "b"], [-INF, -1.0], [INF, 1.0], 0.01, [6.0, 6.0], [FLOOR, FLOOR])
    assert pl.limited == (1,)
    b, r = pl.bounds([100.0, 0.985], [1.0, 0.1])
    assert b[0] == INF and b[2] == INF and b[1] == pytest.approx(math.sqrt(FLOOR ** 2 + 12 * 0.005))
    arb = BoundArbiter(2, [2.0, 2.0], 6.0, {"velocity_bounds": 0.0, "position_limits": 0.0}, fallback=0.2)
    arb.update("velocity_bounds", 0.0, [1.0, 1.0])
    arb.set_state_bounds("position_limits", 0.0, b, r)
    up, lo, upd, _ = arb.effective(0.0)
    assert up == [1.0, pytest.approx(b[1])] and lo == [1.0, 1.0] and upd[1] == pytest.approx(r[1])
    assert arb.limiting[:2] == ["velocity_bounds", "position_limits"]
    assert not PositionLimitBounds(["a"], [-INF], [INF], 0.01, [6.0], [FLOOR]).active


def test_the_set_point_is_clamped_and_counted_and_waypoints_are_checked() -> None:
    pl = PositionLimitBounds(["j1", "j4"], [-2.9, -3.0718], [2.9, -0.0698], 0.005, [6.0, 6.0], [FLOOR, FLOOR])
    w = [3.5, 0.5]
    assert pl.clamp(w) == [0, 1] and w == [pytest.approx(2.895), pytest.approx(-0.0748)]
    assert pl.clamp([0.0, -1.0]) == [] and pl.clamps == [1, 1]
    with pytest.raises(ValueError, match=r"waypoint B: j4 = 0.5 rad is outside its range \[-3.0718, -0.0698\]"):
        pl.check_waypoints([("A", [0.0, -1.0]), ("B", [0.0, 0.5])])
    pl.check_waypoints([("C", [0.0, -0.0798])])  # 0.01 inside: accepted
    assert pl.margins([2.0, -0.1]) == [pytest.approx(0.9), pytest.approx(0.0302)]


@pytest.mark.parametrize("bad, match", [
    (dict(margin=-0.1), "margin"), (dict(margin=1.0), "not wider than twice"), (dict(a=0.0), "deceleration"),
    (dict(lo=1.0, hi=-1.0), "not wider"), (dict(lo=math.nan), "not a range")])
def test_bad_limits_are_refused(bad, match) -> None:
    with pytest.raises(ValueError, match=match):
        one_joint(**bad)


def test_the_deceleration_defaults_to_eta_dot_max_and_may_not_exceed_it() -> None:
    assert decelerations(0.0, [6.0, 4.0]) == [6.0, 4.0]
    assert decelerations(3.0, [6.0, 4.0]) == [3.0, 3.0]
    with pytest.raises(ValueError, match="exceeds eta_dot_max 4"):
        decelerations(5.0, [6.0, 4.0])
    assert law_floor([0.07], [0.1]) == [pytest.approx(0.172)]


def test_urdf_soft_limits_narrow_the_range() -> None:
    urdf = preset_urdf("panda").replace(
        '<joint name="panda_joint4" type="revolute">',
        '<joint name="panda_joint4" type="revolute"><safety_controller k_position="100" k_velocity="40" '
        'soft_lower_limit="-3.0" soft_upper_limit="-0.1"/>', 1)
    assert soft_limits(urdf, ["panda_joint4", "panda_joint1"])["panda_joint4"] == (-3.0, -0.1)
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    lo, hi = UrdfModel(urdf, joints).position_range
    assert (lo[3], hi[3]) == (-3.0, -0.1) and (lo[0], hi[0]) == (-2.8973, 2.8973)
    assert position_range(urdf, joints) == (list(lo), list(hi))  # the same without Pinocchio
    lo, hi = UrdfModel(preset_urdf("panda"), joints).position_range
    assert (lo[3], hi[3]) == (-3.0718, -0.0698)
    ur5 = ["shoulder_pan_joint", "elbow_joint"]
    assert position_range(preset_urdf("ur5"), ur5) == ([-6.28318530718, -3.14159265359], [6.28318530718, 3.14159265359])


# ---------------------------------------------------------------- the presets, offline


def _goal_near_limit(tmp_path: Path, robot: str, old: str, new: str, fast: bool) -> Path:
    text = (CONFIG / f"{robot}_waypoints.yaml").read_text(encoding="utf-8")
    assert old in text
    text = text.replace(old, new)
    if fast:  # cruise at the velocity ceiling: the funnel never binds before the limit's bound does
        text = text.replace("funnel: {a: 26.26, b: 10.0}", "funnel: {a: 26.26, b: 200.0}")
    path = tmp_path / f"{robot}_near.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _run(capsys, robot: str, waypoints: Path, *extra: str) -> dict:
    urdf = waypoints.parent / f"{robot}.urdf"
    urdf.write_text(preset_urdf(robot), encoding="utf-8")
    rc = arm.main(["--urdf", str(urdf), "--waypoints", str(waypoints), "--params", str(CONFIG / f"{robot}.yaml"),
                   "--json", *extra])
    out = capsys.readouterr().out.strip().splitlines()
    metrics = json.loads(out[-1])
    metrics["rc"] = rc
    return metrics


def test_a_goal_outside_a_joints_range_is_refused_naming_it(tmp_path: Path, capsys) -> None:
    bad = _goal_near_limit(tmp_path, "panda", "positions: [0.6, -0.3, 0.4, -1.8, 0.5, 2.1, 0.2]",
                           "positions: [0.6, -0.3, 0.4, 0.5, 0.5, 2.1, 0.2]", fast=False)
    urdf = tmp_path / "panda.urdf"
    urdf.write_text(preset_urdf("panda"), encoding="utf-8")
    rc = arm.main(["--urdf", str(urdf), "--waypoints", str(bad), "--params", str(CONFIG / "panda.yaml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0] == ("error: waypoint B: panda_joint4 = 0.5 rad is outside its range [-3.0718, -0.0698] rad "
                      "less the margin 0.005 rad")


@pytest.mark.parametrize("robot, old, new, joint", [
    ("panda", "positions: [-0.3, -0.6, -0.3, -2.3, -0.4, 1.7, 1.1]",
     "positions: [-0.3, -0.6, -0.3, -0.0798, -0.4, 1.7, 1.1]", 3),  # 0.01 below the upper limit -0.0698
    ("ur5", "positions: [-0.3, -1.6, 1.8, -1.8, -1.5, -0.4]",
     "positions: [-0.3, -1.6, 3.131593, -1.8, -1.5, -0.4]", 2),  # 0.01 below pi
])
@pytest.mark.parametrize("fast", [False, True], ids=["funnel", "ceiling"])
def test_a_goal_next_to_a_limit_is_reached_inside_the_range(tmp_path: Path, capsys, robot, old, new, joint,
                                                           fast) -> None:
    """C 0.01 rad inside a limit, carrying the payload picked up at B, with the preset's mismatch:
    approached at the funnel's speed, or at the velocity ceiling with the bound cut to 0.3 rad/s
    at 3 rad/s^2 on the way (sent with its rate)."""
    path = _goal_near_limit(tmp_path, robot, old, new, fast)
    extra = ("--bound-cut", "5.0,0.3,3.0") if fast and robot == "ur5" else ()
    m = _run(capsys, robot, path, *extra)
    assert m["rc"] == 0 and m["reached"] == ["B", "C"], m
    assert m["violation_plant_steps"] == 0 and max(m["max_velocity_ratio"]) < 1.0, m
    margins = m["min_position_margin_rad"]
    assert all(x is None or x >= 0.0 for x in margins) and 0.0 <= margins[joint] < 0.03, margins
    if fast and robot == "panda":  # the limit's bound was the one in force on the way in
        assert m["position_limited_steps"][joint] > 50, m["position_limited_steps"]


def test_the_plot_and_the_bag_show_where_the_position_limit_was_in_force(tmp_path: Path) -> None:
    from matplotlib.collections import PolyCollection

    from constrained_smc_ros.analysis import plotting
    from constrained_smc_ros.analysis.bag_reader import read_trace
    from constrained_smc_ros.analysis.bag_writer import write_trace_bag

    path = _goal_near_limit(tmp_path, "panda", "positions: [-0.3, -0.6, -0.3, -2.3, -0.4, 1.7, 1.1]",
                            "positions: [-0.3, -0.6, -0.3, -0.0798, -0.4, 1.7, 1.1]", fast=True)
    urdf = tmp_path / "panda.urdf"
    urdf.write_text(preset_urdf("panda"), encoding="utf-8")
    args = arm.build_parser().parse_args(["--urdf", str(urdf), "--waypoints", str(path), "--params",
                                          str(CONFIG / "panda.yaml"), "--plot", str(tmp_path / "p.png")])
    metrics, trace = arm.run_arm(arm.scenario_from_args(args))
    assert len(trace.position_limited) == len(trace)
    steps = sum(1 for row in trace.position_limited if row[3])
    assert steps == metrics["position_limited_steps"][3] > 50
    assert not any(row[j] for row in trace.position_limited for j in (0, 1, 2, 4, 5, 6))
    fig = plotting.make_joints(trace)
    shaded = [ax for ax in fig.axes if any(isinstance(c, PolyCollection) for c in ax.collections)]
    assert [ax.get_title() for ax in shaded] == ["joint 4 (panda_joint4): velocity"]
    assert "position limit's bound in force" in [t.get_text() for t in fig.legends[0].get_texts()]
    bag = tmp_path / "bag"
    write_trace_bag(trace, bag)
    assert read_trace(bag, window="all").position_limited == trace.position_limited
