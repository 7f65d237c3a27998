"""Tests of the funnel bound (eq. 61), the Cartesian waypoint sequencer of Section IV, and the joint-space
waypoint files and sequencer (constrained_smc_ros.core.waypoints)."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Tuple

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constrained_smc_ros.core.waypoints import (
    DEG,
    PAPER_FUNNEL_A_C,
    PAPER_FUNNEL_B_C,
    PAPER_MARGIN_RAD_S,
    PAPER_PAYLOAD_FORCE_N,
    PAPER_SWITCH_DISTANCE_M,
    PAPER_WAYPOINTS,
    JointSpaceSequencer,
    JointSpaceTask,
    JointWaypoint,
    Payload,
    WaypointSequencer,
    funnel_bound,
    funnel_bound_rate,
    joint_indices,
    load_joint_waypoints,
    make_waypoints,
    parse_joint_waypoints,
)
from constrained_smc_ros.models.presets import robots_dir
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, forward_kinematics, inverse_kinematics

MODEL = TwoLinkParams()


def test_paper_constants() -> None:
    assert DEG == 2.0 * math.pi / 360.0
    assert PAPER_MARGIN_RAD_S == pytest.approx(4.0 * 2.0 * math.pi / 360.0)  # eq. (66)
    assert PAPER_PAYLOAD_FORCE_N == pytest.approx(784.8)
    assert PAPER_SWITCH_DISTANCE_M == 0.005


@pytest.mark.parametrize("target", [-2.0, 0.0, 1.3])
def test_funnel_is_10_deg_s_at_waypoint(target: float) -> None:
    assert funnel_bound(target, target) == pytest.approx(10.0 * DEG)
    assert math.degrees(funnel_bound(target, target)) == pytest.approx(10.0)


@pytest.mark.parametrize("e", [-2.5, -1.0, 0.1, 0.5, 2.0])
def test_funnel_eq61(e: float) -> None:
    """l = (a_c (WP_q - q)^2 + b_c) 2 pi / 360, a_c = 26.26, b_c = 10."""
    assert funnel_bound(0.7 + e, 0.7) == pytest.approx((26.26 * e * e + 10.0) * 2.0 * math.pi / 360.0)
    assert funnel_bound(e, 0.0, a_c=1.0, b_c=2.0) == pytest.approx((e * e + 2.0) * DEG)


def test_funnel_rate_matches_finite_difference() -> None:
    """d/dt l(q(t)) along q(t) = q0 + A sin(omega t): analytic rate vs central difference."""
    target = 1.2

    def q(t: float) -> float:
        return 0.1 + 0.8 * math.sin(1.7 * t)

    def qd(t: float) -> float:
        return 0.8 * 1.7 * math.cos(1.7 * t)

    h = 1e-5
    for t in [0.0, 0.3, 0.9, 1.4, 2.2]:
        fd = (funnel_bound(target, q(t + h)) - funnel_bound(target, q(t - h))) / (2 * h)
        assert funnel_bound_rate(target, q(t), qd(t)) == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_funnel_rate_sign() -> None:
    """Moving toward the waypoint shrinks the funnel; moving away widens it."""
    assert funnel_bound_rate(1.0, 0.0, +0.5) < 0.0
    assert funnel_bound_rate(1.0, 0.0, -0.5) > 0.0
    assert funnel_bound_rate(1.0, 1.0, 3.0) == 0.0


def _q_at_distance(target_xy: Tuple[float, float], d: float) -> Tuple[float, float]:
    return inverse_kinematics(target_xy[0] + d, target_xy[1], MODEL)


def test_make_waypoints_table_i() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    assert [w.name for w in wps] == ["A", "B", "C"]
    for w in wps:
        assert forward_kinematics(w.q[0], w.q[1], MODEL) == pytest.approx((w.x, w.y), abs=1e-12)
        assert w.q[1] < 0.0


@pytest.mark.parametrize("spec, match", [
    ((("A", 0.9, 0.1),), "at least two"),
    ((("A", 0.9, 0.1), ("A", 0.1, 0.4)), "unique"),
    ((("A", 0.9, 0.1), ("Z", 2.0, 0.0)), "waypoint Z"),
])
def test_make_waypoints_rejects(spec: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_waypoints(spec, MODEL)


def test_sequencer_switches_below_5_mm_in_order() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    seq = WaypointSequencer(wps, MODEL)
    assert seq.target.name == "B" and not seq.done
    b, c = (wps[1].x, wps[1].y), (wps[2].x, wps[2].y)
    # 5.1 mm from B: not yet; and C's proximity does not count while B is the goal
    assert seq.update(1.0, _q_at_distance(b, 0.0051)) is None
    assert seq.update(1.1, wps[2].q) is None
    assert seq.distance_m(_q_at_distance(b, 0.0051)) == pytest.approx(0.0051, abs=1e-9)
    # 4.9 mm: reached
    assert seq.update(2.0, _q_at_distance(b, 0.0049)) == "B"
    assert seq.target.name == "C"
    assert seq.update(2.5, _q_at_distance(c, 0.0049)) == "C"
    assert seq.done
    assert seq.reached == [("B", 2.0), ("C", 2.5)]
    assert seq.update(3.0, wps[2].q) is None  # done: nothing more
    assert seq.target.name == "C"


def test_sequencer_custom_switch_distance() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    seq = WaypointSequencer(wps, MODEL, switch_distance_m=0.02)
    assert seq.update(0.0, _q_at_distance((wps[1].x, wps[1].y), 0.015)) == "B"


def test_sequencer_funnel_toward_active_goal() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    seq = WaypointSequencer(wps, MODEL)
    q, qd = (0.2, -0.4), (0.3, -0.1)
    bounds, rates = seq.funnel(q, qd)
    assert bounds == pytest.approx([funnel_bound(wps[1].q[j], q[j]) for j in range(2)])
    assert rates == pytest.approx([funnel_bound_rate(wps[1].q[j], q[j], qd[j]) for j in range(2)])


@pytest.mark.parametrize("payload_at", ["A", "Z", ""])
def test_sequencer_rejects_payload_at(payload_at: str) -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    with pytest.raises(ValueError, match="payload_at"):
        WaypointSequencer(wps, MODEL, payload_at=payload_at)


@pytest.mark.parametrize("payload_at", ["B", "C", None])
def test_sequencer_accepts_payload_at(payload_at: str) -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    assert WaypointSequencer(wps, MODEL, payload_at=payload_at).payload_at == payload_at


@pytest.mark.parametrize("d", [0.0, -0.005, math.nan, math.inf])
def test_sequencer_rejects_switch_distance(d: float) -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    with pytest.raises(ValueError, match="switch_distance_m"):
        WaypointSequencer(wps, MODEL, switch_distance_m=d)


# ---------------------------------------------------------------- the Cartesian sequencer's shared interface


def test_cartesian_sequencer_interface() -> None:
    wps = make_waypoints(PAPER_WAYPOINTS, MODEL)
    seq = WaypointSequencer(wps, MODEL, funnel_a_c=1.0, funnel_b_c=2.0, payload_force_n=100.0)
    assert seq.distance_unit == "m" and seq.distance(wps[0].q) == seq.distance_m(wps[0].q)
    assert seq.payload == Payload("B", (0.0, 100.0, 0.0)) and seq.payload.link is None
    q, qd = (0.2, -0.4), (0.3, -0.1)
    assert seq.bounds(q) == pytest.approx([funnel_bound(wps[1].q[j], q[j], 1.0, 2.0) for j in range(2)])
    bounds, rates = seq.funnel(q, qd)
    assert rates == pytest.approx([funnel_bound_rate(wps[1].q[j], q[j], qd[j], 1.0) for j in range(2)])
    # the offline loop's call with an explicit funnel still works
    assert seq.funnel(q, qd, PAPER_FUNNEL_A_C, PAPER_FUNNEL_B_C)[0] == pytest.approx(
        [funnel_bound(wps[1].q[j], q[j]) for j in range(2)])
    assert seq.describe().startswith("A (0.900, 0.100) m, B (-0.700, 0.500) m")
    assert seq.distance_text(0.0123) == "   12.3 mm"
    assert WaypointSequencer(wps, MODEL, payload_at=None).payload is None


# ---------------------------------------------------------------- joint_indices


def test_joint_indices_selects_by_name_with_extra_joints() -> None:
    assert joint_indices(["f1", "j2", "j1", "f2"], ["j1", "j2"]) == (2, 1)
    with pytest.raises(ValueError, match=r"\['j3'\] are missing"):
        joint_indices(["j1", "j2"], ["j1", "j3"])
    with pytest.raises(ValueError, match="'j1' is named 2 times"):
        joint_indices(["j1", "j2", "j1"], ["j1", "j2"])
    assert joint_indices(["j1", "j1", "j2"], ["j2"]) == (2,)  # a repeated joint that is not controlled


# ---------------------------------------------------------------- joint-space waypoint files

JOINTS3 = ["a1", "a2", "a3"]


def doc3(**changes) -> dict:
    """A valid 3-joint file as parsed YAML, with top-level keys replaced (None: removed)."""
    d = {
        "joints": list(JOINTS3),
        "start": [0.0, 0.5, -0.5],
        "tolerance_rad": 0.01,
        "funnel": {"a": 26.26, "b": 10.0},
        "waypoints": [
            {"name": "B", "positions": [0.5, 0.0, 0.0], "payload": {"link": "tool", "mass_kg": 2.0}},
            {"name": "C", "positions": [0.0, -0.5, 0.5]},
        ],
    }
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    return d


def test_parse_a_valid_file() -> None:
    task = parse_joint_waypoints(doc3(), "f.yaml")
    assert task.joints == tuple(JOINTS3) and task.start == (0.0, 0.5, -0.5)
    assert task.tolerance_rad == 0.01 and (task.funnel_a, task.funnel_b) == (26.26, 10.0)
    assert [g.name for g in task.goals] == ["B", "C"] and task.goals[1].q == (0.0, -0.5, 0.5)
    assert task.payload == Payload("B", (0.0, 0.0, -2.0 * 9.81), "tool", 2.0)
    assert task.source == "f.yaml"
    assert parse_joint_waypoints(doc3(funnel={"a": 0, "b": 1})).funnel_a == 0.0  # ints, a = 0: constant bound


WP = doc3()["waypoints"]


@pytest.mark.parametrize("changes, match", [
    ({"joints": None}, r"missing key 'joints' in the file"),
    ({"funnel": {"a": 1.0}}, r"missing key 'funnel.b' in 'funnel'"),
    ({"waypoints": [{"name": "B"}]}, r"missing key 'waypoints\[0\].positions'"),
    ({"extra": 1}, r"key '<top level>' has unknown keys \['extra'\]"),
    ({"funnel": {"a": 1.0, "b": 2.0, "c": 3.0}}, r"'funnel' has unknown keys \['c'\]"),
    ({"waypoints": [{**WP[1], "speed": 1}]}, r"'waypoints\[0\]' has unknown keys \['speed'\]"),
    ({"waypoints": [{**WP[1], "payload": {"link": "x", "mass_kg": 1.0, "at": 1}}]},
     r"'waypoints\[0\].payload' has unknown keys \['at'\]"),
    ({"start": [0.0, 0.0]}, r"'start' must have 3 values"),
    ({"waypoints": [{"name": "B", "positions": [0.0] * 4}]}, r"'waypoints\[0\].positions' must have 3 values"),
    ({"start": [0.0, math.nan, 0.0]}, r"'start\[1\]' must be finite"),
    ({"waypoints": [{"name": "B", "positions": [0.0, math.inf, 0.0]}]},
     r"'waypoints\[0\].positions\[1\]' must be finite"),
    ({"start": [0.0, "x", 0.0]}, r"'start\[1\]' must be a number"),
    ({"start": [0.0, True, 0.0]}, r"'start\[1\]' must be a number"),
    ({"tolerance_rad": "1e-2"}, r"'tolerance_rad' must be a number.*write 1.0e-2"),
    ({"tolerance_rad": 0.0}, r"'tolerance_rad' must be > 0"),
    ({"tolerance_rad": -0.01}, r"'tolerance_rad' must be > 0"),
    ({"funnel": {"a": -1.0, "b": 10.0}}, r"'funnel.a' must be >= 0"),
    ({"funnel": {"a": 1.0, "b": 0.0}}, r"'funnel.b' must be > 0"),
    ({"funnel": [1.0, 2.0]}, r"'funnel' must be a mapping"),
    ({"waypoints": [WP[1], {**WP[1]}]}, r"'waypoints\[1\].name' repeats the waypoint name 'C'"),
    ({"waypoints": [WP[0], {**WP[1], "payload": {"link": "x", "mass_kg": 1.0}}]},
     r"'waypoints\[1\].payload' is a second payload \(the first is at 'B'\)"),
    ({"waypoints": [{**WP[1], "payload": {"link": "x", "mass_kg": 0.0}}]}, r"'waypoints\[0\].payload.mass_kg' must be > 0"),
    ({"waypoints": [{**WP[1], "payload": {"link": "", "mass_kg": 1.0}}]}, r"'waypoints\[0\].payload.link' must be a non-empty"),
    ({"waypoints": []}, r"'waypoints' must be a non-empty list"),
    ({"waypoints": [{"name": "start", "positions": [0.0] * 3}]}, r"'waypoints\[0\].name' must not be 'start'"),
    ({"joints": ["a1", "a1", "a3"]}, r"'joints' names joints more than once: \['a1'\]"),
    ({"joints": []}, r"'joints' must be a non-empty list"),
    ({"joints": ["a1", 2, "a3"]}, r"'joints\[1\]' must be a non-empty string"),
])
def test_parse_errors_name_the_file_and_the_key(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match) as exc:
        parse_joint_waypoints(doc3(**changes), "my/file.yaml")
    assert str(exc.value).startswith("my/file.yaml: ")


def test_parse_rejects_a_non_mapping() -> None:
    with pytest.raises(ValueError, match="f.yaml: key '<top level>' must be a mapping"):
        parse_joint_waypoints([1, 2], "f.yaml")


def test_load_file_errors(tmp_path) -> None:
    with pytest.raises(ValueError, match="missing.yaml: cannot read the waypoint file"):
        load_joint_waypoints(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: [a, b\n")
    with pytest.raises(ValueError, match="bad.yaml: not valid YAML"):
        load_joint_waypoints(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ValueError, match="empty.yaml: key '<top level>' must be a mapping"):
        load_joint_waypoints(empty)
    nan = tmp_path / "nan.yaml"
    nan.write_text("joints: [a]\nstart: [.nan]\ntolerance_rad: 0.01\nfunnel: {a: 1.0, b: 1.0}\n"
                   "waypoints: [{name: B, positions: [0.0]}]\n")
    with pytest.raises(ValueError, match=r"nan.yaml: key 'start\[0\]' must be finite"):
        load_joint_waypoints(nan)


URDF_DIR = robots_dir()


@pytest.mark.parametrize("name, urdf, n, link, mass", [
    ("panda_waypoints.yaml", "panda_description/urdf/panda.urdf", 7, "panda_link8", 2.0),
    ("ur5_waypoints.yaml", "ur_description/urdf/ur5_robot.urdf", 6, "tool0", 3.0),
])
def test_preset_files_fit_their_urdf(name: str, urdf: str, n: int, link: str, mass: float) -> None:
    """Each preset: the paper's funnel and 1 cm tolerance, joints of the URDF within their limits
    with a margin, every joint moving 0.3 to 1 rad per segment, the payload at B on a URDF link."""
    task = load_joint_waypoints(Path(__file__).resolve().parents[2] / "config" / name)
    assert len(task.joints) == n and (task.funnel_a, task.funnel_b, task.tolerance_rad) == (26.26, 10.0, 0.01)
    assert task.payload == Payload("B", (0.0, 0.0, -mass * 9.81), link, mass)
    assert 2 <= len(task.goals) <= 3 and task.goals[0].name == "B"
    path = URDF_DIR / urdf
    root = ET.parse(path).getroot()
    limits = {j.get("name"): (float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
              for j in root.findall("joint") if j.find("limit") is not None}
    assert link in {ln.get("name") for ln in root.findall("link")}
    points = [task.start] + [g.q for g in task.goals]
    for p in points:
        for joint, q in zip(task.joints, p):
            lo, hi = limits[joint]
            assert lo + 0.3 <= q <= hi - 0.3, (joint, q, lo, hi)
    for a, b in zip(points, points[1:]):
        assert all(0.3 - 1e-9 <= abs(y - x) <= 1.0 + 1e-9 for x, y in zip(a, b)), (a, b)


# ---------------------------------------------------------------- the joint-space sequencer


def test_joint_sequencer_reach_tolerance_funnel_payload() -> None:
    seq = JointSpaceSequencer(parse_joint_waypoints(doc3()))
    assert seq.distance_unit == "rad" and seq.joints == tuple(JOINTS3)
    assert [w.name for w in seq.waypoints] == ["start", "B", "C"] and seq.target.name == "B"
    assert seq.payload_at == "B" and seq.payload.link == "tool"
    b = (0.5, 0.0, 0.0)
    # one joint 0.0101 rad away: not reached (max over joints), even though the others are exact
    assert seq.distance((0.5, 0.0, 0.0101)) == pytest.approx(0.0101)
    assert seq.update(1.0, (0.5, 0.0, 0.0101)) is None
    # a NaN position is never "reached", wherever it stands
    for bad in ((math.nan, 0.0, 0.0), (0.5, 0.0, math.nan)):
        assert math.isnan(seq.distance(bad)) and seq.update(1.05, bad) is None
    # C's proximity does not count while B is the goal
    assert seq.update(1.1, (0.0, -0.5, 0.5)) is None
    q = (0.2, -0.3, 0.1)
    qd = (0.1, -0.2, 0.3)
    bounds, rates = seq.funnel(q, qd)
    assert bounds == pytest.approx([(26.26 * (b[j] - q[j]) ** 2 + 10.0) * DEG for j in range(3)])  # eq. (61)
    assert rates == pytest.approx([-2.0 * 26.26 * (b[j] - q[j]) * qd[j] * DEG for j in range(3)])
    assert seq.bounds(q) == bounds
    assert seq.update(2.0, (0.5 - 0.0099, 0.0099, -0.0099)) == "B"
    assert seq.target.name == "C" and not seq.done
    assert seq.update(3.0, (0.0, -0.5, 0.5)) == "C" and seq.done
    assert seq.reached == [("B", 2.0), ("C", 3.0)]
    assert seq.update(4.0, (0.0, -0.5, 0.5)) is None
    assert seq.distance_text(0.01234) == " 0.0123 rad"
    assert "B [0.500, 0.000, 0.000] rad (payload 2 kg at tool)" in seq.describe()


@given(st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=8).flatmap(
    lambda w: st.tuples(st.just(w), st.lists(st.floats(-3.0, 3.0), min_size=len(w), max_size=len(w)),
                        st.lists(st.floats(-5.0, 5.0), min_size=len(w), max_size=len(w)),
                        st.floats(1e-4, 0.5), st.floats(0.0, 100.0), st.floats(0.1, 50.0))))
@settings(max_examples=200, deadline=None)
def test_joint_sequencer_properties(case) -> None:
    """For any N, goal, state and funnel: reached iff max_j |w_j - q_j| < tol; each bound is at
    least b deg/s and equals eq. (61); the rate is the derivative of eq. (61) along qdot."""
    w, q, qd, tol, a, b = case
    n = len(w)
    task = JointSpaceTask(tuple(f"j{i}" for i in range(n)), tuple(q), tol, a, b,
                          (JointWaypoint("B", tuple(w)),), None)
    seq = JointSpaceSequencer(task)
    bounds, rates = seq.funnel(q, qd)
    assert len(bounds) == len(rates) == n
    for j in range(n):
        assert bounds[j] >= b * DEG * (1 - 1e-12)
        assert bounds[j] == pytest.approx((a * (w[j] - q[j]) ** 2 + b) * DEG)
        assert rates[j] == pytest.approx(-2.0 * a * (w[j] - q[j]) * qd[j] * DEG, abs=1e-12)
    err = max(abs(x - y) for x, y in zip(w, q))
    assert (seq.update(0.0, q) == "B") == (err < tol)
    assert seq.done == (err < tol)


def test_joint_sequencer_rejects_bad_task() -> None:
    base = parse_joint_waypoints(doc3())
    with pytest.raises(ValueError, match="tolerance_rad"):
        JointSpaceSequencer(dataclasses.replace(base, tolerance_rad=0.0))
    with pytest.raises(ValueError, match="funnel b"):
        JointSpaceSequencer(dataclasses.replace(base, funnel_b=0.0))
    with pytest.raises(ValueError, match="funnel a"):
        JointSpaceSequencer(dataclasses.replace(base, funnel_a=-1.0))
