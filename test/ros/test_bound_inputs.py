"""Issue 9: never faster than the bounds the controller knows.

The start-up race (a set-point before the first funnel bound), overrides from publishers of each
usual QoS profile, a latched override that was there before the controller, and a publisher of
the wrong message type.  Real node processes, one domain per test.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Optional

import pytest
import yaml
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, Float64MultiArray

from bound_harness import (
    CONTROLLER,
    FALLBACK,
    LATCHED,
    SIM,
    bound_publisher,
    first_command_line,
    newest_stamp,
    publish_next,
    rows_after,
    wait_output,
)
from constrained_smc_ros.core.controller_state import STATE_FIELDS
from controller_harness import ERROR, Robot, start_controller, wait_diag
from rosutil import NodeProcess, Probe, wait_for
from system_util import WAYPOINTS, joint_state_row, start_system

pytestmark = pytest.mark.ros
#: controller_state: values per joint, and where the bounds in force are in a row
K, UP, LO = len(STATE_FIELDS), STATE_FIELDS.index("l_upper"), STATE_FIELDS.index("l_lower")


# -- the start-up race ------------------------------------------------------------------------------------
@pytest.mark.parametrize("rule", ["required", "publisher"])
def test_a_silent_bound_publisher_holds_the_arm_at_the_fallback_until_its_bounds_arrive(
        node_env, domain_id, tmp_path, rule):
    """The set-point comes first; a velocity_bounds publisher is silent for 3 s.  ``required``:
    the topic is named in required_bound_sources (the paper config); ``publisher``: it is not,
    and the publisher alone makes it expected."""
    probe = Probe(domain_id)
    procs = []
    node = probe.node
    try:
        rows = probe.collect(JointState, "joint_states", 100, joint_state_row)
        ref = node.create_publisher(JointState, "joint_reference", LATCHED)
        bounds_pub = node.create_publisher(Float64MultiArray, "velocity_bounds", 10)  # rclpy default QoS
        msg = JointState()
        msg.name = ["joint1", "joint2"]
        msg.position = list(WAYPOINTS[1].q)  # B: joint 1 has 2.5 rad to go
        ref.publish(msg)
        ctrl_args = ["-p", "required_bound_sources:=[]"] if rule == "publisher" else []
        ctrl = NodeProcess.module("controller", CONTROLLER, node_env, tmp_path, ctrl_args)
        sim = NodeProcess.module("sim", SIM, node_env, tmp_path)
        procs = [ctrl, sim]
        probe.wait_matched("joint_states", procs=procs)
        # the first torque releases the brake: from then on the arm moves on the fallback bound
        wait_for(lambda: rows and any(e != 0.0 for e in rows[-1][5]), 30, "brake released", procs=procs)
        t_start = newest_stamp(probe, rows)
        wait_for(lambda: newest_stamp(probe, rows) > t_start + 3.0, 30, "3 s of silence", procs=procs)
        t_bound = newest_stamp(probe, rows)
        silent = rows_after(probe, rows, t_start, t_bound)
        worst = max(max(abs(r[3]), abs(r[4])) for r in silent)
        print(f"{rule}: max |qdot| while velocity_bounds was silent: {worst:.4f} rad/s (fallback {FALLBACK})")
        assert len(silent) > 1000 and worst < FALLBACK
        assert worst > 0.5 * FALLBACK  # it moved, at the fallback's pace
        assert "velocity_bounds (waiting)" in first_command_line(ctrl)
        # the bounds arrive (a 50 Hz stream of 1 rad/s): obeyed, and the motion goes on faster
        timer = node.create_timer(0.02, lambda: bounds_pub.publish(Float64MultiArray(data=[1.0, 1.0])))
        wait_for(lambda: any(abs(r[3]) > 0.6 for r in rows_after(probe, rows, t_bound)), 30,
                 "joint 1 faster than 0.6 rad/s under the 1 rad/s bound", procs=procs)
        wait_for(lambda: newest_stamp(probe, rows) > t_bound + 2.0, 30, "2 s under the bound", procs=procs)
        node.destroy_timer(timer)
        after = rows_after(probe, rows, t_bound)
        assert all(abs(r[3]) < 1.0 and abs(r[4]) < 1.0 for r in after)
        assert "Traceback" not in ctrl.output()
    finally:
        for p in procs:
            p.stop(signal.SIGINT)
            p.close()
        probe.close()


# -- overrides from any usual profile ------------------------------------------------------------------------
PROFILES = ("sensor", "default", "latched")  # the best-effort stream first: it repeats its newest data


def long_move(tmp_path: Path) -> Path:
    """Joint-space waypoints for the manager: one move of joint 1 by 4 rad from WP-A (the paper's
    A to B is 2.5 rad), joint 2 held: joint 1 cruises again after each override."""
    start = [float(v) for v in WAYPOINTS[0].q]
    path = tmp_path / "long_move.yaml"
    path.write_text(yaml.safe_dump({
        "joints": ["joint1", "joint2"], "start": start, "tolerance_rad": 0.01, "funnel": {"a": 26.26, "b": 10.0},
        "waypoints": [{"name": "far", "positions": [start[0] + 4.0, start[1]]}]}))
    return path


def test_an_override_of_each_profile_is_obeyed_within_0_5_s_held_and_released(node_env, domain_id, tmp_path):
    """One system, the profiles one after another in one long move: each time joint 1 cruises, a
    0.3 rad/s override from a publisher of that profile (its own process), obeyed within 0.5 s,
    held 2 s, cleared (empty data) and released."""
    bound = 0.3
    probe = Probe(domain_id)
    procs = {}
    setters = {}
    try:
        rows = probe.collect(JointState, "joint_states", 100, joint_state_row)
        cstate = probe.collect(Float64MultiArray, "controller_state", 100, lambda m: (time.monotonic(), tuple(m.data)))
        # a monitor with nothing to limit yet says so (empty data) once it has matched the
        # controller: a bound topic with a silent publisher would count as the fallback bound
        for profile in PROFILES:
            setters[profile] = bound_publisher(f"setter_{profile}", node_env, tmp_path, "velocity_bounds_override",
                                               profile, "-", f"{bound},{bound}", "-")

        def ready(ps) -> None:
            probe.wait_matched("joint_states", procs=ps)
            for setter in setters.values():
                wait_output(setter, "ready", procs=ps)
                publish_next(setter, 1, ps)

        procs = start_system(node_env, tmp_path, before_manager=ready, manager_args=[
            "-p", f"waypoints_file:={long_move(tmp_path)}", "-p", "keep_running:=true"])
        plist = list(procs.values())
        t_clear = -1.0
        for profile in PROFILES:
            setter = setters[profile]
            # joint 1 cruises at about 1.5 rad/s (again)
            t_leg = t_clear
            wait_for(lambda: any(abs(r[3]) > 1.2 for r in rows_after(probe, rows, t_leg)), 60,
                     f"{profile}: joint 1 faster than 1.2 rad/s", procs=plist)
            t_set = newest_stamp(probe, rows)
            publish_next(setter, 2, plist)
            wait_for(lambda: newest_stamp(probe, rows) > t_set + 2.0, 30, f"{profile}: 2 s under the override",
                     procs=plist)
            t_clear = newest_stamp(probe, rows)
            during = rows_after(probe, rows, t_set, t_clear)
            over = [r[0] for r in during if abs(r[3]) >= bound or abs(r[4]) >= bound]
            transient = (max(over) - t_set) if over else 0.0
            print(f"{profile}: override obeyed {transient * 1e3:.1f} ms after it was published "
                  f"(joint 1 at {abs(during[0][3]):.2f} rad/s then)")
            assert abs(during[0][3]) > 1.0, profile  # the arm was cruising when the override came
            assert transient < 0.5, profile
            held = [r for r in during if r[0] > t_set + transient]
            # not vacuous: states over most of the 2 s (a loaded probe may miss some of the 1 kHz stream)
            assert len(held) > 200 and held[-1][0] - held[0][0] > 1.4, profile
            assert all(abs(r[3]) < bound and abs(r[4]) < bound for r in held), profile
            publish_next(setter, 3, plist)  # empty data: clear
            t_clear_wall = time.monotonic()
            # released: the controller's bound rises above the override, and joint 1 speeds up again
            wait_for(lambda: any(st[UP] > bound + 0.05 for t, st in list(cstate) if t > t_clear_wall), 10,
                     f"{profile}: bound above the override", procs=plist)
            wait_for(lambda: any(abs(r[3]) > bound + 0.1 for r in rows_after(probe, rows, t_clear)), 20,
                     f"{profile}: joint 1 faster than the override again", procs=plist)
            if profile == "sensor":  # its stream of empty data would clear the next profile's override
                setter.stop(signal.SIGINT)
    finally:
        for p in list(setters.values()) + list(procs.values()):
            p.stop(signal.SIGINT)
            p.close()
        probe.close()


def test_a_latched_override_published_before_the_controller_starts_is_in_force_from_its_first_command(
        node_env, domain_id, tmp_path):
    bound = 0.3
    probe = Probe(domain_id)
    procs = {}
    setter: Optional[NodeProcess] = None
    try:
        rows = probe.collect(JointState, "joint_states", 100, joint_state_row)
        cstate = probe.collect(Float64MultiArray, "controller_state", 100, lambda m: tuple(m.data))
        setter = bound_publisher("setter", node_env, tmp_path, "velocity_bounds_override", "latched",
                                 f"{bound},{bound}", now=True)
        wait_output(setter, "published 1")
        # a latched value reaches the controller when it discovers the publisher, which can take
        # seconds; named in required_bound_sources the override is waited for (its fallback) until then
        procs = start_system(node_env, tmp_path, controller_args=[
            "-p", "required_bound_sources:=[velocity_bounds, velocity_bounds_override]"],
            before_manager=lambda ps: probe.wait_matched("joint_states", procs=ps))
        plist = list(procs.values())
        wait_for(lambda: rows and any(e != 0.0 for e in rows[-1][5]), 30, "brake released", procs=plist)
        t0 = newest_stamp(probe, rows)
        wait_for(lambda: newest_stamp(probe, rows) > t0 + 3.0, 30, "3 s of motion", procs=plist)
        line = first_command_line(procs["controller"])
        print(line)
        upper = [float(v) for v in line.split("upper [", 1)[1].split("]", 1)[0].split(",")]
        lower = [float(v) for v in line.split("lower [", 1)[1].split("]", 1)[0].split(",")]
        assert max(upper + lower) <= bound
        moving = rows_after(probe, rows, t0)
        assert all(abs(r[3]) < bound and abs(r[4]) < bound for r in moving)
        assert max(abs(r[3]) for r in moving) > 0.5 * bound  # it moved
        with probe.lock:  # the override itself is the bound (not only the fallback below it)
            assert any(st[UP] == bound and st[LO] == bound for st in cstate)  # joint 1 (joint 2: its funnel is lower)
            assert all(max(st[UP], st[LO], st[K + UP], st[K + LO]) <= bound for st in cstate)
    finally:
        for p in ([setter] if setter else []) + list(procs.values()):
            p.stop(signal.SIGINT)
            p.close()
        probe.close()


# -- a publisher that cannot deliver ---------------------------------------------------------------------------
def test_a_publisher_of_the_wrong_type_is_an_error_in_diagnostics(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    other = Probe(domain_id, name="wrong_type")
    ctrl = start_controller(node_env, tmp_path)
    try:
        wait_for(lambda: len(robot.cmds()) >= 5, 30, "commands", procs=[ctrl])
        pub = other.node.create_publisher(Float32MultiArray, "velocity_bounds_override", 10)
        pub.publish(Float32MultiArray(data=[0.1, 0.1]))
        t0 = time.monotonic()
        level, msg, values = wait_diag(robot, lambda lv, m, v: lv == ERROR, 10, "ERROR in diagnostics",
                                       procs=[ctrl], since=t0)
        assert "velocity_bounds_override" in msg and "std_msgs/msg/Float32MultiArray" in msg, msg
        assert any("Float32MultiArray" in v for k, v in values.items() if k.startswith("incident."))
        # logged once, and the wrong-typed publisher does not make the override expected
        assert ctrl.output().count("publisher of type std_msgs/msg/Float32MultiArray") == 1
        assert values["velocity_bounds_override.waiting"] == "false"
        # gone: the error clears
        other.node.destroy_publisher(pub)
        t1 = time.monotonic()
        wait_diag(robot, lambda lv, m, v: lv < ERROR and not any(k.startswith("incident.") for k in v), 20,
                  "the error cleared", procs=[ctrl], since=t1)
    finally:
        other.close()
        robot.close()
        ctrl.stop()
        ctrl.close()


# -- across the lifecycle -------------------------------------------------------------------------------------
def test_a_required_source_is_waited_for_exactly_as_its_fallback_across_deactivate_and_activate(
        node_env, domain_id, tmp_path):
    """No bound publisher at all, ``velocity_bounds`` required (the config): every torque is the
    core's torque for the fallback bound, before and after deactivate/activate, with a WARN
    naming the source; the first funnel message ends the wait."""
    from lifecycle_msgs.msg import Transition

    from controller_harness import PI, assert_close, change_state, expected_tau

    qd = (0.3, -0.3)  # above the fallback's manifold (0.2 - 0.07): the constraint law acts
    robot = Robot(domain_id, qd=qd, clear_bounds=False)
    robot.probe.node.destroy_publisher(robot.bounds_pub)  # nobody publishes bounds
    robot.probe.node.destroy_publisher(robot.override_pub)
    ctrl = start_controller(node_env, tmp_path, "velocity_bounds_timeout:=0.0")
    try:
        wait_for(lambda: len(robot.cmds()) >= 5, 30, "commands", procs=[ctrl])
        waiting = expected_tau(qd=qd, bound=FALLBACK)
        assert_close(robot.cmds()[-1], waiting)
        assert expected_tau(qd=qd, bound=PI) != waiting  # the bound matters at this state
        t0 = time.monotonic()
        _, msg, v = wait_diag(robot, lambda lv, m, v: "velocity_bounds: waiting for its first bound" in m, 10,
                              "WARN naming the source", procs=[ctrl], since=t0)
        assert v["velocity_bounds.waiting"] == "true" and v["bound.limiting"].startswith("velocity_bounds (waiting)")
        assert change_state(robot, Transition.TRANSITION_DEACTIVATE)
        assert change_state(robot, Transition.TRANSITION_ACTIVATE)
        t1 = time.monotonic()
        wait_for(lambda: len(robot.cmds(t1)) >= 5, 10, "commands after re-activation", procs=[ctrl])
        assert_close(robot.cmds()[-1], waiting)
        # the funnel speaks: its bound 2.0 (under the ceiling pi) replaces the fallback, reached at
        # the rise limit eta_dot_max; latched and held (timeout 0 here)
        pub = robot.probe.node.create_publisher(Float64MultiArray, "velocity_bounds", LATCHED)
        pub.publish(Float64MultiArray(data=[2.0, 2.0]))
        wait_for(lambda: any(s[4] == 2.0 for s in robot.ctrl_states()), 10, "funnel bound 2.0", procs=[ctrl])
        wait_for(lambda: abs(robot.cmds()[-1][0] - expected_tau(qd=qd, bound=2.0)[0]) < 1e-9, 5,
                 "the torque for the funnel's bound", procs=[ctrl])
    finally:
        robot.close()
        ctrl.stop()
        ctrl.close()
