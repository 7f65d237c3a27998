"""The waypoint manager with a joint-space waypoint file (issue 10 item 5), as a real process
driven by a fake robot in the test: the Panda preset, a joint_states stream that also carries the
finger joints, a message without a controlled joint, the funnel bounds, the payload at B and the
summary.  The Cartesian default (Table I) is covered by test_system.py and test_faults.py."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import List, Optional

import pytest
from geometry_msgs.msg import Wrench
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from constrained_smc_ros.core.bound_sender import GUARD_RAD_S
from constrained_smc_ros.core.paper import DEG
from constrained_smc_ros.formats.waypoint_file import load_joint_waypoints
from constrained_smc_ros.ros.qos import QOS_LATCHED
from rosutil import REPO, NodeProcess, Probe, wait_for

pytestmark = pytest.mark.ros

MANAGER = "constrained_smc_ros.ros.manager_node"
PANDA = REPO / "config" / "panda_waypoints.yaml"
TASK = load_joint_waypoints(PANDA)
JOINTS = list(TASK.joints)
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
#: per joint, so that a wrong selection by name shows in the summary's peak torque
EFFORT = [10.0 + j for j in range(7)]
QD = [0.01 * (j + 1) for j in range(7)]
LIMITS = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 0.1]  # joint 7 lowered: the ratio must use it


class FakeRobot:
    """The probe as the Panda: joint states at 50 Hz from a timer (fingers first, then the arm
    joints in reverse order, so that only a selection by name gives the right values)."""

    def __init__(self, domain_id: int) -> None:
        self.probe = Probe(domain_id, "fake_panda")
        node = self.probe.node
        self.pub = node.create_publisher(JointState, "joint_states", 10)
        self.refs = self.probe.collect(JointState, "joint_reference", QOS_LATCHED,
                                       lambda m: (list(m.name), list(m.position)))
        self.bounds = self.probe.collect(Float64MultiArray, "velocity_bounds", 10,
                                         lambda m: (list(m.data), m.layout.data_offset))
        self.state_tags: List[int] = []  # of every state published
        self.payloads = self.probe.collect(Wrench, "payload", QOS_LATCHED,
                                           lambda m: (m.force.x, m.force.y, m.force.z))
        self.status = self.probe.collect(String, "manager_status", QOS_LATCHED, lambda m: json.loads(m.data))
        self.names: List[str] = []
        self.q: List[float] = []
        self.feeding = False
        node.create_timer(0.02, self._feed)

    def set_state(self, q, names: Optional[List[str]] = None) -> None:
        """Publish the arm at ``q`` (``JOINTS`` order) from now on, with the fingers."""
        with self.probe.lock:
            self.q = list(q)
            self.names = list(names) if names is not None else FINGERS + JOINTS[::-1]
            self.feeding = True

    def _feed(self) -> None:
        with self.probe.lock:
            if not self.feeding:
                return
            names, q = list(self.names), list(self.q)
        by_name = {j: (q[k], QD[k], EFFORT[k]) for k, j in enumerate(JOINTS)}
        by_name.update({f: (0.02, 0.0, 99.0) for f in FINGERS})
        msg = JointState()
        ns = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.name = names
        msg.position = [by_name[n][0] for n in names]
        msg.velocity = [by_name[n][1] for n in names]
        msg.effort = [by_name[n][2] for n in names]
        with self.probe.lock:
            self.state_tags.append(((ns // 1000) & 0xFFFFFFFF) or 1)
        self.pub.publish(msg)

    def last(self, items: list):
        with self.probe.lock:
            return items[-1] if items else None


def eq61(w, q, a=TASK.funnel_a, b=TASK.funnel_b) -> List[float]:
    return [(a * (wj - qj) ** 2 + b) * DEG for wj, qj in zip(w, q)]


def test_manager_runs_a_joint_space_file(node_env, domain_id, tmp_path: Path) -> None:
    robot = FakeRobot(domain_id)
    summary = tmp_path / "summary.json"
    mgr = None
    try:
        mgr = NodeProcess.module("manager", MANAGER, node_env, tmp_path, params_file=None, ros_args=[
            "-p", f"waypoints_file:={PANDA}", "-p", f"summary_path:={summary}",
            "-p", "velocity_limits:=[" + ", ".join(f"{v:.3f}" for v in LIMITS) + "]",
            "-p", "start_timeout:=1.0"])
        procs = [mgr]
        b, c = TASK.goals[0].q, TASK.goals[1].q
        # start gate: the probe subscribes both outputs but sends no joint state yet, so the
        # manager publishes the first set-point on its start_timeout (1 s here, 10 s by default)
        wait_for(lambda: robot.last(robot.refs) is not None, 20, "the first joint_reference", procs=procs)
        assert robot.last(robot.refs) == (JOINTS, list(b))
        wait_for(lambda: robot.last(robot.status) is not None, 20, "the latched status", procs=procs)
        assert robot.last(robot.status)["state"] == "waiting" and robot.last(robot.status)["joints"] == JOINTS

        # a joint state without panda_joint7 is rejected (logged), and no bound is sent for it (the
        # probe hears the manager's bound publisher first; it receives bounds below)
        robot.probe.wait_matched("velocity_bounds", procs=procs)
        robot.set_state(TASK.start, names=FINGERS + JOINTS[:6])
        wait_for(lambda: "rejected joint_states" in mgr.output(), 20, "the rejection of a state", procs=procs)
        out = mgr.output()
        assert "['panda_joint7'] are missing" in out, out
        assert robot.bounds == []

        # with the fingers as extra joints: accepted, 4N bounds of eq. (61) toward B with their rates.
        # States come every 20 ms, the heartbeat: each is sent.  The velocities are constant, so the
        # funnel is convex in time and the message is its tangent, shifted down by what it falls in
        # the 1 ms reception allowance and by the guard (constrained_smc_ros.core.bound_sender)
        robot.set_state(TASK.start)
        wait_for(lambda: len(robot.bounds) >= 3, 20, "three velocity_bounds messages", procs=procs)
        data = robot.last(robot.bounds)[0]
        assert len(data) == 4 * 7
        l = eq61(b, TASK.start)
        rates = [-2.0 * TASK.funnel_a * (wj - qj) * v * DEG for wj, qj, v in zip(b, TASK.start, QD)]
        sent = [lj + min(0.0, rj) * 0.001 - GUARD_RAD_S for lj, rj in zip(l, rates)]
        assert data == pytest.approx(sent + sent + rates + rates, rel=1e-12)
        # each message names the state it was computed from (layout.data_offset: the stamp's tag)
        with robot.probe.lock:
            assert {tag for _, tag in robot.bounds} <= set(robot.state_tags)
        wait_for(lambda: (robot.last(robot.status) or {}).get("state") == "running", 20, "running", procs=procs)
        assert robot.payloads == []

        # at B: the payload, 2 kg along world -z; the set-point moves on to C
        robot.set_state([v + 0.005 for v in b])  # within the 0.01 rad tolerance
        wait_for(lambda: robot.payloads, 20, "the payload", procs=procs)
        assert robot.last(robot.payloads) == pytest.approx((0.0, 0.0, -2.0 * 9.81))
        wait_for(lambda: robot.last(robot.refs)[1] == list(c), 20, "the set-point C", procs=procs)
        assert "payload picked up at B: 2 kg at link panda_link8" in mgr.output()

        robot.set_state(c)
        assert mgr.wait(timeout=20) == 0, mgr.output()[-3000:]
    finally:
        if mgr is not None:
            mgr.close()
        robot.probe.close()

    s = json.loads(summary.read_text())
    assert s["state"] == "done" and s["completed"] is True and set(s["reached"]) == {"B", "C"}
    assert s["waypoints"] == ["B", "C"] and s["active"] is None
    assert s["joints"] == JOINTS and s["waypoint_space"] == "joint" and s["waypoints_file"] == str(PANDA)
    assert s["payload_link"] == "panda_link8" and s["payload_at"] == "B"
    assert s["distance_m"] is None and s["distance_rad"] == pytest.approx(0.0, abs=1e-9)
    assert s["rejected_joint_states"] >= 1
    assert s["peak_torque_nm"] == pytest.approx(EFFORT)  # the arm joints' efforts, not the fingers'
    assert s["peak_velocity_rad_s"] == pytest.approx(QD)
    assert s["velocity_limits_rad_s"] == pytest.approx(LIMITS)
    # max |qdot_j| / min(l_j, limit_j): the smallest l_j is b = 10 deg/s, at C before it counts as
    # reached; joint 7's limit 0.1 rad/s is below its funnel everywhere
    ratio = s["max_velocity_ratio"]
    assert len(ratio) == 7 and s["max_velocity_ratio_by_joint"] == dict(zip(JOINTS, ratio))
    assert ratio[6] == pytest.approx(QD[6] / 0.1, rel=1e-4)
    assert ratio[:6] == pytest.approx([QD[j] / (TASK.funnel_b * DEG) for j in range(6)], rel=1e-4)
    assert math.isfinite(s["t0_stamp_s"]) and s["reached"]["C"] >= s["reached"]["B"] >= 0.0
    # the bound messages by reason: the first, the set-point C, and heartbeats (a state every 20 ms)
    by_reason = s["velocity_bounds_sent"]
    assert by_reason["first"] == 1 and by_reason["target"] == 1 and by_reason["heartbeat"] >= 2
    assert by_reason["every_state"] == 0 and 0.0 < s["velocity_bounds_per_s"] <= 60.0


def test_manager_parameter_errors(node_env, tmp_path: Path) -> None:
    """Bad files and a joints list that contradicts the file stop the manager at start-up with one
    error line naming the parameter and the key."""
    bad = tmp_path / "bad.yaml"
    bad.write_text(PANDA.read_text().replace("tolerance_rad: 0.01", "tolerance_rad: -0.01"))
    cases = [
        (["-p", f"waypoints_file:={PANDA}", "-p", "joints:=[j1, j2]"], None, "'joints' ['j1', 'j2'] differs"),
        (["-p", f"waypoints_file:={bad}"], None, "key 'tolerance_rad' must be > 0"),
        (["-p", f"waypoints_file:={tmp_path / 'none.yaml'}"], None, "cannot read the waypoint file"),
        (["-p", f"waypoints_file:={PANDA}", "-p", "velocity_limits:=[1.0, 2.0]"], None, "'velocity_limits' must be 7"),
        (["-p", f"waypoints_file:={PANDA}", "-p", "bounds_latency_s:=0.05"], None, "latency_s must be >= 0 and below"),
        (["-p", f"waypoints_file:={PANDA}", "-p", "bounds_heartbeat_s:=0"], None, "'bounds_heartbeat_s' must be > 0"),
        # the two-link parameter file names joint1, joint2: not the file's joints
        (["-p", f"waypoints_file:={PANDA}"], REPO / "config" / "two_link.yaml", "'joints' ['joint1', 'joint2']"),
    ]
    procs = [NodeProcess.module(f"bad{k}", MANAGER, node_env, tmp_path, args, params_file=pf)
             for k, (args, pf, _) in enumerate(cases)]
    try:
        for p, (args, _, text) in zip(procs, cases):
            rc = p.wait(timeout=30)
            out = p.output()
            errors = [ln for ln in out.splitlines() if ln.startswith("error:")]
            assert rc == 2 and len(errors) == 1 and text in errors[0], f"{args}: exit {rc}\n{out}"
            assert "Traceback" not in out
    finally:
        for p in procs:
            p.close()
