"""constrained_smc_ros.ros.inputs.InputTopic: publishers of every usual QoS profile are heard,
each message is passed on exactly once, a latched value reaches a late subscriber, and
incidents are counted and logged once.  Real rclpy, two contexts (two DDS participants) in the
test process, one domain per test."""

from __future__ import annotations

import math
import threading
from typing import List

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from std_msgs.msg import Float64MultiArray

from constrained_smc_ros.ros.inputs import InputTopic
from constrained_smc_ros.ros.qos import QosIncidents
from rosutil import Probe, wait_for

pytestmark = pytest.mark.ros

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: publisher profile -> how many of a latched+reliable InputTopic's three readers it matches
PROFILES = {"latched": (LATCHED, 3), "default": (10, 2), "sensor": (qos_profile_sensor_data, 1)}


class Listener:
    """An InputTopic (latched, reliable) in its own context, recording what it passes on."""

    def __init__(self, domain_id: int, executor: str = "single") -> None:
        self.probe = Probe(domain_id, name="listener", executor=executor)
        self.got: List[List[float]] = []
        self._lock = threading.Lock()

        def on_message(msg) -> None:
            with self._lock:
                self.got.append(list(msg.data))

        with self.probe.lock:
            self.topic = InputTopic(self.probe.node, Float64MultiArray, "bounds", on_message,
                                    latched=True, reliable=True)

    def seen(self) -> int:
        """Messages passed on plus copies dropped: every copy that reached a reader."""
        with self._lock:
            return len(self.got) + self.topic.copies_dropped

    def close(self) -> None:
        self.probe.close()


@pytest.mark.parametrize("executor", ["single", "events"])
def test_every_profile_is_heard_once_in_order_including_nan_and_repeated_values(domain_id, executor):
    listener = Listener(domain_id, executor)
    talker = Probe(domain_id, name="talker")
    try:
        pubs = {name: talker.node.create_publisher(Float64MultiArray, "bounds", qos)
                for name, (qos, _) in PROFILES.items()}
        for name, pub in pubs.items():
            want = PROFILES[name][1]
            wait_for(lambda: pub.get_subscription_count() == want, 30, f"{name} publisher matched by {want} readers")
        # and matched on the readers' side too (matching is per side; a transient-local reader that
        # matches late gets the last sample as history, a late copy)
        for sub, want in zip(listener.topic.subscriptions, (3, 2, 1)):  # best effort, reliable, transient local
            wait_for(lambda: sub.get_publisher_count() == want, 30, f"reader matched {want} publishers")
        sequence = [("latched", [0.5]), ("default", [0.4]), ("sensor", [0.5]),   # A B A through other readers
                    ("latched", [math.nan, 1.0]), ("default", [math.nan, 1.0]),  # NaN: equal bytes, not ==
                    ("default", [0.4]), ("latched", []), ("sensor", [0.3]),
                    ("latched", [0.7]), ("latched", [0.7]), ("sensor", [0.7])]  # repeated: 3 messages
        expected: List[List[float]] = []
        copies = 0
        for name, data in sequence:
            pubs[name].publish(Float64MultiArray(data=data))
            expected.append(data)
            copies += PROFILES[name][1]
            wait_for(lambda: listener.seen() == copies, 10, f"{copies} copies after {name} {data}")
        with listener._lock:
            got = list(listener.got)
        assert len(got) == len(expected)
        for g, e in zip(got, expected):
            assert len(g) == len(e) and all((math.isnan(a) and math.isnan(b)) or a == b for a, b in zip(g, e))
        assert listener.topic.copies_dropped == copies - len(expected)
    finally:
        talker.close()
        listener.close()


def test_a_latched_value_reaches_a_subscriber_that_starts_later(domain_id):
    talker = Probe(domain_id, name="talker")
    listener = None
    try:
        pub = talker.node.create_publisher(Float64MultiArray, "bounds", LATCHED)
        pub.publish(Float64MultiArray(data=[0.25, 0.25]))
        listener = Listener(domain_id)
        wait_for(lambda: listener.got, 30, "the latched value")
        wait_for(lambda: pub.get_subscription_count() == 3, 30, "all three readers matched")
        wait_for(lambda: all(s.get_publisher_count() == 1 for s in listener.topic.subscriptions), 30,
                 "each reader matched the publisher")
        assert listener.got == [[0.25, 0.25]]
    finally:
        talker.close()
        if listener is not None:
            listener.close()


class _Log:
    def __init__(self) -> None:
        self.lines: List[str] = []

    def error(self, text: str) -> None:
        self.lines.append(text)


class _Event:
    def __init__(self, change: int) -> None:
        from rclpy.qos import QoSPolicyKind
        self.last_policy_kind = QoSPolicyKind.RELIABILITY
        self.total_count_change = change


def test_incidents_are_counted_per_topic_and_reason_and_logged_once():
    log = _Log()
    incidents = QosIncidents(log)
    on_event = incidents.qos_event("joint_states")
    on_event(_Event(1))
    on_event(_Event(2))
    incidents.add("velocity_bounds", "publisher of type std_msgs/msg/String, not Float64MultiArray")
    assert len(log.lines) == 2 and "joint_states" in log.lines[0] and "RELIABILITY" in log.lines[0]
    assert incidents.summary() == [
        "joint_states: publisher with incompatible QoS, policy RELIABILITY (3)",
        "velocity_bounds: publisher of type std_msgs/msg/String, not Float64MultiArray (1)"]
