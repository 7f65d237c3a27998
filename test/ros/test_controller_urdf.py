"""The controller node on a URDF (issue 10): 7 Panda joints, robot_description from the latched
topic, a joint_states stream with the two finger joints, URDF limits.  Real node processes, one
domain per test; the probe plays the robot with constant states, so every command is known to
the last bit from the core (the same UrdfModel, fingers locked at their measured positions)."""

from __future__ import annotations

import math
import signal

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String

from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.models.presets import PRESET_JOINTS, preset_urdf
from constrained_smc_ros.models.urdf import UrdfModel
from controller_harness import (
    CONTROLLER,
    Robot,
    assert_close,
    assert_no_commands,
    close_all,
    joint_state,
    send_until_counted,
    wait_diag,
)
from rosutil import NodeProcess, wait_for

pytestmark = pytest.mark.ros

JOINTS = PRESET_JOINTS["panda"]
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
Q7 = (0.1, -0.7, 0.05, -2.2, 0.1, 1.6, 0.7)
QD7 = (0.02, -0.01, 0.03, 0.01, -0.02, 0.04, 0.01)
W7 = tuple(v + 0.02 for v in Q7)
FINGER_Q = 0.03
OK, WARN, ERROR = 0, 1, 2


def start(node_env, tmp_path, *params: str) -> NodeProcess:
    args = ["-p", "model:=urdf", "-p", f"joints:=[{', '.join(JOINTS)}]", "-p", "rate_hz:=250.0",
            "-p", "state_timeout:=1.0", "-p", "max_velocity:=[3.0]", "-p", "armature:=[0.1]",
            "-p", "robustness_check:=warn",  # 250 Hz: k_r T above the margin (test_refusal below)
            "-p", "delay_compensation:=false"]  # the core's torque for the sampled state, to the bit
    for p in params:
        args += ["-p", p]
    return NodeProcess.module("controller", CONTROLLER, node_env, tmp_path, args, params_file=None)


class PandaRobot(Robot):
    """The probe as a Panda: 9 joints in joint_states (fingers last), the URDF latched."""

    def __init__(self, domain_id: int, **kw) -> None:
        super().__init__(domain_id, q=Q7 + (FINGER_Q, FINGER_Q), qd=QD7 + (0.0, 0.0), w=W7,
                         names=tuple(JOINTS) + FINGERS, **kw)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.description_pub = self.probe.node.create_publisher(String, "robot_description", latched)
        self.description_pub.publish(String(data=preset_urdf("panda")))


def expected(effort_limits=None, bound: float = None):
    model = UrdfModel(preset_urdf("panda"), JOINTS, armature=0.1,
                      locked_positions={n: FINGER_Q for n in FINGERS})
    ceiling = [min(3.0, v) for v in model.velocity_limits] if bound is None else [bound] * 7
    ctrl = ConstrainedController(SmcParams(**DEFAULT_EPS), model, effort_limits_nm=effort_limits)
    return ctrl.step(list(Q7), list(QD7), list(W7), ceiling, ceiling, [0.0] * 7, [0.0] * 7), model


def test_panda_from_the_robot_description_topic_with_finger_joints(node_env, domain_id, tmp_path):
    robot = PandaRobot(domain_id)
    ctrl = None
    try:
        ctrl = start(node_env, tmp_path)
        wait_for(lambda: len(robot.cmds()) >= 5, 60, "commands from the controller", procs=[ctrl])
        tau, model = expected()
        assert_close(robot.cmds()[-1], tau)  # 7 torques, the core's to the last bit
        out = ctrl.output()
        assert "uncontrolled joints locked in the model at" in out and "panda_finger_joint1" in out
        # the URDF's velocity limits (2.175, 2.61 rad/s) are below max_velocity (3 rad/s): ceilings
        # (a status from after the first control step: one from before it has no bounds yet)
        _, _, values = wait_diag(robot, lambda lv, m, v: "bound.limiting" in v and "peak_torque.panda_joint7" in v,
                                 10, "diagnostics of a controlling node", procs=[ctrl])
        assert values["bound.panda_joint1.upper"] == "2.175" and values["bound.panda_joint7.lower"] == "2.61"
        assert set(values["bound.limiting"].split(",")) == {"urdf_limit"}
        assert values["effort_limit.panda_joint1"] == "87" and values["effort_limit.panda_joint5"] == "12"
        assert float(values["peak_torque.panda_joint4"]) == pytest.approx(abs(tau[3]), rel=1e-6)
        # a state that lacks a controlled joint is rejected and named; one with extra joints is fine
        bad = joint_state(Q7[:2] + Q7[3:], QD7[:2] + QD7[3:], [j for j in JOINTS if j != "panda_joint3"])
        send_until_counted(robot, lambda: robot.bad_state_pub.publish(bad), "rejected.joint_states", 1,
                           procs=[ctrl])
        assert "missing ['panda_joint3']" in ctrl.output()
        nan = joint_state(Q7[:6] + (math.nan,), QD7, JOINTS)
        send_until_counted(robot, lambda: robot.bad_state_pub.publish(nan), "rejected.joint_states", 2,
                           procs=[ctrl])
        assert_close(robot.cmds()[-1], tau)
    finally:
        close_all(robot, ctrl)


def test_effort_limits_urdf_saturate_and_a_bound_on_all_joints_applies(node_env, domain_id, tmp_path):
    robot = PandaRobot(domain_id)
    ctrl = None
    try:
        # far set-points: the wrist's demand exceeds 12 N m
        robot.publish_reference([v + 1.5 for v in Q7], JOINTS)
        ctrl = start(node_env, tmp_path, "effort_limits:=urdf")
        wait_for(lambda: len(robot.cmds()) >= 5, 60, "commands from the controller", procs=[ctrl])
        assert "the velocity guarantee holds only while" in ctrl.output()
        cmd = robot.cmds()[-1]
        limits = (87.0,) * 4 + (12.0,) * 3
        assert len(cmd) == 7 and all(abs(t) <= lim for t, lim in zip(cmd, limits))
        _, _, values = wait_diag(robot, lambda lv, m, v: int(v.get("saturation_count", "0")) > 0, 10,
                                 "saturation counted", procs=[ctrl])
        # one bound for all 7 joints on the override topic
        robot.override_pub.publish(Float64MultiArray(data=[0.3] * 7))
        wait_diag(robot, lambda lv, m, v: v.get("bound.panda_joint6.upper") == "0.3", 10, "override applied",
                  procs=[ctrl])
    finally:
        close_all(robot, ctrl)


def test_a_urdf_that_lacks_a_joint_is_reported_and_nothing_is_commanded(node_env, domain_id, tmp_path):
    robot = Robot(domain_id, q=(0.1, 0.2), qd=(0.0, 0.0), w=(0.1, 0.2), names=("joint1", "joint2"))
    ctrl = None
    try:
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = robot.probe.node.create_publisher(String, "robot_description", latched)
        pub.publish(String(data=preset_urdf("ur5")))  # no joint1, joint2
        ctrl = NodeProcess.module("controller", CONTROLLER, node_env, tmp_path,
                                  ["-p", "model:=urdf", "-p", "rate_hz:=100.0", "-p", "robustness_check:=warn"],
                                  params_file=None)
        level, message, values = wait_diag(robot, lambda lv, m, v: "robot_description rejected" in m, 30,
                                           "robot_description rejected", procs=[ctrl])
        assert level == ERROR and "'joint1' is not a movable joint" in message
        assert values["rejected.robot_description"] == "1"
        assert_no_commands(robot, ctrl)
    finally:
        close_all(robot, ctrl)
    assert ctrl.returncode == 0 or ctrl.returncode == -signal.SIGINT


def test_gains_that_do_not_fit_the_period_are_refused_with_the_reason(node_env, domain_id, tmp_path):
    """At 250 Hz the paper's k_r T (0.18 rad/s) is 2.6 x the margin: the URDF is refused (nothing
    commanded, an ERROR naming the joint, the numbers and the remedies)."""
    robot = PandaRobot(domain_id)
    ctrl = None
    try:
        ctrl = start(node_env, tmp_path, "robustness_check:=refuse")
        level, message, values = wait_diag(robot, lambda lv, m, v: "robot_description rejected" in m, 60,
                                           "robot_description rejected", procs=[ctrl])
        assert level == ERROR and "panda_joint7: k_r T" in message and "raise the rate to >=" in message
        assert_no_commands(robot, ctrl)
    finally:
        close_all(robot, ctrl)
