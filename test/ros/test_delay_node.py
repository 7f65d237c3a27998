"""Issue 11 item 2 through ROS: the controller node's delay compensation, its state age by stamp,
its bounded horizon and its diagnostics.  The probe plays the robot (test_faults.Robot): joint
states of a constant state whose stamps the test sets."""

from __future__ import annotations

import time

import pytest
from std_msgs.msg import Float64MultiArray

from constrained_smc_ros.core.command_validity import command_hold_s
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.ros.qos import VALID_FOR_PREFIX
from controller_harness import (
    MODEL,
    WARN,
    Robot,
    assert_close,
    close_all,
    expected_tau,
    running,
    start_controller,
    wait_diag,
)
from rosutil import wait_for

pytestmark = pytest.mark.ros


def _compensating(node_env, tmp_path, *params: str, name: str = "controller"):
    return start_controller(node_env, tmp_path, "delay_compensation:=true", "trigger:=state", *params, name=name)


def test_stamp_age_and_horizon_are_measured_and_the_law_runs_on_the_predicted_state(node_env, domain_id, tmp_path):
    robot = ctrl = None
    try:
        robot = Robot(domain_id)
        robot.offset_s = -0.004  # every state was sampled 4 ms before it is published
        labels = robot.probe.collect(Float64MultiArray, "effort_controller/commands", 100,
                                     lambda m: [d.label for d in m.layout.dim])
        ctrl = _compensating(node_env, tmp_path, "actuation_delay:=0.002", "command_validity_margin:=0.001")
        running(robot, ctrl)
        t0 = time.monotonic()
        _, _, v = wait_diag(robot, lambda lv, m, v: v.get("delay_compensation") == "true"
                            and float(v.get("state_stamp_age_median_ms", "nan")) > 0, 10, "age in diagnostics",
                            procs=[ctrl], since=t0)
        age = float(v["state_stamp_age_median_ms"])
        horizon = float(v["prediction_horizon_ms"])
        assert 4.0 <= age < 20.0, v
        assert horizon == pytest.approx(age + 2.0, abs=3.0) and horizon >= 6.0, v
        assert v["actuation_delay_ms"] == "2.0000" and v["stale_stamp_count"] == "0"
        # the law ran on a predicted state, not on the sampled one: the sampled state's torque
        # (what the controller commands without compensation, to the last bit) is not commanded
        raw = expected_tau()
        cmds = robot.cmds(since=t0)
        assert cmds and all(max(abs(a - b) for a, b in zip(c, raw)) > 1e-9 for c in cmds[-20:])
        # every command carries its validity: its state's age + actuation_delay + how long it may act
        # before a bound could be reached, here the cap, one period (4 ms at 250 Hz) +
        # command_validity_margin, as the state is far from its bounds (pi rad/s); us past the sample time
        with robot.probe.lock:
            valid = [int(dims[0][len(VALID_FOR_PREFIX):]) * 1e-6 for dims in labels[-20:]]
        assert valid and all(0.004 + 0.002 + 0.004 + 0.001 <= x < 0.05 for x in valid), valid
    finally:
        close_all(robot, ctrl)


def test_a_command_near_its_bound_is_valid_only_as_long_as_no_joint_can_reach_it(node_env, domain_id, tmp_path):
    """Joint 1 at 0.2 rad/s under a 0.3 rad/s override, its set-point 1 rad ahead: the tracking
    law accelerates it at about 40 rad/s^2, so its command may act about 2.5 ms before joint 1
    could reach 0.3 rad/s (command_validity.py), less than the 5 ms cap; the label says that."""
    robot = ctrl = None
    try:
        q, qd, w = (0.3, -0.5), (0.2, 0.0), (1.3, -0.5)
        robot = Robot(domain_id, q=q, qd=qd, w=w)
        labels = robot.probe.collect(Float64MultiArray, "effort_controller/commands", 100,
                                     lambda m: (time.monotonic(), m.layout.dim[0].label))
        # the lock-step file (no prediction: the law runs on the sampled state), a step per state
        ctrl = start_controller(node_env, tmp_path, "trigger:=state")
        running(robot, ctrl)
        robot.override_pub.publish(Float64MultiArray(data=[0.3, 0.3]))
        wait_for(lambda: any(s[4] == 0.3 for s in robot.ctrl_states()), 10, "override 0.3 in effect", procs=[ctrl])
        t0 = time.monotonic()
        law = ConstrainedController(SmcParams(**DEFAULT_EPS), TwoLinkModel(MODEL), PAPER_MARGIN_RAD_S)
        law.step(q, qd, w, [0.3, 0.3], [0.3, 0.3], [0.0, 0.0], [0.0, 0.0])
        hold = command_hold_s(qd, law.last_nu, [0.3] * 2, [0.3] * 2, [0.0] * 2, [0.0] * 2, [1.0] * 2, 0.0, 0.005)
        assert 0.0015 < hold < 0.003
        wait_for(lambda: len([1 for t, _ in labels if t > t0]) >= 50, 10, "commands under the override", procs=[ctrl])
        with robot.probe.lock:
            valid = [int(lb[len(VALID_FOR_PREFIX):]) * 1e-6 for t, lb in labels if t > t0]
        # the state's age (its transport, up to a few ms on a loaded machine) + that hold
        assert all(hold <= x < hold + 0.02 for x in valid), (hold, valid)
        assert min(valid) < 0.005, valid  # below the cap: the hold, not one period + margin
    finally:
        close_all(robot, ctrl)


@pytest.mark.parametrize("offset_s", [-1.0, 1.0], ids=["stamps 1 s old", "stamps 1 s ahead"])
def test_an_unusable_stamp_age_predicts_over_the_actuation_delay_only(node_env, domain_id, tmp_path, offset_s):
    """A stamp 1 s old (a lock-step simulator's simulated time, unsynchronised clocks) is beyond
    max_prediction_horizon: counted, warned about, and with actuation_delay 0 nothing is
    predicted, so the command is the sampled state's own, to the last bit; it is sent expired
    (valid_for_us=0: the drive brakes rather than act on a state that old).  A stamp ahead of
    the clock counts as age 0, the same torques, and its commands are valid."""
    robot = ctrl = None
    try:
        robot = Robot(domain_id)
        robot.offset_s = offset_s
        labels = robot.probe.collect(Float64MultiArray, "effort_controller/commands", 100,
                                     lambda m: m.layout.dim[0].label)
        ctrl = _compensating(node_env, tmp_path, "actuation_delay:=0.0")
        running(robot, ctrl)
        raw = expected_tau()
        t0 = time.monotonic()
        _, msg, v = wait_diag(robot, lambda lv, m, v: v.get("delay_compensation") == "true"
                              and v.get("prediction_horizon_ms") is not None, 10, "compensation diagnostics",
                              procs=[ctrl], since=t0)
        assert float(v["prediction_horizon_ms"]) == 0.0, v
        for c in robot.cmds(since=t0)[-20:]:
            assert_close(c, raw, tol=0.0)
        if offset_s < 0:
            _, msg, v = wait_diag(robot, lambda lv, m, v: lv == WARN and "older than max_prediction_horizon" in m,
                                  10, "a WARN about old stamps", procs=[ctrl])
            assert int(v["stale_stamp_count"]) > 0
            assert "delay_compensation false" in ctrl.output()
        else:
            assert int(v["stale_stamp_count"]) == 0
        with robot.probe.lock:
            valid = [int(lb[len(VALID_FOR_PREFIX):]) for lb in labels[-20:]]
        assert valid and (all(x == 0 for x in valid) if offset_s < 0 else all(x > 0 for x in valid)), valid
    finally:
        close_all(robot, ctrl)


def test_bad_delay_parameters_are_refused_by_name(node_env, tmp_path):
    for params, name in ((("actuation_delay:=-0.001",), "actuation_delay"),
                         (("max_prediction_horizon:=0.0",), "max_prediction_horizon"),
                         (("actuation_delay:=0.05", "max_prediction_horizon:=0.02"), "actuation_delay"),
                         (("actuation_delay:=0.001", "actuation_delay_min:=0.002"), "actuation_delay_min")):
        proc = _compensating(node_env, tmp_path, *params, name=f"bad_{name}")
        try:
            assert proc.wait(timeout=30) != 0
            assert f"'{name}'" in proc.output(), proc.output()[-2000:]
        finally:
            proc.close()
