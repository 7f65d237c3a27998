"""A bound publisher in its own process, as a user's node or `ros2 topic pub` would be: a
Float64MultiArray publisher on TOPIC with one of the usual QoS profiles.

    python test/support/bound_publisher.py TOPIC PROFILE DATA [DATA ...] [--now]

PROFILE: ``default`` (rclpy's default: reliable, volatile, keep last 10), ``sensor`` (sensor
data: best effort), ``latched`` (reliable, transient local, keep last 1).  DATA: comma-separated
floats, ``-`` for empty data (clear).  It prints ``ready`` once a subscription has matched (at
once with ``--now``), then publishes the next DATA on each SIGUSR1 (the first at once with
``--now``), printing ``published K``, and with ``--repeat-hz`` republishes it at that rate (a
best-effort sample sent before the reader has matched the writer is lost for good, so
best-effort data comes as a stream); it exits 0 on SIGINT.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time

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
    ap.add_argument("--repeat-hz", type=float, default=0.0,
                    help="republish the newest DATA at this rate (a stream, as best-effort data is sent)")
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
    period = 1.0 / args.repeat_hz if args.repeat_hz > 0.0 else math.inf
    t_next = math.inf
    while not state["stop"]:
        while sent < min(state["pending"], len(items)):
            pub.publish(Float64MultiArray(data=items[sent]))
            sent += 1
            t_next = time.monotonic() + period
            print(f"published {sent}", flush=True)
        if sent and time.monotonic() >= t_next:
            pub.publish(Float64MultiArray(data=items[sent - 1]))
            t_next += period
        rclpy.spin_once(node, timeout_sec=0.005)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
