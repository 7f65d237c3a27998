"""Issue 4, faults: bad messages over real topics, silent sources, lost feedback and commands,
effort saturation, a killed controller, diagnostics.  Real node processes, one domain per test.

The probe node in the test process plays the robot (joint states at 100 Hz from a timer) so
that the expected torque of every step is known exactly: the controller's output for a
constant state is the core's output for that state, to the last bit.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from typing import Dict

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.models.two_link_equations import gravity
from constrained_smc_ros.ros.qos import QOS_COMMAND, QOS_LATCHED
from rosutil import REPO, NodeProcess, Probe, wait_for
from system_util import funnel_ratios, joint_state_row, read_summary, start_system

sys.path.insert(0, str(REPO / "benchmarks"))

from controller_harness import (
    CONTROLLER,
    ERROR,
    MODEL,
    OK,
    QD,
    SIM,
    WARN,
    Q,
    Robot,
    W,
    all_finite_commands,
    assert_close,
    assert_throttled,
    burst_until_counted,
    close_all,
    expected_tau,
    joint_state,
    running,
    send_until_counted,
    start_controller,
    wait_diag,
)

pytestmark = pytest.mark.ros
#: controller_state values per joint: joint 2's row starts at K (fields as STATE_FIELDS orders them:
#: 0 mode, 4 l_upper, 5 l_lower, 6 eta_upper, 7 eta_lower)
K = len(STATE_FIELDS)


# -- bounds ----------------------------------------------------------------------------------------
def test_bad_bound_messages_are_rejected_counted_logged_and_the_last_valid_bound_kept(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    # a count is seen one diagnostics period after its message
    ctrl = start_controller(node_env, tmp_path, "diagnostics_period:=0.25")
    try:
        running(robot, ctrl)
        robot.override_pub.publish(Float64MultiArray(data=[0.5, 0.5]))
        wait_for(lambda: any(s[4] == 0.5 for s in robot.ctrl_states()), 10, "override 0.5 in effect", procs=[ctrl])
        t_valid = time.monotonic()
        bad_override = [[math.nan, 0.5], [math.inf, 0.5], [0.5, -0.1], [-1e-9, 0.5], [0.5, 0.5, 0.5],
                        [0.5, 0.5, 0.5, 0.5, math.nan, 0.0, 0.0, 0.0]]
        bad_funnel = [[math.nan, 1.0], [1.0, 1.0, 1.0, 1.0, 1.0], [-1.0, -1.0]]
        for i, data in enumerate(bad_override):
            # one at a time: the latched reader keeps one sample, a burst would be merged
            robot.override_pub.publish(Float64MultiArray(data=data))
            wait_diag(robot, lambda lv, msg, v: v.get("rejected.velocity_bounds_override") == str(i + 1), 10,
                      f"bad override {i + 1} counted", procs=[ctrl])
        for i, data in enumerate(bad_funnel):
            send_until_counted(robot, lambda: robot.bounds_pub.publish(Float64MultiArray(data=data)),
                               "rejected.velocity_bounds", i + 1, procs=[ctrl])
        wait_diag(robot, lambda lv, msg, v: v.get("rejected.velocity_bounds_override") == str(len(bad_override))
                  and v.get("rejected.velocity_bounds") == str(len(bad_funnel)), 10,
                  "rejection counts in /diagnostics", procs=[ctrl])
        after = robot.ctrl_states(t_valid)
        assert len(after) > 10
        # the last valid bound (0.5) stays in effect on both joints and sides
        assert all(s[4] == 0.5 and s[5] == 0.5 and s[K + 4] == 0.5 and s[K + 5] == 0.5 for s in after)
        assert all_finite_commands(robot.cmds())
        out = ctrl.output()
        lines = [ln for ln in out.splitlines() if "rejected velocity_bounds" in ln]
        assert lines and "not finite" in out.split("rejected velocity_bounds", 1)[1].splitlines()[0]
        # throttled per topic: a burst of bad funnel messages, each counted, logs one line a second
        burst = burst_until_counted(robot, lambda: robot.bounds_pub.publish(Float64MultiArray(data=[math.nan, 1.0])),
                                    "rejected.velocity_bounds", 30, procs=[ctrl])
        assert_throttled(ctrl.output(), "rejected velocity_bounds:", len(bad_funnel) + burst)
    finally:
        close_all(robot, ctrl)


def test_the_throttle_check_fails_on_unthrottled_output() -> None:
    """Negative control of assert_throttled: lines 10 ms apart, or as many lines as rejections."""
    lines = "\n".join(f"[WARN] [{100.0 + 0.01 * k:.6f}] [c]: rejected joint_states: bad ({k + 1} so far)"
                      for k in range(5))
    with pytest.raises(AssertionError, match="apart"):
        assert_throttled(lines, "rejected joint_states", 30)
    spaced = "\n".join(f"[WARN] [{100.0 + 1.5 * k:.6f}] [c]: rejected joint_states: bad" for k in range(5))
    assert_throttled(spaced, "rejected joint_states", 30)
    with pytest.raises(AssertionError, match="nothing was held back"):
        assert_throttled(spaced, "rejected joint_states", 5)


def test_a_silent_funnel_times_out_to_the_fallback_while_the_override_holds(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    ctrl = start_controller(node_env, tmp_path)  # config: funnel timeout 0.1 s, override 0 (holds)
    try:
        running(robot, ctrl)
        t0 = time.monotonic()
        robot.override_pub.publish(Float64MultiArray(data=[1.5, 1.5]))
        robot.bounds_pub.publish(Float64MultiArray(data=[1.0, 1.0]))  # once, then silent
        # silent for > 0.1 s: counts as fallback_velocity_bound = 0.2
        wait_for(lambda: any(s[4] == 0.2 and s[K + 4] == 0.2 for s in robot.ctrl_states(t0)), 10,
                 "fallback bound 0.2", procs=[ctrl])
        _, msg, values = wait_diag(robot, lambda lv, m, v: lv == WARN and "velocity_bounds timed out" in m, 5,
                                   "WARN: velocity_bounds timed out", procs=[ctrl], since=t0)
        assert values["bound.limiting"].startswith("velocity_bounds (timed out)")
        # the funnel source is cleared: the held override (1.5) is the bound, reached at the rise limit
        robot.bounds_pub.publish(Float64MultiArray(data=[]))
        wait_for(lambda: any(s[4] == 1.5 for s in robot.ctrl_states()), 10, "override 1.5", procs=[ctrl])
        t_held = time.monotonic()
        # held for 2 s and more although nobody republishes (timeout 0)
        _, msg, values = wait_diag(
            robot, lambda lv, m, v: lv == OK and float(v["velocity_bounds_override.age_s"]) > 2.0, 10,
            "OK with a 2 s old override", procs=[ctrl], since=t_held)
        assert values["bound.joint1.upper"] == "1.5" and values["bound.joint2.lower"] == "1.5"
        assert all(s[4] == 1.5 and s[K + 5] == 1.5 for s in robot.ctrl_states(t_held))
    finally:
        close_all(robot, ctrl)


def test_a_bound_too_small_for_the_margin_clamps_eta_and_is_reported(node_env, domain_id, tmp_path):
    # moving at 0.5 rad/s, far above the bound: the constraint law is active
    robot = Robot(domain_id, qd=(0.5, -0.5))
    ctrl = start_controller(node_env, tmp_path)
    floor = 1.02 * 0.1  # 1.02 eta_m
    try:
        running(robot, ctrl)
        t0 = time.monotonic()
        robot.override_pub.publish(Float64MultiArray(data=[0.12, 0.12]))  # l - margin = 0.05 < eta_m
        wait_for(lambda: any(s[4] == 0.12 for s in robot.ctrl_states(t0)), 10, "bound 0.12", procs=[ctrl])
        s = [s for s in robot.ctrl_states(t0) if s[4] == 0.12][-1]
        assert s[6] == pytest.approx(floor) and s[7] == pytest.approx(floor)  # eta clamped to the floor
        assert s[0] == 1.0 and s[K] == 2.0  # joint 1 on c1, joint 2 on c2
        _, msg, v = wait_diag(robot, lambda lv, m, v: lv == WARN and "eta clamped" in m, 5,
                              "WARN: eta clamped", procs=[ctrl], since=t0)
        assert int(v["eta_clamp_count"]) > 0 and v["eta.joint1.upper"] == f"{floor:.6g}"
        # below the floor itself: eta = l / 2, still finite commands
        t1 = time.monotonic()
        robot.override_pub.publish(Float64MultiArray(data=[0.05, 0.05]))
        wait_for(lambda: any(s[4] == 0.05 for s in robot.ctrl_states(t1)), 10, "bound 0.05", procs=[ctrl])
        s = [s for s in robot.ctrl_states(t1) if s[4] == 0.05][-1]
        assert s[6] == pytest.approx(0.025)
        # once the estimated rate of the 0.12 -> 0.05 step is reset (held bound), exactly the core's torque
        tau = expected_tau(qd=(0.5, -0.5), bound=0.05)
        wait_for(lambda: abs(robot.cmds()[-1][0] - tau[0]) < 1e-9, 5, "torque for the held bound", procs=[ctrl])
        assert_close(robot.cmds()[-1], tau)
        assert all_finite_commands(robot.cmds())
        assert "eta clamped" in ctrl.output()
    finally:
        close_all(robot, ctrl)


def test_rates_are_estimated_when_missing_and_rises_are_rate_limited(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    ctrl = start_controller(node_env, tmp_path, "velocity_bounds_timeout:=1.0", "diagnostics_period:=0.1")
    node = robot.probe.node
    ramp = {"t0": None, "slope": -2.0, "on": False}

    def publish_ramp() -> None:  # N layout, no rates: l(t) = 2.5 + slope t, stamped by wall time
        if ramp["on"]:
            if ramp["t0"] is None:
                ramp["t0"] = time.monotonic()
            l_now = max(0.3, 2.5 + ramp["slope"] * (time.monotonic() - ramp["t0"]))
            robot.bounds_pub.publish(Float64MultiArray(data=[l_now, l_now]))

    node.create_timer(0.01, publish_ramp)
    try:
        running(robot, ctrl)
        t0 = time.monotonic()
        ramp["on"] = True
        wait_diag(robot, lambda lv, m, v: "bound.joint1.upper_dot" in v and float(v["bound.joint1.upper"]) < 0.6,
                  10, "the ramp below 0.6 rad/s", procs=[ctrl], since=t0)
        # a status's estimate is one finite difference of two messages as the controller received
        # them (a burst or a late delivery moves it); over the ramp's statuses its median is the slope's
        ramp_values = [v for _, _, v in robot.diag(t0)
                       if "bound.joint1.upper_dot" in v and 0.6 < float(v["bound.joint1.upper"]) < 2.3]
        assert len(ramp_values) >= 3, ramp_values
        rates = sorted(float(v["bound.joint1.upper_dot"]) for v in ramp_values)
        rate = rates[len(rates) // 2]
        assert -4.0 < rate < -0.5, f"estimated rates {rates} rad/s^2 for a -2 rad/s^2 ramp"
        assert all(v["bound.joint2.lower_dot"] == v["bound.joint1.upper_dot"] for v in ramp_values)
        # a steeper ramp than etadot_M = 6: the estimate is capped at -6
        ramp.update(t0=None, slope=-100.0)
        t1 = time.monotonic()
        _, _, v = wait_diag(robot, lambda lv, m, v: "bound.joint1.upper_dot" in v
                            and float(v["bound.joint1.upper"]) == 0.3, 10, "the steep ramp at its end",
                            procs=[ctrl], since=t1)
        # after the ramp the bound is held at 0.3 (quiet in value, rate reset by the next sample)
        ramp["on"] = False
        robot.bounds_pub.publish(Float64MultiArray(data=[]))
        # upward step 0.3 -> 3.0 on the override: eta may rise at etadot_M = 6 rad/s^2 at most (~0.45 s)
        robot.override_pub.publish(Float64MultiArray(data=[0.3, 0.3]))
        wait_for(lambda: robot.ctrl_states() and robot.ctrl_states()[-1][4] == 0.3, 10, "bound 0.3", procs=[ctrl])
        t2 = time.monotonic()
        robot.override_pub.publish(Float64MultiArray(data=[3.0, 3.0]))
        wait_for(lambda: robot.ctrl_states() and robot.ctrl_states()[-1][4] == 3.0, 10, "bound 3.0", procs=[ctrl])
        with robot.probe.lock:
            seq = [(t, s[4]) for t, s in robot.states if t >= t2]
        rising = [(t, l) for t, l in seq if 0.3 < l < 3.0]
        assert len(rising) >= 3, f"bound jumped: {seq[:10]}"
        t_first = rising[0][0]
        t_top = next(t for t, l in seq if l == 3.0)
        assert t_top - t_first >= 0.2, f"rose 2.7 rad/s in {t_top - t_first:.3f} s (limit 6 rad/s^2: 0.45 s)"
        assert all(b >= a for (_, a), (_, b) in zip(seq, seq[1:]))
        assert all_finite_commands(robot.cmds())
    finally:
        close_all(robot, ctrl)


def test_bound_step_recovery_is_within_tau_f():
    """The bound-step study in small (docs/studies/bound_step.md): after a downward step the velocity is
    admissible again, and for the exact law sigma_c <= 0, well within tau_f = sqrt(2) Delta / mu_c."""
    from bound_step import LAWS, LOOPS, run_step

    for law in LAWS:
        for l1 in (1.0, 0.2):
            r = run_step(l1, LOOPS[1], LAWS[law])
            assert r["delta"] > 0.3 and r["t_adm"] is not None and r["t_adm"] < r["tau_f"], r
            assert r["late_max_ratio"] < 1.0, r
            if law.startswith("exact"):
                assert r["t_sigma"] is not None and r["t_sigma"] <= r["tau_f"], r
                # Gamma = 1 instead of Gamma_m: sigma_c falls at about k_c0, not mu_c / sqrt(2)
                assert r["t_sigma"] == pytest.approx(r["decel_estimate"], rel=0.1), r


# -- joint states, references, commands -----------------------------------------------------------------
def test_bad_states_and_references_are_rejected_counted_and_never_reach_the_law(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    # a count is seen one diagnostics period after its message
    ctrl = start_controller(node_env, tmp_path, "diagnostics_period:=0.25")
    good = expected_tau()
    far = (1.0, 1.0)  # every bad message carries values that would change the torque
    bad_states = [
        joint_state((math.nan, Q[1]), QD),
        joint_state(Q, (QD[0], math.inf)),
        joint_state(far[:1], QD[:1], names=("joint1",)),  # a joint missing
        joint_state(far, QD, names=("joint1", "joint3")),  # an unknown joint
        joint_state(far + (0.0,), QD + (0.0,), names=("joint1", "joint2", "joint3")),  # an extra unknown joint
        joint_state(far, QD, names=("joint1", "joint1")),  # duplicate
        joint_state(far, QD[:1]),  # 2 names, 1 velocity
        joint_state(far, ()),  # no velocities
        joint_state(far, QD, offset_s=-1000.0),  # older than the last accepted one
    ]
    try:
        running(robot, ctrl)
        assert_close(robot.cmds()[-1], good)
        t0 = time.monotonic()
        for i, msg in enumerate(bad_states):
            send_until_counted(robot, lambda: robot.bad_state_pub.publish(msg), "rejected.joint_states", i + 1,
                               procs=[ctrl])
        bad_refs = [((math.nan, 0.0), ("joint1", "joint2"), 0.0), ((2.0, 2.0), ("joint1", "joint9"), 0.0),
                    ((2.0,), ("joint1", "joint2"), 0.0), ((2.0, 2.0), ("joint1", "joint2"), -1000.0)]
        for i, (w, names, offset) in enumerate(bad_refs):
            send_until_counted(robot, lambda: robot.publish_reference(w, names, offset), "rejected.joint_reference",
                               i + 1, procs=[ctrl])
        _, _, v = wait_diag(robot, lambda lv, m, v: v["rejected.joint_states"] == str(len(bad_states))
                            and v["rejected.joint_reference"] == str(len(bad_refs)), 10,
                            "rejection counts", procs=[ctrl], since=t0)
        with robot.probe.lock:  # the statuses came every diagnostics_period (0.25 s), not every 1 s
            times = [t for t, _ in robot.diags if t >= t0]
        periods = sorted(b - a for a, b in zip(times, times[1:]))
        assert len(periods) >= 3 and 0.15 <= periods[len(periods) // 2] <= 0.4, periods
        t_counted = time.monotonic()
        wait_for(lambda: len(robot.cmds(t_counted)) >= 3, 5, "commands after the last rejection", procs=[ctrl])
        cmds = robot.cmds()
        assert len(robot.cmds(t0)) > 20
        for c in cmds:
            assert_close(c, good)
        # throttled to one line per second per topic: a burst of bad states, each counted
        burst = burst_until_counted(robot, lambda: robot.bad_state_pub.publish(bad_states[0]),
                                    "rejected.joint_states", 30, procs=[ctrl])
        out = ctrl.output()
        assert_throttled(out, "rejected joint_states", len(bad_states) + burst)
        assert "rejected joint_states" in out and "rejected joint_reference" in out
        # a valid but later reference is taken at once
        robot.publish_reference((0.35, -0.45))
        new = expected_tau(w=(0.35, -0.45))
        wait_for(lambda: robot.cmds() and abs(robot.cmds()[-1][0] - new[0]) < 1e-9, 5, "new reference", procs=[ctrl])
        assert_close(robot.cmds()[-1], new)
    finally:
        close_all(robot, ctrl)


def test_a_non_finite_torque_is_never_commanded(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    ctrl = start_controller(node_env, tmp_path)
    try:
        running(robot, ctrl)
        # finite but absurd velocities: C(q, qdot) qdot overflows to inf
        robot.feeding = False
        huge = (1e200, -1e200)
        assert not all(math.isfinite(v) for v in expected_tau(qd=huge))
        t0 = time.monotonic()
        node = robot.probe.node
        timer = node.create_timer(0.01, lambda: robot.bad_state_pub.publish(joint_state(Q, huge)))
        g = gravity(Q[0], Q[1], MODEL)
        wait_for(lambda: any(abs(c[0] - g[0]) < 1e-9 for c in robot.cmds(t0)), 10, "safe command", procs=[ctrl])
        node.destroy_timer(timer)
        assert all_finite_commands(robot.cmds())
        assert "non-finite torque computed" in ctrl.output()
        robot.feeding = True
        t1 = time.monotonic()
        good = expected_tau()
        wait_for(lambda: any(abs(c[0] - good[0]) < 1e-9 for c in robot.cmds(t1)), 10, "law again", procs=[ctrl])
    finally:
        close_all(robot, ctrl)


def test_lost_joint_states_give_a_safe_hold_with_error_and_recovery(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    ctrl = start_controller(node_env, tmp_path, state_timeout=0.2)
    good, hold = expected_tau(), gravity(Q[0], Q[1], MODEL)
    try:
        running(robot, ctrl)
        wait_diag(robot, lambda lv, m, v: lv == OK, 10, "OK while fed", procs=[ctrl])
        robot.feeding = False
        t0 = time.monotonic()
        wait_for(lambda: robot.cmds(t0) and abs(robot.cmds()[-1][0] - hold[0]) < 1e-9, 10, "safe hold", procs=[ctrl])
        assert_close(robot.cmds()[-1], hold)
        _, msg, v = wait_diag(robot, lambda lv, m, v: lv == ERROR, 5, "ERROR", procs=[ctrl], since=t0)
        assert "stale" in msg and float(v["state_age_s"]) > 0.2
        # bad messages are no feedback: still holding
        send_until_counted(robot, lambda: robot.bad_state_pub.publish(joint_state(Q, (math.nan, 0.0))),
                           "rejected.joint_states", 1, procs=[ctrl])
        t_bad = time.monotonic()
        wait_for(lambda: len(robot.cmds(t_bad)) >= 3, 5, "commands after the bad state", procs=[ctrl])
        assert all(abs(c[0] - hold[0]) < 1e-9 for c in robot.cmds(t_bad))
        # fresh state: the law is back by itself
        robot.feeding = True
        t1 = time.monotonic()
        wait_for(lambda: robot.cmds(t1) and abs(robot.cmds()[-1][0] - good[0]) < 1e-9, 10, "law resumed", procs=[ctrl])
        wait_diag(robot, lambda lv, m, v: lv == OK, 5, "OK again", procs=[ctrl], since=t1 + 0.1)
        hold_cmds = [c for c in robot.cmds(t0) if abs(c[0] - hold[0]) < 1e-9]
        assert len(hold_cmds) > 10  # held every step, not once
        assert all_finite_commands(robot.cmds())
        out = ctrl.output()
        assert "holding gravity compensation" in out and "control resumed" in out
    finally:
        close_all(robot, ctrl)


def test_the_simulator_brakes_without_commands(node_env, domain_id, tmp_path):
    probe = Probe(domain_id)
    sim = None
    try:
        rows = probe.collect(JointState, "joint_states", 100, joint_state_row)
        brake = probe.collect(Bool, "brake", QOS_LATCHED, lambda m: m.data)
        pub = probe.node.create_publisher(Float64MultiArray, "effort_controller/commands", QOS_COMMAND)
        sim = NodeProcess.module("sim", SIM, node_env, tmp_path)
        wait_for(lambda: brake and brake[-1] is True and rows, 30, "braked simulator at start", procs=[sim])
        drive = {"on": True}

        def command() -> None:  # gravity compensation plus a push: the joints accelerate
            if drive["on"] and rows:
                _, q1, q2, _, _, _ = rows[-1]
                g1, g2 = gravity(q1, q2, MODEL)
                pub.publish(Float64MultiArray(data=[g1 + 20.0, g2 + 5.0]))

        probe.node.create_timer(0.01, command)
        wait_for(lambda: brake[-1] is False and abs(rows[-1][3]) > 0.05, 10, "released and moving", procs=[sim])
        pub.publish(Float64MultiArray(data=[math.nan, 0.0]))  # ignored, never applied
        drive["on"] = False
        t_stop = rows[-1][0]
        wait_for(lambda: brake[-1] is True, 5, "brake after command_timeout", procs=[sim])
        wait_for(lambda: rows[-1][0] > t_stop + 0.5, 10, "0.5 s of braked simulation", procs=[sim])
        with probe.lock:
            data = list(rows)
        late = [r for r in data if r[0] > t_stop + 0.4]
        assert late and all(r[3] == 0.0 and r[4] == 0.0 and r[5] == (0.0, 0.0) for r in late)
        assert late[0][1:3] == late[-1][1:3]  # locked
        out = sim.output()
        assert "brake engaged" in out and "ignored command" in out
    finally:
        if sim is not None:
            sim.stop()
            sim.close()
        probe.close()


def test_effort_limits_warn_at_start_and_saturation_is_counted(node_env, domain_id, tmp_path):
    limits = (7000.0, 5600.0)  # N m; the law's demand at W is (6717, 5394), at w_far (7114, 5727)
    w_far = (2.0, 1.0)
    robot = Robot(domain_id, w=w_far)
    ctrl = start_controller(node_env, tmp_path, f"effort_limits:=[{limits[0]}, {limits[1]}]")
    try:
        running(robot, ctrl)
        free = expected_tau(w=w_far)
        assert abs(free[0]) > limits[0] or abs(free[1]) > limits[1]
        sat = expected_tau(w=w_far, effort_limits=limits)
        assert_close(robot.cmds()[-1], sat)
        assert all(abs(c[0]) <= limits[0] and abs(c[1]) <= limits[1] for c in robot.cmds())
        _, msg, v = wait_diag(robot, lambda lv, m, v: lv == WARN and "saturated" in m, 5, "WARN saturated",
                              procs=[ctrl])
        assert int(v["saturation_count"]) > 0 and int(v["saturation_steps_last_period"]) > 0
        first = ctrl.output().splitlines()
        warn = [ln for ln in first if "effort limits" in ln]
        assert warn and "WARN" in warn[0] and "guarantee holds only while" in warn[0]
        # the demand back inside the limits: no new saturation, OK again
        robot.publish_reference(W)
        t1 = time.monotonic()
        wait_for(lambda: robot.cmds(t1) and abs(robot.cmds()[-1][0] - expected_tau()[0]) < 1e-9, 5, "unsaturated",
                 procs=[ctrl])
        wait_diag(robot, lambda lv, m, v: lv == OK and v["saturation_steps_last_period"] == "0", 5, "OK",
                  procs=[ctrl], since=time.monotonic() + 0.05)
    finally:
        close_all(robot, ctrl)


def test_sigkill_of_the_controller_brakes_the_simulator_and_a_restart_completes_the_scenario(
        node_env, domain_id, tmp_path):
    probe = Probe(domain_id)
    procs: Dict[str, NodeProcess] = {}
    restarted = None
    try:
        rows = probe.collect(JointState, "joint_states", 100, joint_state_row)
        brake = probe.collect(Bool, "brake", QOS_LATCHED, lambda m: (time.monotonic(), m.data))
        summary = tmp_path / "summary.json"
        procs = start_system(node_env, tmp_path, summary=summary,
                             before_manager=lambda ps: probe.wait_matched("joint_states", procs=ps))
        plist = list(procs.values())
        wait_for(lambda: rows and rows[-1][0] - rows[0][0] > 2.0 and abs(rows[-1][3]) > 0.3, 40,
                 "joint 1 moving, 2 s into the run", procs=plist)
        with probe.lock:
            stamp_kill = rows[-1][0]
        procs["controller"].proc.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        procs["controller"].wait(timeout=5)
        others = [procs["sim"], procs["manager"]]
        wait_for(lambda: brake[-1][1] is True and brake[-1][0] > t_kill, 5, "brake after the kill", procs=others)
        wait_for(lambda: rows[-1][3] == 0.0 and rows[-1][4] == 0.0, 5, "joints stopped by the brake", procs=others)
        t_braked = rows[-1][0]
        restarted = NodeProcess.module("controller_restarted", CONTROLLER, node_env, tmp_path)
        wait_for(lambda: brake[-1][1] is False, 30, "brake released by the new controller",
                 procs=others + [restarted])
        with probe.lock:
            stamp_release = rows[-1][0]
        rc = procs["manager"].wait(timeout=90)
        assert rc == 0, procs["manager"].output()[-3000:]
        s = read_summary(summary)
        assert s["state"] == "done" and set(s["reached"]) == {"B", "C"}, s
        with probe.lock:
            data = list(rows)
        worst, reached, per_row = funnel_ratios(data)
        assert reached == ["B", "C"]
        assert any(r[0] > t_braked and abs(r[3]) > 0.1 for r in data), "no motion after the restart"
        # The bound holds before the kill, in the window (the simulated world waits one period for
        # the next command, then the watchdog brakes) and under the new controller.
        stamps = [r[0] for r in data[:len(per_row)]]
        before = [max(r) for t, r in zip(stamps, per_row) if t <= stamp_kill]
        after = [max(r) for t, r in zip(stamps, per_row) if t >= stamp_release + 0.2]
        window = [max(r) for t, r in zip(stamps, per_row) if stamp_kill < t < stamp_release + 0.2]
        print(f"max |qdot|/l: before kill {max(before):.3f}, kill-to-restart window {max(window):.2f}, "
              f"after restart {max(after):.3f}")
        assert len(after) > 1000
        viol = [round(t - stamps[0], 3) for t, r in zip(stamps, per_row) if max(r) >= 1.0]
        assert max(before) < 1.0 and max(window) < 1.0 and max(after) < 1.0, (viol[:10], len(viol))
        assert "brake engaged" in procs["sim"].output()
    finally:
        for p in list(procs.values()) + ([restarted] if restarted else []):
            p.stop(signal.SIGINT)
            p.close()
        probe.close()


# -- diagnostics -----------------------------------------------------------------------------------------
def test_diagnostics_rate_content_and_levels(node_env, domain_id, tmp_path):
    robot = Robot(domain_id, feed=False)
    ctrl = start_controller(node_env, tmp_path)
    try:
        # no joint states yet: WARN, waiting
        _, msg, _ = wait_diag(robot, lambda lv, m, v: True, 30, "first status", procs=[ctrl])
        assert "waiting for joint_states" in msg
        lv0 = robot.diag()[0][0]
        assert lv0 == WARN
        robot.feeding = True
        t0 = time.monotonic()
        wait_for(lambda: len(robot.diag(t0)) >= 4, 10, "4 statuses", procs=[ctrl])
        with robot.probe.lock:
            times = [t for t, _ in robot.diags if t >= t0]
        periods = [b - a for a, b in zip(times, times[1:])]
        assert sorted(periods)[len(periods) // 2] <= 1.05, periods  # >= 1 Hz
        level, msg, v = robot.diag(t0)[-1]
        assert level == OK and msg == "ok"
        for key in ("mode.joint1", "mode.joint2", "state_age_s", "velocity_bounds.age_s",
                    "velocity_bounds_override.age_s", "rejected.joint_states", "rejected.joint_reference",
                    "rejected.velocity_bounds", "rejected.velocity_bounds_override", "loop_period_median_ms",
                    "loop_period_max_ms", "saturation_count", "eta_clamp_count"):
            assert key in v, key
        assert v["mode.joint1"] == "tracking"
        assert 2.0 < float(v["loop_period_median_ms"]) < 8.0  # 250 Hz
        assert float(v["loop_period_max_ms"]) >= float(v["loop_period_median_ms"])
        assert 150 < int(v["loop_steps_last_s"]) < 300
        assert float(v["state_age_s"]) < 0.5
        # both bound topics said "no bound" (the robot's latched clears): none is waited for
        assert math.isfinite(float(v["velocity_bounds.age_s"])) and v["velocity_bounds.waiting"] == "false"
        assert v["velocity_bounds_override.waiting"] == "false"
    finally:
        close_all(robot, ctrl)


def test_state_triggered_controller_steps_once_per_joint_state(node_env, domain_id, tmp_path):
    """trigger: state (the paper configuration): one command per accepted joint state, built
    from that state, and the timer still detects a lost state stream."""
    robot = Robot(domain_id, rate_hz=100.0)
    ctrl = NodeProcess.module("controller", CONTROLLER, node_env, tmp_path,
                              ["-p", "trigger:=state", "-p", "rate_hz:=1000.0", "-p", "state_timeout:=0.5"])
    try:
        running(robot, ctrl)
        t0 = time.monotonic()
        wait_for(lambda: len(robot.cmds(t0)) >= 100, 10, "100 commands", procs=[ctrl])
        n = len(robot.cmds(t0))
        elapsed = time.monotonic() - t0
        # the probe publishes at 100 Hz: commands come at that rate, not at rate_hz = 1000
        assert 50.0 < n / elapsed < 150.0, n / elapsed
        assert_close(robot.cmds()[-1], expected_tau())
        robot.feeding = False
        g = gravity(Q[0], Q[1], MODEL)
        wait_for(lambda: any(abs(c[0] - g[0]) < 1e-9 for c in robot.cmds()), 10, "safe hold", procs=[ctrl])
        wait_diag(robot, lambda lv, m, v: lv == ERROR, 5, "ERROR", procs=[ctrl])
    finally:
        close_all(robot, ctrl)


def test_each_command_carries_the_tag_of_the_state_it_was_built_from(node_env, domain_id, tmp_path):
    """layout.data_offset of every command = low 32 bits of the used state's stamp in us (the
    simulator pairs commands with states by it); a safe command carries 0."""
    robot = Robot(domain_id, feed=False)
    tags = robot.probe.collect(Float64MultiArray, "effort_controller/commands", 100,
                               lambda m: (m.layout.data_offset, tuple(m.data)))
    ctrl = NodeProcess.module("controller", CONTROLLER, node_env, tmp_path,
                              ["-p", "trigger:=state", "-p", "state_timeout:=0.2"])
    try:
        sent = {}

        def publish_state() -> None:  # 50 Hz from the probe's executor, each stamp remembered
            msg = joint_state(Q, QD)
            sent[((msg.header.stamp.sec * 1_000_000 + msg.header.stamp.nanosec // 1000) & 0xFFFFFFFF) or 1] = True
            robot.bad_state_pub.publish(msg)

        timer = robot.probe.node.create_timer(0.02, publish_state)
        wait_for(lambda: sum(1 for t, _ in list(tags) if t != 0) >= 20, 20, "20 tagged commands", procs=[ctrl])
        robot.probe.node.destroy_timer(timer)
        with robot.probe.lock:
            got = list(tags)
        law = [t for t, _ in got if t != 0]
        assert law and all(t in sent for t in law), (law[:5], list(sent)[:5])
        # states stop: the safe hold is untagged
        g = gravity(Q[0], Q[1], MODEL)
        wait_for(lambda: any(t == 0 and abs(c[0] - g[0]) < 1e-9 for t, c in list(tags)), 10, "untagged safe command",
                 procs=[ctrl])
    finally:
        close_all(robot, ctrl)


# -- position limits -------------------------------------------------------------------------------
def test_a_reference_beyond_a_position_limit_stops_the_joint_inside_and_is_reported(node_env, domain_id, tmp_path):
    """The paper's robot with a position range given for it: a set-point beyond joint1's upper
    limit (0.8 rad) is clamped to the limit less the margin; the joint stops there, never past
    the limit, and /diagnostics counts the clamp and WARNs naming the joint while it is in force."""
    upper = 0.8
    robot = Robot(domain_id, w=None, feed=False)
    procs: Dict[str, NodeProcess] = {}
    try:
        rows = robot.probe.collect(JointState, "joint_states", 100, joint_state_row)
        procs = start_system(node_env, tmp_path, manager=False, controller_args=[
            "-p", "position_limits.lower:=[-3.0, -3.0]", "-p", f"position_limits.upper:=[{upper}, 3.0]"])
        plist = list(procs.values())
        wait_for(lambda: len(rows) > 10, 30, "joint states from the simulator", procs=plist)
        with robot.probe.lock:
            q2 = rows[-1][2]
        t0 = time.monotonic()
        robot.publish_reference((1.5, q2))
        stop = upper - 0.005
        wait_for(lambda: abs(rows[-1][1] - stop) < 0.002 and abs(rows[-1][3]) < 0.01, 30,
                 "joint1 at rest at its stop point", procs=plist)
        counted = lambda lv, msg, vals: vals.get("position_clamp_count.joint1") == "1"  # noqa: E731
        level, message, _ = wait_diag(robot, counted, 10, "the clamp counted", procs=plist, since=t0)
        assert level == WARN and "joint_reference outside the position range of joint1" in message, message
        with robot.probe.lock:
            data = list(rows)
        assert max(r[1] for r in data) < upper, max(r[1] for r in data)
        assert any(r[3] > 0.3 for r in data), "joint1 never moved fast toward the limit"
    finally:
        close_all(robot, *procs.values())
