"""What the three nodes share: QoS profiles, input subscriptions that take any publisher,
parameter declaration, and a clean spin/shutdown.

Inputs (:class:`InputTopic`): a publisher on an input topic may use any of the usual profiles,
rclpy's default (reliable, volatile), sensor data (best effort) or latched (reliable, transient
local); a DDS reader matches a writer only if it requests no more than the writer offers, so
one reader cannot take all three and still get a latched publisher's last message.  Each input
therefore has a best-effort volatile reader that every publisher matches, plus, where the topic
carries a state rather than a stream, a reliable volatile reader (reliable delivery from
reliable publishers) and a transient-local reader (a latched value reaches a node that starts
later).  A message that reaches several of them is passed on once.

Shutdown: rclpy's own signal handlers are off; SIGINT and SIGTERM set a flag, the spin loop
returns, the node's ``on_exit()`` runs while the context is still valid (so the controller can
send a last safe command), then everything is destroyed.  Exit status 0 unless the node says
otherwise; a bad parameter at start-up prints one ``error:`` line naming it and exits 2.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from collections import deque
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from constrained_smc_ros.parameters.shared import per_joint_values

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

    With several readers a message matched by more than one arrives more than once: a message
    equal to one that another reader passed on within ``dedup_window_s``, and that this reader
    has not delivered yet, is that message's copy and is dropped.  (A value that comes back later
    through the same reader, A B A, is passed on again.)  The window is long because a copy can
    come late: a transient-local reader that the writer has matched but that has not yet matched
    the writer gets the sample as history once it does, seconds later on a loaded host.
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
        # messages passed on: [message, monotonic time, readers that delivered it, its CDR bytes]
        recent: deque = deque(maxlen=16)
        window = float(dedup_window_s)

        def reader(k: int) -> Callable[[Any], None]:
            def on_message(msg) -> None:
                now = time.monotonic()
                raw = None
                for entry in recent:
                    if k in entry[2] or now - entry[1] >= window:
                        continue
                    if entry[0] != msg:  # NaN != NaN: compare the serialized bytes as well
                        if raw is None:
                            raw = serialize_message(msg)
                        if entry[3] is None:
                            entry[3] = serialize_message(entry[0])
                        if entry[3] != raw:
                            continue
                    entry[2].add(k)  # this reader's copy of a sample already passed on
                    self.copies_dropped += 1
                    return
                recent.append([msg, now, {k}, raw])
                callback(msg)
            return on_message

        for k, qos in enumerate(profiles):
            events = SubscriptionEventCallbacks(incompatible_qos=(on_qos if k == 0 and on_qos else _ignore_event))
            self.subscriptions.append(node.create_subscription(msg_type, topic, reader(k), qos,
                                                               event_callbacks=events))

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


def _type_name(msg_type) -> str:
    """``pkg/msg/Type`` of a message class."""
    module = msg_type.__module__.split(".")
    return f"{module[0]}/msg/{msg_type.__name__}"


class ParameterError(ValueError):
    """A parameter value that the node cannot run with; the message names the parameter."""


def declare(node: Node, name: str, default: Any, description: str, read_only: bool = False) -> Any:
    """Declare a parameter with a description and return its value.

    Numeric parameters accept integers as well as floats (``-p rate_hz:=500`` works); the
    node's own checks then reject anything that is not a valid number.  A list parameter set
    to an empty list is returned as ``[]``.
    """
    numeric = isinstance(default, float) or (
        isinstance(default, list) and default and all(isinstance(v, float) for v in default))
    node.declare_parameter(name, default, ParameterDescriptor(
        description=description, read_only=read_only, dynamic_typing=bool(numeric)))
    value = node.get_parameter_or(name).value
    # an empty list (``-p x:=[]``, ``x: []``) has no type in ROS 2 and arrives unset
    return [] if value is None and isinstance(default, list) else value


def check_positive(name: str, value: Any) -> float:
    """``value`` as a float > 0, else :class:`ParameterError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter '{name}' must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ParameterError(f"parameter '{name}' must be > 0, got {value!r}")
    return v


def check_non_negative(name: str, value: Any) -> float:
    """``value`` as a float >= 0, else :class:`ParameterError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter '{name}' must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0:
        raise ParameterError(f"parameter '{name}' must be >= 0, got {value!r}")
    return v


def check_joints(name: str, value: Sequence[str], expected: Optional[int] = None) -> List[str]:
    """Joint names: non-empty, unique, and ``expected`` many if given."""
    joints = [str(j) for j in value]
    if not joints or any(not j for j in joints):
        raise ParameterError(f"parameter '{name}' must list non-empty joint names, got {joints}")
    if len(set(joints)) != len(joints):
        raise ParameterError(f"parameter '{name}' has duplicate joint names: {joints}")
    if expected is not None and len(joints) != expected:
        raise ParameterError(f"parameter '{name}' must name {expected} joints for the two-link model, got {joints}")
    return joints


def check_array(name: str, value: Sequence[float], length: int, positive: bool = True) -> List[float]:
    """A float array of ``length`` finite values (> 0 if ``positive``)."""
    values = [float(v) for v in value]
    if len(values) != length or not all(math.isfinite(v) for v in values) or (
            positive and not all(v > 0.0 for v in values)):
        rule = "positive" if positive else "finite"
        raise ParameterError(f"parameter '{name}' must be {length} {rule} numbers, got {values}")
    return values


def check_per_joint(name: str, value: Any, n: int, minimum: float = 0.0, strict: bool = True) -> List[float]:
    """:func:`~constrained_smc_ros.parameters.shared.per_joint_values` with :class:`ParameterError`."""
    try:
        return per_joint_values(name, value, n, minimum, strict)
    except ValueError as exc:
        raise ParameterError(str(exc)) from None


def make_executor(kind: str):
    """``events`` (rclpy.experimental.EventsExecutor, the default: fewer missed periods and
    a third of the CPU, see benchmarks/REPORT.md) or ``single`` (SingleThreadedExecutor)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    raise ParameterError(f"parameter 'executor' must be 'events' or 'single', got {kind!r}")


def run_node(factory: Callable[[], Node], args: Optional[List[str]] = None) -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM or ``node.stop_requested``.

    The node may define ``executor_kind`` (str), ``stop_requested`` (bool), ``exit_code`` (int)
    and ``on_exit()`` (called before destruction, context still valid).
    """
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = {"signal": None}

    def on_signal(signum, _frame) -> None:
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    executor = None
    code = 0
    try:
        try:
            node = factory()
        except ParameterError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 2
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 2
        executor = make_executor(getattr(node, "executor_kind", "events"))
        executor.add_node(node)
        # rclpy's own signal handlers are off, so only this function shuts the context down: no
        # rclpy.ok() per event (a lock and a lookup, 4 us, on every message); spin_once raises
        # if the context goes away all the same
        spin = executor.spin_once
        has_stop = hasattr(node, "stop_requested")
        while stop["signal"] is None and not (has_stop and node.stop_requested):
            spin(timeout_sec=0.05)
        code = int(getattr(node, "exit_code", 0))
        on_exit = getattr(node, "on_exit", None)
        if on_exit is not None:
            on_exit()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=0.5)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
