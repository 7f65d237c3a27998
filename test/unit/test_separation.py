"""Speed and separation monitoring (core/separation.py, core/stop_hold.py, formats/people_file.py,
sim_node/loops/separation.py; docs/separation.md): the law, its conservative per-joint bounds,
stops that hold, the people file, and the Panda preset with people, checked from the recorded
joint states with forward kinematics and the ISO/TS 15066 formula written out here."""

from __future__ import annotations

import dataclasses
import math
import random
from pathlib import Path
from typing import List

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from constrained_smc_ros.analysis import plotting
from constrained_smc_ros.core.separation import (
    Person,
    SeparationParams,
    allowed_speed,
    capsule_distance,
    protective_distance,
    separation_bounds,
)
from constrained_smc_ros.core.stop_hold import StopHold
from constrained_smc_ros.formats.people_file import load_people, parse_people
from separation_check import least_margin
from sim_node.loops import arm

CONFIG = Path(__file__).resolve().parents[2] / "config"
P = SeparationParams()
FLOOR = [0.172] * 2


# ---------------------------------------------------------------- the law


@settings(max_examples=200, deadline=None)
@given(v=st.floats(0.0, 3.0))
def test_the_allowed_speed_inverts_the_protective_distance(v: float) -> None:
    s = protective_distance(v, P)
    assert allowed_speed(s, P) == pytest.approx(v, abs=1e-9)
    assert allowed_speed(s - 1e-3, P) < v or v == 0.0


def test_inside_the_stopped_arms_distance_nothing_may_approach_and_following_needs_less_than_a() -> None:
    s0 = protective_distance(0.0, P)
    assert s0 == pytest.approx(1.6 * 0.15 + 0.1) and allowed_speed(s0, P) == 0.0 == allowed_speed(0.0, P)
    # both approaching at the allowed speed: the allowed speed falls at less than a
    s, dt = 2.0, 1e-4
    while allowed_speed(s, P) > 0.0:
        v = allowed_speed(s, P)
        s -= (P.person_speed_m_s + v) * dt
        assert (v - allowed_speed(s, P)) / dt < P.deceleration_m_s2


def test_capsule_distance_is_horizontal_within_the_height_and_to_the_end_above() -> None:
    person = Person(1.0, 0.0, 0.25, 1.8)
    d, u = capsule_distance((0.0, 0.0, 1.0), 0.05, person)
    assert d == pytest.approx(0.7) and u == pytest.approx((1.0, 0.0, 0.0))
    d, u = capsule_distance((1.0, 0.0, 2.1), 0.05, person)
    assert d == pytest.approx(0.3 - 0.3) and u == pytest.approx((0.0, 0.0, -1.0))


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 10_000), dist=st.floats(0.4, 3.0))
def test_with_every_joint_inside_its_bounds_no_point_approaches_faster_than_allowed(seed: int, dist: float) -> None:
    rng = random.Random(seed)
    n, points = 3, 4
    person = Person(0.0, 0.0, 0.25, 1.8)
    pts, jacs = [], []
    for _ in range(points):
        ang = rng.uniform(0, 2 * math.pi)
        pts.append((dist * math.cos(ang), dist * math.sin(ang), rng.uniform(0.0, 1.5)))
        jacs.append([[rng.uniform(-1, 1) for _ in range(n)] for _ in range(3)])
    ceiling = [rng.uniform(0.5, 2.0) for _ in range(2 * n)]
    res = separation_bounds(pts, jacs, [person], ceiling, [0.172] * n, P)
    for point, jac in zip(pts, jacs):
        d, u = capsule_distance(point, P.link_radius_m, person)
        c = [sum(u[r] * jac[r][j] for r in range(3)) for j in range(n)]
        worst = sum(cj * res.bounds[j] if cj > 0 else -cj * res.bounds[n + j] for j, cj in enumerate(c))
        assert worst <= allowed_speed(d, P) + 1e-9
    if min(capsule_distance(p, P.link_radius_m, person)[0] for p in pts) < protective_distance(0.0, P):
        assert res.stopped and res.bounds == [0.0] * (2 * n)  # a protective stop
        return
    # direction-aware: a side whose motion takes every point away keeps its ceiling
    for j in range(n):
        for side, sign in ((0, 1.0), (1, -1.0)):
            away = all(sign * sum(u[r] * jac[r][j] for r in range(3)) <= 0.0
                       for u, jac in ((capsule_distance(p, P.link_radius_m, person)[1], jac)
                                      for p, jac in zip(pts, jacs)))
            if away:
                assert res.bounds[side * n + j] == ceiling[side * n + j]


def test_stale_people_or_a_person_inside_stop_every_joint_and_small_shares_stop_a_joint() -> None:
    jac = [[1.0, 0.1], [0.0, 0.0], [0.0, 0.0]]
    ceiling = [1.0, 1.0, 1.0, 1.0]
    assert separation_bounds([(0.0, 0.0, 0.5)], [jac], None, ceiling, FLOOR, P).bounds == [0.0] * 4
    close = Person(0.5, 0.0, 0.25, 1.8)  # 0.17 m from the sphere: inside S_p(0) = 0.34 m
    res = separation_bounds([(0.0, 0.0, 0.5)], [jac], [close], ceiling, FLOOR, P)
    assert res.stopped and res.bounds == [0.0] * 4
    near = Person(0.75, 0.0, 0.25, 1.8)  # 0.42 m: allowed 0.05 m/s, shares below l_f
    res = separation_bounds([(0.0, 0.0, 0.5)], [jac], [near], ceiling, FLOOR, P)
    assert res.bounds[0] == 0.0 and res.bounds[1] == 0.0 and res.bounds[2:] == [1.0, 1.0]


def test_a_stopped_joint_holds_where_it_was_and_is_released_at_the_floor() -> None:
    hold = StopHold([0.2, 0.2], [6.0, 6.0])
    bounds = ([1.0, 1.0], [1.0, 1.0], [0.0, 0.0], [0.0, 0.0])
    w, b = hold.apply(bounds, [0.1, 0.2], [0.0, 0.0], [1.0, 2.0])
    assert w == [1.0, 2.0] and b is bounds  # nothing held: the same objects
    # stopped moving at 0.12 rad/s: held where 6 rad/s^2 brings it to rest, 0.0012 rad on
    w, b = hold.apply(([0.0, 1.0], [1.0, 1.0], [-5.0, 0.0], [0.0, 0.0]), [0.1, 0.2], [0.12, 0.3], [1.0, 2.0])
    assert list(w) == [pytest.approx(0.1012), 2.0] and b[0] == [0.2, 1.0] and b[2] == [0.0, 0.0]
    assert hold.stops == 1
    w, b = hold.apply(([0.1, 1.0], [1.0, 1.0], [6.0, 0.0], [0.0, 0.0]), [0.15, 0.3], [0.0, 0.0], [1.0, 2.0])
    assert list(w)[0] == pytest.approx(0.1012) and b[0][0] == 0.2  # rising, still below l_f: held
    w, b = hold.apply(([0.2, 1.0], [1.0, 1.0], [6.0, 0.0], [0.0, 0.0]), [0.15, 0.3], [0.0, 0.0], [1.0, 2.0])
    assert list(w) == [1.0, 2.0] and hold.holding() == ()


# ---------------------------------------------------------------- the people file


def test_people_move_along_their_path_and_the_tracker_reports_late() -> None:
    track = parse_people({"tracker": {"rate_hz": 10, "latency_s": 0.05}, "people": [
        {"name": "a", "radius_m": 0.2, "height_m": 1.7, "path": [{"t": 1.0, "x": 0.0, "y": 0.0},
                                                                 {"t": 2.0, "x": 1.0, "y": 2.0}], "leave_s": 3.0}]})
    assert track.at(0.5) == [] and track.at(1.5)[0][:2] == pytest.approx((0.5, 1.0))
    assert track.at(2.5)[0][:2] == (1.0, 2.0) and track.at(3.0) == []
    t_k, seen = track.sample(1.58)  # the 1.5 s sample arrived at 1.55 s
    assert t_k == pytest.approx(1.5) and seen[0][:2] == pytest.approx((0.5, 1.0))
    assert track.sample(0.04) == (-math.inf, [])


@pytest.mark.parametrize("doc, message", [
    ({"people": []}, "non-empty list 'people'"),
    ({"people": [{"name": "a", "path": [{"t": 0, "x": 0}]}]}, "person 'a': path[0] must be {t, x, y}"),
    ({"people": [{"name": "a", "radius_m": -1, "path": [{"t": 0, "x": 0, "y": 0}]}]}, "person 'a': radius_m"),
    ({"people": [{"name": "a", "path": [{"t": 1, "x": 0, "y": 0}, {"t": 1, "x": 0, "y": 0}]}]},
     "person 'a': path[1] t = 1 s must be after 1 s"),
    ({"people": [{"name": "a", "path": [{"t": 0, "x": 0, "y": 0}]}, {"name": "a", "path": [{"t": 0, "x": 0, "y": 0}]}]},
     "person 'a': named twice"),
    ({"people": [{"name": "a", "path": [{"t": 0, "x": 0, "y": 0}]}], "tracker": {"rate": 3}}, "tracker takes"),
])
def test_a_bad_people_file_is_refused_in_one_line_naming_the_entry(doc, message) -> None:
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("{", r"\{")):
        parse_people(doc, "f.yaml")


# ---------------------------------------------------------------- the Panda preset with people


def _people_file(tmp_path: Path, people: List[dict], **tracker) -> Path:
    path = tmp_path / f"people{len(list(tmp_path.iterdir()))}.yaml"
    doc = {"people": people}
    if tracker:
        doc["tracker"] = {"rate_hz": 30, "latency_s": 0.05, **tracker}
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


def _run(people: Path = None, monitor: bool = True, duration_s: float = 30.0, series: bool = False):
    argv = ["--robot", "panda", "--duration-s", str(duration_s)] + (["--people", str(people)] if people else [])
    sc = arm.scenario_from_args(arm.build_parser().parse_args(argv + ([] if monitor else ["--no-separation-monitor"])))
    return arm.run_arm(dataclasses.replace(sc, record=True, separation_series=series))


def _independent_margin(trace, people_path: Path) -> float:
    """Least S - S_p over the run from the recorded joint states (test/support/separation_check.py)."""
    track = load_people(people_path)
    return least_margin(trace.t, trace.q, lambda t: [tuple(p) for p in track.at(t)],
                        reaction_time=P.reaction_time_s, uncertainty=P.uncertainty_m + P.intrusion_m,
                        link_radius=P.link_radius_m, deceleration=P.deceleration_m_s2)


def test_a_person_walking_toward_the_arm_slows_and_stops_it_outside_the_protective_distance() -> None:
    path = CONFIG / "people_example.yaml"
    m, trace = _run(path, series=True)
    s = m["separation"]
    series = m["separation_series"]
    least = min(a - b for a, b in zip(series["separation_m"], series["protective_m"]))
    assert len(series["t_s"]) == len(trace) and least == pytest.approx(s["min_margin_m"], abs=1e-6)
    fig = plotting.make_separation(series)
    assert [len(ax.get_lines()) for ax in fig.axes] == [2, 2]
    assert m["reached"] == ["B", "C"] and m["violation_plant_steps"] == 0, m
    assert s["min_margin_m"] >= 0.0 and s["moving_inside_s"] == 0.0 and s["time_slowed_s"] > 1.0, s
    assert s["time_joint_stopped_s"] > 1.0, s  # the approaching joints stopped while the visitor stood
    assert _independent_margin(trace, path) >= -1e-3  # 5-sample finite differences: mm
    assert m["t_waypoints"]["B"] > 5.0  # B waited for the visitor to leave (3.97 s without)
    m_off, trace_off = _run(path, monitor=False)
    assert m_off["separation"]["min_margin_m"] < -0.3 and _independent_margin(trace_off, path) < -0.3


def test_a_person_who_walks_into_the_stopped_arms_reach_finds_it_stopped(tmp_path: Path) -> None:
    path = _people_file(tmp_path, [{"name": "v", "radius_m": 0.25, "height_m": 1.8, "path": [
        {"t": 0.0, "x": 2.6, "y": -0.2}, {"t": 1.0, "x": 0.93, "y": -0.2}, {"t": 1.5, "x": 0.6, "y": 0.0},
        {"t": 4.0, "x": 0.6, "y": 0.0}, {"t": 5.0, "x": 2.6, "y": -1.0}]}])
    m, trace = _run(path)
    s = m["separation"]
    assert s["min_distance_m"] < s["protective_distance_stopped_m"] and s["moving_inside_s"] == 0.0, s
    assert m["reached"] == ["B", "C"] and m["t_waypoints"]["B"] > 5.0, m
    moving = [k for k in range(len(trace)) if 2.0 < trace.t[k] < 4.0
              and max(abs(v) for v in trace.q_dot[k]) > 1e-3]
    assert moving == []  # while the person was within reach, nothing moved
    m_off, _ = _run(path, monitor=False)
    assert m_off["separation"]["moving_inside_s"] > 0.0


def test_a_person_behind_the_motion_costs_almost_no_time(tmp_path: Path) -> None:
    path = _people_file(tmp_path, [{"name": "v", "radius_m": 0.25, "height_m": 1.8,
                                    "path": [{"t": 0.0, "x": -1.2, "y": 0.0}]}])
    m, _ = _run(path)
    alone, _ = _run()
    assert m["reached"] == ["B", "C"] and m["t_waypoints"]["C"] <= 1.05 * alone["t_waypoints"]["C"], (m, alone)


def test_a_silent_people_stream_stops_the_arm(tmp_path: Path) -> None:
    path = _people_file(tmp_path, [{"name": "v", "radius_m": 0.25, "height_m": 1.8,
                                    "path": [{"t": 0.0, "x": 3.0, "y": 3.0}]}], silent_from_s=1.0)
    m, trace = _run(path, duration_s=4.0)
    assert m["reached"] == [] and m["separation"]["time_stopped_s"] > 2.5, m
    # the newest sample is 1.0 s, stale 0.2 s after it arrived: every joint held from then on
    t_stop = 1.0 + 0.05 + P.stale_timeout_s
    after = [max(abs(v) for v in trace.q_dot[k]) for k in range(len(trace)) if trace.t[k] > t_stop + 0.3]
    assert after and max(after) < 1e-3
    print(f"silent stream: |qdot| {max(abs(v) for v in trace.q_dot[int(t_stop * 1000)])} rad/s at {t_stop} s, "
          f"max {max(after):.2e} rad/s from {t_stop + 0.3} s")


def test_people_coming_and_going_two_at_once_and_one_inside_at_start(tmp_path: Path) -> None:
    came = _people_file(tmp_path, [{"name": "v", "radius_m": 0.25, "height_m": 1.8, "leave_s": 4.0,  # appears, goes
                                    "path": [{"t": 1.0, "x": 2.6, "y": -0.2}, {"t": 2.0, "x": 0.93, "y": -0.2}]},
                                   {"name": "w", "radius_m": 0.3, "height_m": 1.9,
                                    "path": [{"t": 0.0, "x": -1.0, "y": 1.0}]}])
    m, _ = _run(came)
    s = m["separation"]
    assert m["reached"] == ["B", "C"] and s["min_margin_m"] >= 0.0 and m["violation_plant_steps"] == 0, m
    assert s["people"] == ["v", "w"] and s["time_joint_stopped_s"] > 1.0
    inside = _people_file(tmp_path, [{"name": "v", "radius_m": 0.25, "height_m": 1.8, "leave_s": 3.0,
                                      "path": [{"t": 0.0, "x": 0.5, "y": 0.0}]}])
    m, trace = _run(inside)
    start = trace.q[0]
    held = [k for k in range(len(trace)) if trace.t[k] < 3.0]
    assert max(abs(a - b) for k in held for a, b in zip(trace.q[k], start)) < 1e-3  # it did not start
    assert m["reached"] == ["B", "C"] and m["t_waypoints"]["B"] > 3.0
