"""A bound publisher in its own process, as a user's node or `ros2 topic pub` would be: a
Float64MultiArray publisher on TOPIC with one of the usual QoS profiles.

    python test/bound_publisher.py TOPIC PROFILE DATA [DATA ...] [--now]

PROFILE: ``default`` (rclpy's default: reliable, volatile, keep last 10), ``sensor`` (sensor
data: best effort), ``latched`` (reliable, transient local, keep last 1).  DATA: comma-separated
floats, ``-`` for empty data (clear).  It prints ``ready`` once a subscription has matched (at
once with ``--now``), then publishes the next DATA on each SIGUSR1 (the first at once with
``--now``), printing ``published K``; it exits 0 on SIGINT.
"""

from __future__ import annotations

import argparse
import signal
import sys

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray

PROFILES = {
    "default": 10,
    "sensor": qos_profile_sensor_data,
    "latched": QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("topic")
    ap.add_argument("profile", choices=sorted(PROFILES))
    ap.add_argument("data", nargs="+")
    ap.add_argument("--now", action="store_true", help="publish the first DATA at once, matched or not")
    args = ap.parse_args()
    items = [[] if d == "-" else [float(v) for v in d.split(",")] for d in args.data]
    state = {"pending": 1 if args.now else 0, "stop": False}
    signal.signal(signal.SIGUSR1, lambda *_: state.update(pending=state["pending"] + 1))
    signal.signal(signal.SIGINT, lambda *_: state.update(stop=True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bound_publisher")
    pub = node.create_publisher(Float64MultiArray, args.topic, PROFILES[args.profile])
    while not args.now and pub.get_subscription_count() == 0 and not state["stop"]:
        rclpy.spin_once(node, timeout_sec=0.01)
    print("ready", flush=True)
    sent = 0
    while not state["stop"]:
        while sent < min(state["pending"], len(items)):
            pub.publish(Float64MultiArray(data=items[sent]))
            sent += 1
            print(f"published {sent}", flush=True)
        rclpy.spin_once(node, timeout_sec=0.01)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
