"""The separation monitor node (a real process) against a probe that plays the arm and the
tracker: bounds while people are far, a protective stop when one is inside the protective
distance, and a stop with ERROR when the people stream falls silent (docs/separation.md)."""

from __future__ import annotations

import json
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Pose, PoseArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from constrained_smc_ros.models.presets import PRESET_JOINTS, preset_urdf
from constrained_smc_ros.ros.qos import QOS_LATCHED
from rosutil import NodeProcess, Probe, wait_for

pytestmark = pytest.mark.ros

JOINTS = PRESET_JOINTS["panda"]
Q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def _people(*xy) -> PoseArray:
    msg = PoseArray()
    for x, y in xy:
        p = Pose()
        p.position.x, p.position.y = x, y
        msg.poses.append(p)
    return msg


def test_the_monitor_bounds_the_arm_stops_it_for_a_person_inside_and_when_people_fall_silent(
        node_env, domain_id, tmp_path):
    probe = Probe(domain_id, "separation_probe")
    mon = None
    try:
        node = probe.node
        desc = node.create_publisher(String, "robot_description", QOS_LATCHED)
        desc.publish(String(data=preset_urdf("panda")))
        states = node.create_publisher(JointState, "joint_states", 10)
        people_pub = node.create_publisher(PoseArray, "people", 10)
        bounds = probe.collect(Float64MultiArray, "velocity_bounds_separation", 100,
                               lambda m: (time.monotonic(), list(m.data)))
        diags = probe.collect(DiagnosticArray, "/diagnostics", 10,
                              lambda m: [(s.level[0], s.message) for s in m.status if "separation" in s.name])
        feed = {"people": _people((2.5, 0.0))}

        def tick() -> None:
            states.publish(JointState(name=JOINTS, position=Q, velocity=[0.0] * 7))
            if feed["people"] is not None:
                people_pub.publish(feed["people"])

        with probe.lock:
            node.create_timer(0.02, tick)
        mon = NodeProcess.module("separation", "constrained_smc_ros.ros.separation_monitor", node_env, tmp_path,
                                 ["-p", f"joints:={json.dumps(JOINTS)}"], params_file=None)

        def newest(since: float):
            with probe.lock:
                got = [b for t, b in bounds if t > since]
            return got[-1] if got else None

        wait_for(lambda: newest(0.0) is not None and min(newest(0.0)) > 0.0, 30, "bounds with a person far away",
                 procs=[mon])
        far = newest(0.0)
        assert len(far) == 14 and max(far) <= 3.1416
        t = time.monotonic()
        feed["people"] = _people((2.5, 0.0), (0.45, 0.0))  # a second person 0.45 m from the base: inside S_p(0)
        wait_for(lambda: newest(t) is not None and max(newest(t)) == 0.0, 10, "a protective stop", procs=[mon])
        t = time.monotonic()
        feed["people"] = _people((2.5, 0.0))
        wait_for(lambda: newest(t) is not None and min(newest(t)) > 0.0, 10, "bounds again", procs=[mon])
        t_silent = time.monotonic()
        feed["people"] = None  # the tracker falls silent
        stop_s = wait_for(lambda: newest(t_silent) is not None and max(newest(t_silent)) == 0.0, 10,
                          "every joint stopped", procs=[mon])
        assert stop_s < 1.0, stop_s  # stale_timeout_s 0.2 s after the last people message, one update later
        wait_for(lambda: any(lv == 2 and "people stale" in msg for d in list(diags) for lv, msg in d), 10,
                 "ERROR in /diagnostics", procs=[mon])
        print(f"silent people: every bound 0 after {stop_s:.3f} s")
    finally:
        if mon is not None:
            mon.stop()
            mon.close()
        probe.close()
