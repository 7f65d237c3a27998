"""``run_recorder``: records the run's topics into a rosbag2 bag (MCAP) without a ROS install.

Subscriptions are raw (the CDR bytes are written as received, nothing is deserialized) and use
the QoS of ``docs/topics.md``: reliable everywhere, transient local for the latched topics so the
last message published before the recorder started is recorded too.  Nothing depends on the
number of joints: messages are recorded as they are, for any arm (``robot_description``, the
URDF, is recorded too when a node publishes it).  Each message is stamped
with its receive time (system clock, ns), as ``ros2 bag record`` does.  The bag is finalized
(MCAP summary and ``metadata.yaml``) on SIGINT or SIGTERM, once the messages its readers still
hold are written (stop the publishers first to record a run to its end).

Parameters (docs/parameters.md): ``bag_path`` (the output directory, new), ``stats_period_s``
(period of ``~/stats``, 0 disables it) and ``wait_for_topics``.

Publishes ``~/stats`` (std_msgs/String, reliable, transient local, depth 1): JSON
``{"bag_path": str, "counts": {topic: n}, "total": n, "publishers": {topic: n}}``.

Run: ``python -m constrained_smc_ros.recorder_node --ros-args -p bag_path:=/tmp/run1``.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from typing import Callable, Dict, List, NamedTuple, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import String

from constrained_smc_ros.parameters.recorder import RECORDER, recorder_config
from constrained_smc_ros.ros.params import declare_params


class RecordedTopic(NamedTuple):
    """One recorded topic: relative (or absolute) name, ROS type name, and whether it is latched."""

    name: str
    msgtype: str
    transient_local: bool
    depth: int


#: what is recorded, with the QoS of docs/topics.md.  depth is the recorder's own reader queue: 10000 =
#: 10 s at 1 kHz of slack when the recorder is starved of CPU (the middleware's thread fills it while
#: the Python thread waits; keep-last, so a stalled recorder never blocks a reliable publisher as
#: keep-all would)
RECORDED_TOPICS: List[RecordedTopic] = [
    RecordedTopic("joint_states", "sensor_msgs/msg/JointState", False, 10000),
    RecordedTopic("joint_reference", "sensor_msgs/msg/JointState", True, 1),
    RecordedTopic("velocity_bounds", "std_msgs/msg/Float64MultiArray", False, 10000),
    RecordedTopic("velocity_bounds_override", "std_msgs/msg/Float64MultiArray", True, 1),
    # the separation monitor's bounds (100 Hz) and the people it reads (docs/separation.md)
    RecordedTopic("velocity_bounds_separation", "std_msgs/msg/Float64MultiArray", False, 1000),
    RecordedTopic("people", "geometry_msgs/msg/PoseArray", False, 1000),
    RecordedTopic("effort_controller/commands", "std_msgs/msg/Float64MultiArray", False, 10000),
    RecordedTopic("controller_state", "std_msgs/msg/Float64MultiArray", False, 10000),
    RecordedTopic("payload", "geometry_msgs/msg/Wrench", True, 1),
    RecordedTopic("brake", "std_msgs/msg/Bool", True, 1),
    RecordedTopic("manager_status", "std_msgs/msg/String", True, 1),
    # the simulator's counters (real-time factor, time paused, expiries), 10 Hz
    RecordedTopic("sim_status", "std_msgs/msg/String", True, 10),
    RecordedTopic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", False, 50),
    # the URDF (latched, as robot_state_publisher publishes it): plot_run draws its velocity limits
    RecordedTopic("robot_description", "std_msgs/msg/String", True, 1),
]


def _ros_class(msgtype: str) -> type:
    """``sensor_msgs/msg/JointState`` -> the rclpy message class."""
    pkg, sub, name = msgtype.split("/")
    module = __import__(f"{pkg}.{sub}", fromlist=[name])
    return getattr(module, name)


def _qos(topic: RecordedTopic) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=topic.depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if topic.transient_local else DurabilityPolicy.VOLATILE,
    )


def _bag_qos(topic: RecordedTopic) -> Qos:
    """The QoS stored in the bag as the offered profile, so a replay re-latches the latched topics."""
    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST, 1 if topic.transient_local else 10, QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL if topic.transient_local else QosDurability.VOLATILE,
        zero, zero, QosLiveliness.AUTOMATIC, zero, False,
    )


class RunRecorder(Node):
    """Raw subscriptions to :data:`RECORDED_TOPICS`, each message written to the bag in its callback."""

    def __init__(self) -> None:
        super().__init__("run_recorder")
        cfg = recorder_config(declare_params(self, RECORDER.params))
        bag_path, period = cfg.bag_path, cfg.stats_period_s
        if not bag_path:
            bag_path = time.strftime("run_%Y%m%d-%H%M%S")
        self.bag_path = os.path.abspath(bag_path)
        if os.path.exists(self.bag_path):
            raise FileExistsError(f"bag_path {self.bag_path!r} exists already; give a new directory")
        typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer: Optional[Writer] = Writer(self.bag_path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self.counts: Dict[str, int] = {}
        self._subs = []
        for topic in RECORDED_TOPICS:
            resolved = self.resolve_topic_name(topic.name)  # fully qualified, e.g. /robot1/joint_states
            conn = self._writer.add_connection(resolved, topic.msgtype, typestore=typestore,
                                               offered_qos_profiles=[_bag_qos(topic)])
            self.counts[resolved] = 0
            self._subs.append(self.create_subscription(
                _ros_class(topic.msgtype), topic.name, self._make_callback(conn, resolved), _qos(topic),
                raw=True))
        self._stats_pub = self.create_publisher(
            String, "~/stats", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                          durability=DurabilityPolicy.TRANSIENT_LOCAL))
        if period > 0.0:
            self.create_timer(period, self.publish_stats)
        # wait_for_topics: log one line once each of these topics has a matched publisher, so a
        # launcher can start the motion only when the bag will hold it from its first sample
        wait_for = list(cfg.wait_for_topics)
        by_name = {t.name: sub for t, sub in zip(RECORDED_TOPICS, self._subs)}
        unknown = [t for t in wait_for if t not in by_name]
        if unknown:
            raise ValueError(f"wait_for_topics: {unknown} are not recorded topics")
        self._waiting = [(t, by_name[t]) for t in wait_for]
        self._match_timer = self.create_timer(0.02, self._check_matched) if self._waiting else None
        self.get_logger().info(f"recording {len(self._subs)} topics into {self.bag_path}")

    def _check_matched(self) -> None:
        if all(sub.get_publisher_count() >= 1 for _, sub in self._waiting):
            self.get_logger().info("publishers matched on " + ", ".join(t for t, _ in self._waiting))
            self.destroy_timer(self._match_timer)
            self._match_timer = None

    def _make_callback(self, conn: Connection, topic: str) -> Callable[[bytes], None]:
        write = self._writer.write
        counts = self.counts
        time_ns = time.time_ns

        def on_message(data: bytes) -> None:
            if self._writer is None:  # closed: late callbacks are dropped
                return
            write(conn, time_ns(), data)  # receive time, system clock (ns)
            counts[topic] += 1

        return on_message

    def publish_stats(self) -> None:
        """Publish ``~/stats``: messages written per topic and matched publishers per topic."""
        stats = {
            "bag_path": self.bag_path,
            "counts": dict(self.counts),
            "total": sum(self.counts.values()),
            "publishers": {s.topic_name: self.count_publishers(s.topic_name) for s in self._subs},
        }
        self._stats_pub.publish(String(data=json.dumps(stats, sort_keys=True)))

    def close(self) -> None:
        """Finalize the bag (MCAP summary, metadata.yaml); safe to call twice."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()
            self.get_logger().info(f"closed {self.bag_path}: {sum(self.counts.values())} messages")


#: after SIGINT/SIGTERM: write what the readers still hold until none arrives for QUIET_S, for
#: DRAIN_LIMIT_S at most, then close the bag (the launcher stops the publishers first)
QUIET_S = 0.5
DRAIN_LIMIT_S = 10.0


def _drain(executor: EventsExecutor, node: RunRecorder) -> None:
    """Spin until no message has been written for :data:`QUIET_S` (or :data:`DRAIN_LIMIT_S`)."""
    deadline = time.monotonic() + DRAIN_LIMIT_S
    last_total, last_change = -1, time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        total = sum(node.counts.values())
        now = time.monotonic()
        if total != last_total:
            last_total, last_change = total, now
        elif now - last_change >= QUIET_S:
            return


def main(args: Optional[List[str]] = None) -> int:
    """Record until SIGINT/SIGTERM, then write what the readers still hold and finalize the bag;
    exit 0 after the bag is finalized, 1 if it could not be created."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)  # the context outlives SIGINT
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    try:
        node = RunRecorder()
    except (FileExistsError, OSError, ValueError) as exc:
        print(f"run_recorder: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = EventsExecutor()  # raw single-argument callbacks work; spin() would never return
    executor.add_node(node)
    try:
        while rclpy.ok() and not stop:
            executor.spin_once(timeout_sec=0.1)
        if rclpy.ok():
            _drain(executor, node)
    except ExternalShutdownException:
        pass
    finally:
        node.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
