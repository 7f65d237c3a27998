"""``live_view``: a Foxglove WebSocket server that shows a run while it runs.

Forwards ``joint_states``, the torque commands, ``velocity_bounds`` and ``controller_state`` (at
most ``*_rate_hz`` messages per second each), ``/diagnostics``, ``manager_status``, ``sim_status``
and ``robot_description`` (every message) in their ROS encoding: each channel has
``message_encoding`` ``cdr`` and a ``ros2msg`` schema, and carries the serialized bytes of a raw
subscription as they are.  A JSON telemetry channel (:mod:`constrained_smc_ros.formats.live_telemetry`)
gives per joint q, qdot, the bound in force, eta, the active law and the torque.  The URDF is also
the parameter ``/robot_description`` (the Parameters capability) and the meshes it names are
served through the asset handler (:mod:`constrained_smc_ros.formats.urdf_assets`).

It never slows the control loop: it is its own process; its subscriptions are best effort, keep
last 1 (the latched URDF: transient local), so no publisher waits for it; a rate-limited stream is
sampled, a timer taking the newest message every ``1/rate`` s from a reader that keeps only the
newest (the process handles 50 messages per second, not 1000), and only while a client
subscribes to its channel (joint_states and controller_state: or to the telemetry); the server buffers at most
``message_backlog`` messages per client and drops the oldest when a client does not read.

Run: ``python -m constrained_smc_ros.live_view --ros-args -p port:=8765``, then connect Foxglove to
``ws://localhost:8765`` (docs/plots.md).
"""

from __future__ import annotations

import importlib
import json
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional

import foxglove
from foxglove.websocket import Capability
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.formats.cdr import JointStateReader, MalformedMessage, read_float64_multi_array
from constrained_smc_ros.formats.live_telemetry import (
    DESCRIPTION_PARAMETER,
    DESCRIPTION_TOPIC,
    ROS_CHANNELS,
    TELEMETRY_SCHEMA,
    TELEMETRY_SCHEMA_NAME,
    TELEMETRY_TOPIC,
    RateGate,
    ros2msg_schema,
    telemetry,
)
from constrained_smc_ros.formats.urdf_assets import UrdfAssets
from constrained_smc_ros.parameters.live_view import LIVE_VIEW, live_view_config
from constrained_smc_ros.ros.description_publisher import read_urdf
from constrained_smc_ros.ros.params import declare_params
from constrained_smc_ros.ros.qos import QOS_ANY, QOS_LATCHED
from constrained_smc_ros.ros.spin import run_node


@dataclass
class _Stream:
    """A rate-limited stream: its channel, the forwarding function and, while read, its reader."""

    topic: str
    msg_type: type
    rate_hz: float
    channel: foxglove.Channel
    forward: Callable[[bytes], None]
    sub: Optional[object] = None


def _message_class(ros_type: str):
    """The Python class of ``pkg/msg/Name``."""
    pkg, _, name = ros_type.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class _Listener:
    """The server's callbacks: the ``/robot_description`` parameter (the SDK's threads call it)."""

    def __init__(self) -> None:
        self.urdf: Optional[str] = None

    def on_get_parameters(self, client, param_names: List[str], request_id: Optional[str] = None):
        if self.urdf is None or (param_names and DESCRIPTION_PARAMETER not in param_names
                                 and DESCRIPTION_PARAMETER.lstrip("/") not in param_names):
            return []
        return [foxglove.Parameter(DESCRIPTION_PARAMETER, value=self.urdf)]


class LiveView(Node):
    """The WebSocket server and one raw subscription per forwarded topic."""

    def __init__(self) -> None:
        super().__init__("live_view")
        cfg = live_view_config(declare_params(self, LIVE_VIEW.params))
        self._joints = cfg.joints
        self._fox_context = foxglove.Context()
        self._listener = _Listener()
        self._assets = UrdfAssets(cfg.package_roots)
        self._channels: Dict[str, foxglove.Channel] = {}
        self._forwarded: Dict[str, int] = {}
        self._subs = []
        # the rate-limited streams' readers (best effort, keep last 1) belong to a node that is never
        # spun: a timer per rate takes the newest sample; DDS overwrites the others in the reader.
        # A stream is read only while a client subscribes to its channel (or, for joint_states and
        # controller_state, to the telemetry)
        self._sampler = Node(self.get_name() + "_sampler", context=self.context)
        self._streams: List[_Stream] = []
        for topic, ros_type, stream in ROS_CHANNELS:
            rate = cfg.rates_hz[topic] if stream else 0.0
            channel = self._channel(topic, ros_type)
            forward = self._forwarder(topic, channel)
            if rate > 0:
                self._streams.append(_Stream(topic, _message_class(ros_type), rate, channel, forward))
            else:
                self._subs.append(self.create_subscription(_message_class(ros_type), topic, forward, QOS_ANY,
                                                           raw=True))
        self._timers = [self.create_timer(1.0 / rate, lambda r=rate: self._take_newest(r))
                        for rate in sorted({st.rate_hz for st in self._streams})]
        self._timers.append(self.create_timer(0.2, self._read_wanted_streams))
        self._telemetry = foxglove.Channel(
            TELEMETRY_TOPIC, message_encoding="json", context=self._fox_context,
            schema=foxglove.Schema(name=TELEMETRY_SCHEMA_NAME, encoding="jsonschema",
                                   data=json.dumps(TELEMETRY_SCHEMA).encode()))
        self._telemetry_gate = RateGate(cfg.rates_hz["telemetry"])
        self._js_reader = JointStateReader(self._indices)
        self._last_js: Optional[bytes] = None
        self._description: Optional[bytes] = None
        topic, ros_type = DESCRIPTION_TOPIC
        if cfg.urdf_file:
            text, _ = read_urdf(cfg.urdf_file)
            self._channel(topic, ros_type)
            self._set_description(serialize_message(String(data=text)), text)
        else:
            self._channel(topic, ros_type)
            self._subs.append(self.create_subscription(String, topic, self._on_description, QOS_LATCHED, raw=True))
        self._server = foxglove.start_server(
            name="constrained_smc_ros live_view", host=cfg.host, port=cfg.port, context=self._fox_context,
            capabilities=[Capability.Parameters], server_listener=self._listener,
            asset_handler=self._assets, message_backlog_size=cfg.message_backlog)
        # the URDF again every second for a client that subscribed after it arrived (a channel
        # has no latched message)
        self._timer = self.create_timer(1.0, self._relog_description)
        topics = sorted(c.topic() for c in self._channels.values()) + [TELEMETRY_TOPIC]
        self.get_logger().info(f"live view on ws://{cfg.host}:{self._server.port}: {len(topics)} channels "
                               f"({', '.join(topics)}); rates {dict(cfg.rates_hz)} Hz")

    # --- channels ----------------------------------------------------------------------------
    def _channel(self, topic: str, ros_type: str) -> foxglove.Channel:
        name = self.resolve_topic_name(topic)
        channel = foxglove.Channel(name, message_encoding="cdr", context=self._fox_context,
                                   schema=foxglove.Schema(name=ros_type, encoding="ros2msg",
                                                          data=ros2msg_schema(ros_type)))
        self._channels[topic] = channel
        return channel

    def _forwarder(self, topic: str, channel: foxglove.Channel) -> Callable[[bytes], None]:
        """The function that forwards one serialized message of ``topic`` to its channel."""
        on_state = topic == "controller_state"
        on_joints = topic == "joint_states"
        self._forwarded[topic] = 0

        def forward(raw: bytes) -> None:
            if on_joints:
                self._last_js = raw
            if on_state:
                self._on_controller_state(raw)
            if channel.has_sinks():
                channel.log(raw, log_time=time.time_ns())
                self._forwarded[topic] += 1
        return forward

    def _take_newest(self, rate_hz: float) -> None:
        """Take the newest sample of each stream read at ``rate_hz``, if there is one, and forward it."""
        for st in self._streams:
            if st.sub is not None and st.rate_hz == rate_hz:
                with st.sub.handle:
                    taken = st.sub.handle.take_message(st.msg_type, True)
                if taken is not None:
                    st.forward(taken[0])

    def _read_wanted_streams(self) -> None:
        """Create the reader of each stream a client now wants, destroy those nobody wants."""
        telemetry = self._telemetry.has_sinks()
        for st in self._streams:
            want = st.channel.has_sinks() or (telemetry and st.topic in ("joint_states", "controller_state"))
            if want and st.sub is None:
                st.sub = self._sampler.create_subscription(st.msg_type, st.topic, st.forward, QOS_ANY, raw=True)
            elif not want and st.sub is not None:
                self._sampler.destroy_subscription(st.sub)
                st.sub = None

    # --- telemetry ---------------------------------------------------------------------------
    def _indices(self, names) -> List[int]:
        """Where each controlled joint is in a joint state's names (-1: absent)."""
        return [names.index(j) if j in names else -1 for j in self._joints]

    def _on_controller_state(self, raw: bytes) -> None:
        if self._last_js is None or not self._telemetry.has_sinks() or not self._telemetry_gate(time.monotonic()):
            return
        try:
            state, _, _ = read_float64_multi_array(raw)
            js = self._js_reader.read(self._last_js)
        except MalformedMessage:
            return
        idx = js.derived
        pos = [js.position[k] if 0 <= k < len(js.position) else None for k in idx]
        vel = [js.velocity[k] if 0 <= k < len(js.velocity) else None for k in idx]
        record = telemetry(state, len(STATE_FIELDS), self._joints, pos, vel, js.sec + js.nanosec * 1e-9)
        self._telemetry.log(record, log_time=time.time_ns())

    # --- the URDF ----------------------------------------------------------------------------
    def _on_description(self, raw: bytes) -> None:
        self._set_description(raw, deserialize_message(raw, String).data)

    def _set_description(self, raw: bytes, text: str) -> None:
        self._description = raw
        self._listener.urdf = text
        self._assets.set_urdf(text)
        self._channels[DESCRIPTION_TOPIC[0]].log(raw, log_time=time.time_ns())
        server = getattr(self, "_server", None)
        if server is not None:
            server.publish_parameter_values([foxglove.Parameter(DESCRIPTION_PARAMETER, value=text)])
        self.get_logger().info(f"robot_description: {len(text)} characters, {len(self._assets.uris)} meshes")

    def _relog_description(self) -> None:
        channel = self._channels[DESCRIPTION_TOPIC[0]]
        if self._description is not None and channel.has_sinks():
            channel.log(self._description, log_time=time.time_ns())

    def close(self) -> None:
        """Stop the server (clients see the connection close) and drop the sampled readers."""
        self._server.stop()
        if self._sampler is not None:
            self._sampler.destroy_node()
            self._sampler = None

    def on_exit(self) -> None:
        self.close()
        self.get_logger().info(f"live view stopped; messages forwarded {self._forwarded}, "
                               f"meshes served {self._assets.served}")


def main(args: Optional[List[str]] = None) -> int:
    """``ros2 run constrained_smc_ros live_view``."""
    return run_node(LiveView, args)


if __name__ == "__main__":
    raise SystemExit(main())
