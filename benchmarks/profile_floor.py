"""``profile_scenario.py floor``: the CPU of the scenario's 1 kHz message flow with nothing computed.

Four processes (:data:`FLOOR_ROLES`, each a ``floor-child`` process of ``profile_scenario.py``,
:func:`floor_child`) that only move the 1 kHz streams as the scenario does (a 1 kHz timer
publishing ``joint_states`` to three subscribers, each state answered by a command to two), raw
and pre-serialized, on the EventsExecutor.  Their CPU per process is the least the design's
streams cost in rclpy on this machine (``DIR/floor.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from typing import Any, Dict, List

from benchmarks.common import PROFILE_SCRIPT, run_children


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--states-only", action="store_true",
                   help="the recorder takes joint_states only (not the commands)")
    p.add_argument("--duration", type=float, default=6.0)


#: the scenario's 1 kHz message flow with nothing computed: role -> (subscribes to, publishes on state)
FLOOR_ROLES = {
    "sim": (("effort_controller/commands",), "joint_states"),  # a 1 kHz timer publishes the state
    "controller": (("joint_states",), "effort_controller/commands"),  # each state answered by a command
    "manager": (("joint_states",), None),
    "recorder": (("joint_states", "effort_controller/commands"), None),
}


def floor_child(argv: List[str]) -> int:
    """One process of ``floor``: the scenario's 1 kHz streams in their cheapest rclpy form (raw
    subscriptions, pre-serialized publishing, the EventsExecutor spun as ``run_node`` spins) and no
    computation; process CPU over ``--duration`` s once every stream flows, JSON in ``--out``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("role", choices=sorted(FLOOR_ROLES))
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--states-only", type=int, default=0, help="the recorder takes joint_states only")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from constrained_smc_ros.ros.node_common import QOS_COMMAND, QOS_STREAM

    types = {"joint_states": JointState, "effort_controller/commands": Float64MultiArray}
    qos = {"joint_states": QOS_STREAM, "effort_controller/commands": QOS_COMMAND}
    js = JointState()
    js.name = ["joint1", "joint2"]
    js.position, js.velocity, js.effort = [0.46, -0.89], [0.1, -0.2], [12.0, 3.0]
    cmd = Float64MultiArray()
    cmd.data = [1.0, 2.0]
    raw = {"joint_states": bytes(serialize_message(js)), "effort_controller/commands": bytes(serialize_message(cmd))}
    subs, out_topic = FLOOR_ROLES[a.role]
    if a.role == "recorder" and a.states_only:
        subs = ("joint_states",)
    rclpy.init()
    node = Node("floor_" + a.role)
    ex = EventsExecutor()
    ex.add_node(node)
    count = {t: 0 for t in subs}
    pub = node.create_publisher(types[out_topic], out_topic, qos[out_topic]) if out_topic else None
    for topic in subs:
        def on_msg(_data: bytes, topic: str = topic) -> None:
            count[topic] += 1
            if pub is not None and a.role == "controller":
                pub.publish(raw[out_topic])
        node.create_subscription(types[topic], topic, on_msg, qos[topic], raw=True)
    if a.role == "sim":
        node.create_timer(0.001, lambda: pub.publish(raw[out_topic]))

    def spin_for(seconds: float, pred=lambda: False) -> None:
        t_end = time.monotonic() + seconds
        while not pred() and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)

    spin_for(60.0, lambda: all(v > 0 for v in count.values()) and
             (pub is None or pub.get_subscription_count() >= (3 if a.role == "sim" else 1 if a.states_only else 2)))
    spin_for(1.0)  # warm-up: every process sees the whole flow
    n0, c0, t0 = dict(count), time.process_time(), time.monotonic()
    spin_for(a.duration)
    c1, t1 = time.process_time(), time.monotonic()
    rates = {t: (count[t] - n0[t]) / (t1 - t0) for t in subs}
    spin_for(2.0)  # the others' windows end before this process stops its streams
    with open(a.out, "w") as f:
        json.dump({"cpu_pct": 100.0 * (c1 - c0) / (t1 - t0), "received_per_s": rates}, f)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def command(args: argparse.Namespace) -> int:
    """The CPU of the scenario's message flow alone: four processes as ``FLOOR_ROLES``, run
    ``--runs`` times; the per-process and total CPU (% of a core), medians."""
    import statistics

    runs: List[Dict[str, Any]] = []
    for _ in range(args.runs):
        row = run_children(PROFILE_SCRIPT, "csmc_floor_",
                           [(role, ["floor-child", role, "--duration", str(args.duration),
                                    "--states-only", str(int(args.states_only))]) for role in FLOOR_ROLES],
                           args.duration + 90)
        row["total_pct"] = sum(r.get("cpu_pct", math.nan) for r in row.values())
        row["load_avg_1min"] = os.getloadavg()[0]
        runs.append(row)
        print(" | ".join(f"{role} {row[role].get('cpu_pct', math.nan):.1f} %" for role in FLOOR_ROLES)
              + f" | total {row['total_pct']:.1f} % | load {row['load_avg_1min']:.2f}", flush=True)
    med = {role: statistics.median(r[role]["cpu_pct"] for r in runs) for role in FLOOR_ROLES}
    med["total"] = statistics.median(r["total_pct"] for r in runs)
    print("medians: " + ", ".join(f"{k} {v:.1f} %" for k, v in med.items()))
    os.makedirs(args.out, exist_ok=True)
    name = "floor_states_only.json" if args.states_only else "floor.json"
    with open(os.path.join(args.out, name), "w") as f:
        json.dump({"runs": runs, "median_pct": med, "recorder_takes_commands": not args.states_only}, f, indent=1)
    return 0
