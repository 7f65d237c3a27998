"""The mujoco_sim node in a real process (one ROS domain per test): a Panda from the latched
robot_description topic, joint states of all 9 joints, motion under a constant command, the
brake after command_timeout, wrong-length commands ignored, the payload; bad parameters."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pinocchio as pin
import pytest
import yaml
from geometry_msgs.msg import Wrench
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, String

from arm_models import PANDA, PANDA_ARM, PANDA_Q0, pin_model, pin_q, pin_v_index  # noqa: E402
from constrained_smc_ros.ros.node_common import QOS_COMMAND, QOS_LATCHED
from rosutil import NodeProcess, Probe, wait_for

pytestmark = pytest.mark.ros

SIM = "sim_node.ros.mujoco_sim_node"
PANDA_JOINTS = PANDA_ARM + ["panda_finger_joint1", "panda_finger_joint2"]
LIST = lambda values: "[" + ", ".join(str(v) for v in values) + "]"  # noqa: E731


def row(msg: JointState):
    stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    return (time.monotonic(), stamp, list(msg.name), list(msg.position), list(msg.velocity), list(msg.effort))


def test_panda_from_the_topic_moves_brakes_and_ignores_wrong_commands(node_env, domain_id, tmp_path):
    probe = Probe(domain_id)
    sim = None
    try:
        node = probe.node
        rows = probe.collect(JointState, "joint_states", 100, row)
        brake = probe.collect(Bool, "brake", QOS_LATCHED, lambda m: (time.monotonic(), m.data))
        node.create_publisher(String, "robot_description", QOS_LATCHED).publish(String(data=PANDA))
        cmd_pub = node.create_publisher(Float64MultiArray, "effort_controller/commands", QOS_COMMAND)
        payload_pub = node.create_publisher(Wrench, "payload", QOS_LATCHED)
        sim = NodeProcess.module("mujoco_sim", SIM, node_env, tmp_path, [
            "-p", f"command_joints:={LIST(PANDA_ARM)}", "-p", f"initial_positions:={LIST(PANDA_Q0)}",
            "-p", "command_timeout:=0.3", "-p", "max_command_hold:=0.05", "-p", "payload_link:=panda_link8",
            "-p", "mismatch.damping:=0.1"], params_file=None)
        probe.wait_matched("joint_states", procs=[sim])
        wait_for(lambda: rows and brake and brake[-1][1] is True, 30, "braked joint states", procs=[sim])
        wait_for(lambda: cmd_pub.get_subscription_count() > 0, 30, "the simulator subscribed to commands", procs=[sim])
        _, _, names, q, qd, effort = rows[-1]
        assert names == PANDA_JOINTS
        assert q[:7] == pytest.approx(PANDA_Q0) and q[7:] == pytest.approx([0.02, 0.02])
        assert qd == [0.0] * 9 and effort == [0.0] * 9
        assert "simulating URDF 'panda'" in sim.output()

        # wrong lengths are ignored: the brake stays engaged
        for data in ([1.0] * 6, [1.0] * 9):
            cmd_pub.publish(Float64MultiArray(data=data))
        wait_for(lambda: "ignored command" in sim.output(), 10, "the WARN for the ignored commands", procs=[sim])
        assert brake[-1][1] is True and "need 7 finite torques" in sim.output()

        # gravity compensation plus 2 N m on joint 1, at 100 Hz from the probe
        model, data = pin_model(PANDA)
        iv = pin_v_index(model, PANDA_ARM)
        drive = {"on": True}

        def command() -> None:
            if drive["on"] and rows:
                _, _, names, q, _, _ = rows[-1]
                tau = pin.computeGeneralizedGravity(model, data, pin_q(model, names, q))[iv]
                tau[0] += 2.0
                cmd_pub.publish(Float64MultiArray(data=tau.tolist()))

        node.create_timer(0.01, command)
        wait_for(lambda: brake[-1][1] is False, 10, "brake released", procs=[sim])
        wait_for(lambda: rows[-1][4][0] > 0.1, 10, "joint 1 turning the positive way", procs=[sim])
        _, _, _, q, qd, effort = rows[-1]
        assert q[0] > PANDA_Q0[0]
        assert effort[7:] != [0.0, 0.0] or qd[7:] == [0.0, 0.0]  # fingers: PD force (or exactly at rest)
        assert abs(q[7] - 0.02) < 1e-3 and abs(q[8] - 0.02) < 1e-3

        # a payload arrives (world frame, at panda_link8)
        payload_pub.publish(Wrench())  # zero wrench: no effect on the motion, logged
        wait_for(lambda: "payload F = [0, 0, 0] N" in sim.output(), 10, "the payload log line", procs=[sim])

        # commands stop: brake after command_timeout, the joints stop and stay locked
        drive["on"] = False
        t_stop = time.monotonic()
        wait_for(lambda: brake[-1][1] is True and brake[-1][0] > t_stop, 5, "brake after command_timeout",
                 procs=[sim])
        assert brake[-1][0] - t_stop > 0.25  # not before the timeout (0.3 s)
        wait_for(lambda: rows[-1][0] > brake[-1][0] + 0.3, 10, "0.3 s of braked joint states", procs=[sim])
        with probe.lock:
            late = [r for r in rows if r[0] > brake[-1][0] + 0.2]
        assert late and all(r[4] == [0.0] * 9 and r[5] == [0.0] * 9 for r in late)
        assert late[0][3] == late[-1][3]  # locked
        assert "brake engaged" in sim.output()
        sim.stop(signal.SIGINT)
        assert sim.returncode == 0 and "Traceback" not in sim.output()
    finally:
        if sim is not None:
            sim.close()
        probe.close()


def _params_file(tmp_path: Path, **params) -> Path:
    path = tmp_path / "mujoco_sim.yaml"
    path.write_text(yaml.safe_dump({"/**/mujoco_sim": {"ros__parameters": params}}))
    return path


@pytest.mark.parametrize("params, name", [
    ({"robot_description": PANDA, "command_joints": PANDA_ARM[:6] + ["panda_joint77"]}, "command_joints"),
    ({"command_joints": PANDA_ARM, "timestep": 0.002}, "timestep"),
    ({"command_joints": PANDA_ARM, "mismatch.damping": [0.1, -0.1, 0.1, 0.1, 0.1, 0.1, 0.1]}, "mismatch.damping"),
    ({"command_joints": PANDA_ARM, "armature": [0.1, 0.2]}, "armature"),
    ({"command_joints": PANDA_ARM, "initial_positions": [0.0] * 6}, "initial_positions"),
    ({"robot_description": PANDA}, "command_joints"),
    ({"command_joints": PANDA_ARM, "sync": "realtime", "command_validity": 0.0005}, "command_validity"),
    ({"command_joints": PANDA_ARM, "actuation_delay_s": -0.002}, "actuation_delay_s"),
], ids=["unknown-joint", "timestep", "negative-damping", "armature-length", "initial-length", "no-command-joints",
        "validity-below-a-period", "negative-delay"])
def test_bad_parameters_stop_the_node_with_one_error_line(node_env, tmp_path, params, name):
    sim = NodeProcess.module("mujoco_sim", SIM, node_env, tmp_path, params_file=_params_file(tmp_path, **params))
    try:
        rc = sim.wait(timeout=30)
        out = sim.output()
        assert rc == 2, out
        errors = [ln for ln in out.splitlines() if ln.startswith("error:")]
        assert len(errors) == 1 and f"parameter '{name}'" in errors[0], out
        assert "Traceback" not in out
    finally:
        sim.close()


def test_a_bad_urdf_on_the_topic_stops_the_node_and_a_payload_without_link_is_ignored(node_env, domain_id, tmp_path):
    """The model is read from the topic after start-up: an error then still exits 2 with one
    error line.  A payload before the model, with no payload_link, is ignored with a WARN."""
    probe = Probe(domain_id)
    sim = None
    try:
        desc = probe.node.create_publisher(String, "robot_description", QOS_LATCHED)
        payload = probe.node.create_publisher(Wrench, "payload", QOS_LATCHED)
        payload.publish(Wrench())
        sim = NodeProcess.module("mujoco_sim", SIM, node_env, tmp_path,
                                 ["-p", f"command_joints:={LIST(['panda_joint1', 'no_such_joint'])}"], params_file=None)
        wait_for(lambda: "waiting for the URDF" in sim.output(), 30, "waiting for robot_description", procs=[sim])
        wait_for(lambda: "ignored payload" in sim.output(), 30, "the WARN for the payload", procs=[sim])
        wait_for(lambda: desc.get_subscription_count() > 0, 30, "the simulator subscribed to robot_description",
                 procs=[sim])
        desc.publish(String(data=PANDA))
        rc = sim.wait(timeout=30)
        out = sim.output()
        assert rc == 2, out
        errors = [ln for ln in out.splitlines() if ln.startswith("error:")]
        assert len(errors) == 1 and "parameter 'command_joints'" in errors[0] and "no_such_joint" in errors[0], out
    finally:
        if sim is not None:
            sim.close()
        probe.close()
