"""QoS profiles and message layouts of this package's topics (the commands' validity label), and
the incidents of input topics whose publishers cannot deliver (docs/topics.md)."""

from __future__ import annotations

from typing import Dict, List, Sequence, Tuple

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: joint_states, velocity_bounds, controller_state: reliable, keep last 10
QOS_STREAM = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
#: commands: reliable, keep last 1 (only the newest torque matters)
QOS_COMMAND = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
#: joint_reference, velocity_bounds_override, payload, brake, manager_status: latched
QOS_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: a torque command may carry its validity: ``layout.dim[0].label`` = this prefix + microseconds
#: past the sample time of the state it was built from (the tag in ``layout.data_offset``); a
#: drive that knows it brakes after that instead of holding a stale torque (docs/topics.md)
VALID_FOR_PREFIX = "valid_for_us="


#: the input reader every publisher matches (best effort, volatile: it requests the least of both),
#: keep last 1, so a node that fell behind computes from the newest sample
QOS_ANY = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST,
                     durability=DurabilityPolicy.VOLATILE)


def _policy_name(event) -> str:
    """The last incompatible policy of an rclpy QoS event, e.g. ``DURABILITY``."""
    policy = getattr(event.last_policy_kind, "name", str(event.last_policy_kind))
    return policy.replace("RMW_QOS_POLICY_", "")


class QosIncidents:
    """Input topics whose publishers cannot deliver: incompatible QoS (rclpy's event callback on
    the reader every usual profile matches), or any other reason a node adds.  Counted per topic
    and reason, logged once each; a node reports :meth:`summary` as ERROR."""

    def __init__(self, logger) -> None:
        self._logger = logger
        self.counts: Dict[Tuple[str, str], int] = {}

    def add(self, topic: str, reason: str, count: int = 1) -> None:
        key = (topic, reason)
        if key not in self.counts:
            self._logger.error(f"{topic}: {reason}: messages from that publisher are not received")
            self.counts[key] = 0
        self.counts[key] += count

    def qos_event(self, topic: str):
        """An ``incompatible_qos`` callback for ``topic``'s catch-all reader."""
        def on_event(event) -> None:
            self.add(topic, "publisher with incompatible QoS, policy " + _policy_name(event),
                     max(1, int(event.total_count_change)))
        return on_event

    def summary(self) -> List[str]:
        return [f"{topic}: {reason} ({n})" for (topic, reason), n in sorted(self.counts.items())]


def volatile_publisher_events(logger) -> PublisherEventCallbacks:
    """Event callbacks for this package's volatile publishers on topics that an
    :class:`InputTopic` with a transient-local companion reads (``velocity_bounds``): that
    reader's durability mismatch is by design (the catch-all reader takes the messages); any
    other incompatible subscription is logged as rclpy would."""
    def on_incompatible(event) -> None:
        policy = _policy_name(event)
        if policy != "DURABILITY":
            logger.warn(f"a subscription requests QoS this publisher does not offer, policy {policy}")
    return PublisherEventCallbacks(incompatible_qos=on_incompatible)


def command_message(n: int) -> Tuple[Float64MultiArray, MultiArrayDimension]:
    """A torque command for ``n`` joints and its first layout dimension, whose label carries the
    validity (:data:`VALID_FOR_PREFIX`): ros2_control's forward controllers read only ``data``."""
    msg = Float64MultiArray()
    dim = MultiArrayDimension(label=VALID_FOR_PREFIX + "0", size=n, stride=n)
    msg.layout.dim = [dim]
    return msg, dim


def rows_message(n: int, fields: Sequence[str]) -> Float64MultiArray:
    """A Float64MultiArray of ``n`` rows (label ``joint``) of ``fields`` (label: the names, comma-separated)."""
    msg = Float64MultiArray()
    k = len(fields)
    msg.layout.dim = [MultiArrayDimension(label="joint", size=n, stride=n * k),
                      MultiArrayDimension(label=",".join(fields), size=k, stride=1)]
    return msg
