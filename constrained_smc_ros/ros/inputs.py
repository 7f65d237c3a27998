"""Input subscriptions that take a publisher of any usual QoS profile.

A publisher on an input topic may use rclpy's default (reliable, volatile), sensor data (best
effort) or latched (reliable, transient local); a DDS reader matches a writer only if it requests
no more than the writer offers, so one reader cannot take all three and still get a latched
publisher's last message.  Each input therefore has a best-effort volatile reader that every
publisher matches, plus, where the topic carries a state rather than a stream, a reliable
volatile reader (reliable delivery from reliable publishers) and a transient-local reader (a
latched value reaches a node that starts later).  A message that reaches several of them is
passed on once.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.subscription import Subscription

from constrained_smc_ros.ros.qos import QOS_ANY, QOS_COMMAND, QOS_LATCHED, QosIncidents


def _ignore_event(_event) -> None:
    """The companion readers (reliable, transient local) are incompatible with some publishers by
    design; the catch-all reader takes those, so their events are not incidents."""


class InputTopic:
    """The subscriptions of one input topic; ``callback(msg)`` once per message (``raw``: the
    message's serialized bytes, a stream's single reader only).

    ``latched``: the topic carries a state (a set-point, a bound, the brake): add a
    transient-local reader so that a latched publisher's last message reaches a node started
    later.  ``reliable``: add a reliable volatile reader, so that a reliable volatile publisher's
    single message (an override) is delivered reliably rather than best effort.  A stream
    (joint states, torques) has only the catch-all reader.  Every reader keeps the newest message.

    With several readers a message matched by more than one arrives more than once.  A sample is
    known by its identity, the writer's source timestamp (ns) and publication sequence number,
    which every reader sees alike: a sample whose identity was passed on within
    ``dedup_window_s`` is a copy and is dropped, and every other sample is passed on, whatever
    its content (equal values published twice, or by two publishers, are two messages).  The
    window is long because a copy can come late: a transient-local reader that the writer has
    matched but that has not yet matched the writer gets the sample as history once it does,
    seconds later on a loaded host.
    """

    def __init__(self, node: Node, msg_type, topic: str, callback: Callable[[Any], None], *,
                 latched: bool = False, reliable: bool = False, raw: bool = False,
                 incidents: Optional[QosIncidents] = None, dedup_window_s: float = 10.0) -> None:
        self.topic = topic
        self.msg_type = msg_type
        on_qos = incidents.qos_event(topic) if incidents is not None else None
        profiles = [QOS_ANY]
        if reliable:
            profiles.append(QOS_COMMAND)  # reliable, volatile, keep last 1
        if latched:
            profiles.append(QOS_LATCHED)
        self.subscriptions = []
        self.copies_dropped = 0  # copies of a message passed on through another reader
        if len(profiles) == 1:
            events = SubscriptionEventCallbacks(incompatible_qos=on_qos) if on_qos else None
            self.subscriptions.append(node.create_subscription(msg_type, topic, callback, profiles[0],
                                                               event_callbacks=events, raw=raw))
            return
        if raw:
            raise ValueError(f"{topic}: a raw (serialized) input has one reader: not latched or reliable")
        # identities of the samples passed on, and (monotonic time, identity) oldest first to expire them
        passed: set = set()
        order: deque = deque()
        window = float(dedup_window_s)

        def on_message(msg, info: Optional[Dict[str, Any]] = None) -> None:
            if info is None:  # rclpy's EventsExecutor passes the pair (message, message info)
                msg, info = msg
            now = time.monotonic()
            while order and now - order[0][0] >= window:
                passed.discard(order.popleft()[1])
            key = (info["source_timestamp"], info["publication_sequence_number"])
            if key in passed:  # another reader's copy of a sample already passed on
                self.copies_dropped += 1
                return
            passed.add(key)
            order.append((now, key))
            callback(msg)

        for k, qos in enumerate(profiles):
            events = SubscriptionEventCallbacks(incompatible_qos=(on_qos if k == 0 and on_qos else _ignore_event))
            sub = node.create_subscription(msg_type, topic, on_message, qos, event_callbacks=events)
            # with the message info: rclpy infers it only for a callback that cannot take one
            # argument, and its two executors call such a callback differently (see on_message)
            sub._callback_type = Subscription.CallbackType.WithMessageInfo
            self.subscriptions.append(sub)

    def publishers(self, node: Node) -> Tuple[int, List[str]]:
        """From the ROS graph: the number of publishers of this topic's type, and the types of
        the others (a publisher of another type cannot deliver)."""
        want = _type_name(self.msg_type)
        count, wrong = 0, set()
        for info in node.get_publishers_info_by_topic(node.resolve_topic_name(self.topic)):
            if info.topic_type == want:
                count += 1
            else:
                wrong.add(info.topic_type)
        return count, sorted(wrong)


def subscriber_nodes(node: Node, topic: str) -> int:
    """Nodes (not readers: an :class:`InputTopic` has up to three) subscribed to ``topic``."""
    return len({(i.node_namespace, i.node_name)
                for i in node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic))})


def _type_name(msg_type) -> str:
    """``pkg/msg/Type`` of a message class."""
    module = msg_type.__module__.split(".")
    return f"{module[0]}/msg/{msg_type.__name__}"


class Rejections:
    """Rejected input messages, counted per topic; at most one WARN line per second per topic
    (rclpy's own throttling is per call site, so one topic's burst would hide another's)."""

    def __init__(self, logger, topics: Sequence[str]) -> None:
        self._logger = logger
        self.counts: Dict[str, int] = {t: 0 for t in topics}
        self._logged: Dict[str, float] = {}

    def __call__(self, topic: str, why: str) -> None:
        self.counts[topic] += 1
        now = time.monotonic()
        if now - self._logged.get(topic, -math.inf) >= 1.0:
            self._logged[topic] = now
            self._logger.warn(f"rejected {topic}: {why} ({self.counts[topic]} so far)")


class WrongTypes:
    """Publishers of another message type on the input topics (they cannot deliver): the texts
    per topic as the graph shows them now, each logged once as an error."""

    def __init__(self, logger) -> None:
        self._logger = logger
        self.by_topic: Dict[str, List[str]] = {}
        self._logged = set()

    def update(self, topic: str, msg_type, types: Sequence[str]) -> None:
        texts = [f"{topic}: publisher of type {t}, not {msg_type.__name__}" for t in types]
        for text in texts:
            if text not in self._logged:  # once per topic and type
                self._logged.add(text)
                self._logger.error(text + ": its messages are not received")
        self.by_topic[topic] = texts

    def texts(self) -> Tuple[str, ...]:
        return tuple(t for texts in self.by_topic.values() for t in texts)


def log_lines(logger, lines: Sequence[Tuple[str, str]]) -> None:
    """Log (level, text) lines, level ``info``, ``warn`` or ``error`` (rclpy wants one severity
    per call site)."""
    for level, text in lines:
        if level == "error":
            logger.error(text)
        elif level == "warn":
            logger.warn(text)
        else:
            logger.info(text)


def destroy_entities(node: Node, entities: Sequence[Any]) -> None:
    """Destroy the publishers and subscriptions ``entities`` of ``node``."""
    for entity in entities:
        if hasattr(entity, "publish"):
            node.destroy_publisher(entity)
        else:
            node.destroy_subscription(entity)


def diagnostic_array(node: Node, level: int, name: str, message: str, values: Sequence[Tuple[str, str]]):
    """A diagnostic_msgs/DiagnosticArray of one status of ``node`` (hardware_id: its namespace),
    stamped now; ``level`` 0 OK, 1 WARN, 2 ERROR; ``values`` (key, value) pairs."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    status = DiagnosticStatus(level=bytes([level]), name=name, hardware_id=node.get_namespace(), message=message,
                              values=[KeyValue(key=k, value=v) for k, v in values])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg
