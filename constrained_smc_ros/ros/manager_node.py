"""``manager_node``: sequences the waypoints (node ``waypoint_manager``).

Two waypoint sources, one behaviour (:class:`~constrained_smc_ros.core.sequencers.Sequencer`):

* ``waypoints_file`` empty (the default): the paper's Table I, Cartesian waypoints of the two-link
  arm (``waypoint_names``, ``waypoints_x``, ``waypoints_y``, ``model.*``), switching at
  ``switch_distance`` (5 mm), the funnel ``funnel_a_c``/``funnel_b_c`` and the payload
  ``payload_force`` (``F_y``, N) at ``payload_at``; ``joints`` must name two joints.
* ``waypoints_file`` a YAML file (format: :data:`~constrained_smc_ros.formats.waypoint_file.WAYPOINT_FILE_FORMAT`):
  joint-space waypoints of any arm, switching when ``max_j |w_j - q_j| < tolerance_rad``, the file's
  funnel, and its payload (a weight in the world frame at a named link).  The controlled joints
  are the file's; ``joints``, if given, must equal them.  The Table I parameters are ignored.

Publishes the set-point on ``joint_reference`` (transient local, the controlled joints in command
order), and the funnel bound of eq. (61) with a rate on ``velocity_bounds`` (4N layout: upper,
lower, their rates) when the controller's view of it needs it
(:class:`~constrained_smc_ros.core.bound_sender.FunnelStream`: right before the first set-point, on a
new waypoint, before the view could rise above the funnel, when it falls
``bounds_tolerance_rad_s`` below it, and every ``bounds_heartbeat_s``; ``bounds_send_on_delta:
false``: the analytic rate on every accepted joint state); each message's ``layout.data_offset``
is the tag of the joint state it was computed from (low 32 bits of its stamp in us, as the
controller's commands carry it); publishes the payload
(``payload``, Wrench, latched) when its waypoint is reached; logs one line per waypoint.
``joint_states`` may carry other joints too; a message in which a controlled joint is missing,
named twice, or has a non-finite position or velocity is rejected (counted in the status, one
WARN per second at most).  Scenario time starts at the first joint state after the simulator's
brake is released (``brake`` topic; a robot without that topic can set
``wait_for_brake_release: false`` and time starts at the first joint state).  When the last
waypoint is reached it publishes the final status on ``manager_status``, writes it as JSON to
``summary_path`` if set, and exits 0 (``keep_running: true`` keeps it alive).

Parameters: docs/parameters.md (spec: :mod:`constrained_smc_ros.parameters.manager`).

Status document (``manager_status`` and the summary,
:func:`~constrained_smc_ros.core.run_monitor.status_document`), units s, m, rad, rad/s, N m:
``state`` (waiting, running, done), ``active``, ``reached`` ({name: t}), ``waypoints`` (the
goals), ``distance_m`` (Cartesian; None in joint space), ``distance_rad`` (joint space; None in
Cartesian), ``max_velocity_ratio`` (per joint, max |qdot_j| / l_j, with l_j lowered to
``velocity_limits`` where given), ``max_velocity_ratio_by_joint``, ``peak_velocity_rad_s``,
``peak_torque_nm`` (per joint, max |effort_j| of the joint states since the start; None before an
effort is seen), ``t_s``, ``t0_stamp_s``, ``completed``, ``joints``, ``waypoint_space``
(cartesian or joint), ``waypoints_file``, ``payload_at``, ``payload_link``,
``velocity_limits_rad_s``, ``min_position_margin_rad`` (per joint, None without position ranges),
``rejected_joint_states``, ``separation`` (the separation monitor's newest ``separation_status``:
docs/separation.md; None without one), ``simulator``: the newest
``sim_status`` of the simulator (its sync mode, fieldbus delays, ``real_time_factor`` and
``paused_s`` since its first command, command expiries: :meth:`sim_node.drive.drive.Drive.stats`;
published every 0.1 s, so at most that old; None without a simulator that publishes it);
``velocity_bounds_sent`` ({reason: messages} since the node started, reasons of
:data:`~constrained_smc_ros.core.bound_sender.REASONS`), ``velocity_bounds_per_s`` (messages per second
of wall time since the motion started; None before).
"""

from __future__ import annotations

import json
import math
import time
from typing import Dict, List, Optional, Tuple

from geometry_msgs.msg import Wrench
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, String

from constrained_smc_ros.core.bound_sender import FunnelStream
from constrained_smc_ros.core.joint_names import joint_indices
from constrained_smc_ros.core.run_monitor import RunMonitor, start_offset, status_document
from constrained_smc_ros.core.sequencers import Sequencer
from constrained_smc_ros.formats.cdr import JointState as CdrJointState
from constrained_smc_ros.formats.cdr import JointStateReader, MalformedMessage
from constrained_smc_ros.parameters.manager import (
    MANAGER,
    PAPER,
    check_velocity_limits,
    manager_config,
    manager_position_range,
    manager_sequencer,
)
from constrained_smc_ros.ros.inputs import InputTopic, Rejections, subscriber_nodes
from constrained_smc_ros.ros.params import declare_params
from constrained_smc_ros.ros.qos import QOS_LATCHED, QOS_STREAM, QosIncidents, volatile_publisher_events
from constrained_smc_ros.ros.spin import run_node


class WaypointManager(Node):
    """Thin ROS shell around a :class:`~constrained_smc_ros.core.sequencers.Sequencer` and the funnel of eq. (61)."""

    def __init__(self) -> None:
        super().__init__("waypoint_manager")
        values = declare_params(self, MANAGER.select())
        if not values["waypoints_file"]:  # the paper's Table I
            values.update(declare_params(self, MANAGER.select(PAPER)))
        cfg = manager_config(values)
        self.cfg = cfg
        self.executor_kind = cfg.executor
        self.stop_requested = False
        self.exit_code = 0
        self.waypoints_file = cfg.waypoints_file
        self.joints: List[str]  # the controlled joints, in command order
        self.seq: Sequencer
        self.joints, self.seq = manager_sequencer(cfg)
        n = len(self.joints)
        self.velocity_limits = check_velocity_limits(cfg.velocity_limits, n)
        self.keep_running = cfg.keep_running
        self.summary_path = cfg.summary_path
        self.wait_for_brake = cfg.wait_for_brake
        self.status_period = cfg.status_period
        self._ref_pub = self.create_publisher(JointState, "joint_reference", QOS_LATCHED)
        self._bounds_pub = self.create_publisher(Float64MultiArray, "velocity_bounds", QOS_STREAM,
                                                 event_callbacks=volatile_publisher_events(self.get_logger()))
        self._payload_pub = self.create_publisher(Wrench, "payload", QOS_LATCHED)
        self._status_pub = self.create_publisher(String, "manager_status", QOS_LATCHED)
        incidents = QosIncidents(self.get_logger())  # inputs take publishers of any usual QoS
        # the 1 kHz stream read from its bytes (cdr.py)
        self._state_reader = JointStateReader(derive=self._indices)
        InputTopic(self, JointState, "joint_states", self._on_state, raw=True, incidents=incidents)
        InputTopic(self, Bool, "brake", self._on_brake, latched=True, reliable=True, incidents=incidents)
        InputTopic(self, String, "sim_status", self._on_sim_status, latched=True, reliable=True, incidents=incidents)
        InputTopic(self, String, "separation_status", self._on_separation_status, latched=True, reliable=True,
                   incidents=incidents)
        self._separation: Optional[Dict[str, object]] = None
        self._sim_status: Optional[Dict[str, object]] = None
        self._braked: Optional[bool] = None
        self._t0: Optional[float] = None
        self._t_now = 0.0
        self.monitor = RunMonitor(n, self.velocity_limits)
        position_range = manager_position_range(cfg, self.joints, self.seq)  # goals checked at load
        if position_range is not None:
            self.monitor.watch_positions(position_range)
        self._distance = math.nan
        self._bounds = Float64MultiArray()
        self._funnel = FunnelStream(self.seq, cfg.send, enabled=cfg.send_on_delta)
        self._last_state: Optional[Tuple[Tuple[int, int], List[float], List[float]]] = None  # stamp, q, qdot
        self._sent_at_start = 0  # bound messages sent before the scenario's time started
        self._wall_t0 = math.nan  # monotonic wall time (s) at which it started
        self._rejections = Rejections(self.get_logger(), ("joint_states",))
        self._last_status_t = -math.inf
        # start gate: publish the first set-point (which starts the motion) once joint_reference
        # and velocity_bounds each have min_subscribers (the controller; a recorder too)
        self.min_subscribers = cfg.min_subscribers
        self.start_timeout = cfg.start_timeout
        self._started = False
        self._state_seen = False  # a valid joint state has arrived (part of the start gate)
        self._t_created = time.monotonic()
        self._start_timer = self.create_timer(0.02, self._try_start)
        self._publish_status("waiting")
        self.get_logger().info("waypoints: " + self.seq.describe())
        payload = self.seq.payload
        if payload is not None and payload.link is not None:
            self.get_logger().info(f"payload at {payload.at}: {payload.mass_kg:g} kg at link {payload.link}")

    @property
    def rejected_states(self) -> int:
        """Rejected joint states so far."""
        return self._rejections.counts["joint_states"]

    # -- start --------------------------------------------------------------------------------
    def _try_start(self) -> None:
        ready = (min(self._ref_pub.get_subscription_count(), subscriber_nodes(self, "joint_reference"))
                 >= self.min_subscribers
                 and min(self._bounds_pub.get_subscription_count(), subscriber_nodes(self, "velocity_bounds"))
                 >= self.min_subscribers
                 # the robot's states reach this node: the motion's first state is monitored (and
                 # starts the clock), not whichever state discovery lets through first
                 and self._state_seen)
        late = time.monotonic() - self._t_created > self.start_timeout
        if not (ready or late):
            return
        if not ready:
            self.get_logger().warn(f"fewer than {self.min_subscribers} subscribers or no joint state after "
                                   f"{self.start_timeout} s: publishing the set-point anyway")
        self.destroy_timer(self._start_timer)
        self._started = True
        if self._last_state is not None:  # the bound first: the controller must not start on its fallback
            self._publish_bounds(*self._last_state, force="start")
        self._publish_reference()

    def _publish_reference(self) -> None:
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(self.joints)
        msg.position = [float(v) for v in self.seq.target.q]
        self._ref_pub.publish(msg)

    # -- status -------------------------------------------------------------------------------
    def status(self, state: str) -> Dict[str, object]:
        """The status document (also the launch script's summary); keys in the module docstring."""
        return status_document(state, self.seq, self.monitor, joints=self.joints, distance=self._distance,
                               t_s=self._t_now, t0_stamp_s=self._t0, waypoints_file=self.waypoints_file,
                               rejected=self.rejected_states, simulator=self._sim_status,
                               bounds_sent=self._funnel.sent, bounds_per_s=self._bounds_per_s(),
                               separation=self._separation)

    def _bounds_per_s(self) -> Optional[float]:
        """``velocity_bounds`` messages per second of wall time since the motion started."""
        wall = time.monotonic() - self._wall_t0
        if not wall > 0.0:  # not started (nan)
            return None
        return round((self._funnel.sender.total - self._sent_at_start) / wall, 2)

    def _publish_status(self, state: str) -> Dict[str, object]:
        doc = self.status(state)
        self._status_pub.publish(String(data=json.dumps(doc)))
        return doc

    # -- inputs -------------------------------------------------------------------------------
    def _on_brake(self, msg: Bool) -> None:
        self._braked = bool(msg.data)

    def _json_object(self, topic: str, msg: String) -> Optional[Dict[str, object]]:
        """A status topic's JSON object, or None (WARNed) when it is not one."""
        try:
            doc = json.loads(msg.data)
        except ValueError:
            doc = None
        if not isinstance(doc, dict):
            self.get_logger().warn(f"ignored {topic}: not a JSON object", throttle_duration_sec=10.0)
            return None
        return doc

    def _on_separation_status(self, msg: String) -> None:
        """The separation monitor's figures (docs/separation.md), carried in the summary."""
        self._separation = self._json_object("separation_status", msg) or self._separation

    def _on_sim_status(self, msg: String) -> None:
        self._sim_status = self._json_object("sim_status", msg) or self._sim_status

    def _reject(self, why: str) -> None:
        """Count a rejected joint state; one WARN per second at most."""
        self._rejections("joint_states", why)

    def _indices(self, names: Tuple[str, ...]) -> "Tuple[int, ...] | str":
        """Where each controlled joint is in a message's names, or why it cannot be used."""
        try:
            return joint_indices(names, self.joints)
        except ValueError as exc:
            return f"{exc} (joints {list(self.joints)}, message names {list(names)})"

    def _select(self, msg: CdrJointState) -> Optional[Tuple[List[float], List[float], Optional[List[float]]]]:
        """The controlled joints' positions, velocities and efforts (None if the message has
        none for every joint) in ``joints`` order; None (and counted) if the message is rejected."""
        key = msg.name
        idx = msg.derived  # self._indices(msg.name), cached per name list
        if isinstance(idx, str):
            self._reject(idx)
            return None
        n = len(key)
        if len(msg.position) != n or len(msg.velocity) != n:
            self._reject(f"{n} names but {len(msg.position)} positions, {len(msg.velocity)} velocities")
            return None
        q = [float(msg.position[i]) for i in idx]
        qd = [float(msg.velocity[i]) for i in idx]
        if not all(math.isfinite(v) for v in q) or not all(math.isfinite(v) for v in qd):
            self._reject("non-finite position or velocity of a controlled joint")
            return None
        eff = [float(msg.effort[i]) for i in idx] if len(msg.effort) == n else None
        return q, qd, eff

    def _on_state(self, raw: bytes) -> None:
        if self.seq.done:
            return
        try:
            msg = self._state_reader.read(raw)
        except MalformedMessage as exc:
            return self._reject(str(exc))
        sel = self._select(msg)
        if sel is None:
            return
        q, qd, eff = sel
        self._state_seen = True
        sec, nanosec = msg.sec, msg.nanosec
        stamp = sec + 1e-9 * nanosec
        # the simulator reports effort 0 while braked: the first state with a torque is the start
        # (same stream, so no race with the separate brake topic)
        if self._t0 is None and (not self.wait_for_brake or self._braked is False
                                 or any(e != 0.0 for e in msg.effort)):
            self._t0 = stamp
            self._sent_at_start = self._funnel.sender.total
            self._wall_t0 = time.monotonic()
            self.get_logger().info(f"motion started: moving to {self.seq.target.name}")
            warning = start_offset(self.seq.waypoints[0].q, q, self.joints)
            if warning:
                self.get_logger().warn(warning)
            self._publish_status("running")
        if self._t0 is not None:
            t = stamp - self._t0
            self._t_now = t
            self.monitor.update(self.seq.bounds(q), qd, eff)
            self.monitor.update_positions(q)
            reached = self.seq.update(t, q)
            self._distance = self.seq.distance(q)
            if reached is not None:
                self._on_reached(reached, t)
                if self.seq.done:
                    return
            if t - self._last_status_t >= self.status_period:
                self._last_status_t = t
                doc = self._publish_status("running")
                self.get_logger().info(
                    f"t = {t:6.2f} s  -> {doc['active']}  distance {self.seq.distance_text(self._distance)}  "
                    f"max |qdot|/l = {self.monitor.ratios_text()}")
        self._last_state = ((sec, nanosec), q, qd)
        self._publish_bounds((sec, nanosec), q, qd)

    def _publish_bounds(self, stamp: Tuple[int, int], q: List[float], qd: List[float],
                        force: Optional[str] = None) -> None:
        """The funnel of eq. (61) for this joint state (its stamp: sec, nanosec) on
        ``velocity_bounds``, if the controller's view needs it (or ``force``), tagged with the state."""
        sec, nanosec = stamp
        data = self._funnel.on_state(sec + 1e-9 * nanosec, time.monotonic(), q, qd, force)
        if data is not None:
            self._bounds.data = data
            self._bounds.layout.data_offset = ((sec * 1_000_000 + nanosec // 1000) & 0xFFFFFFFF) or 1
            self._bounds_pub.publish(self._bounds)

    def _on_reached(self, name: str, t: float) -> None:
        self.get_logger().info(f"reached {name} at t = {t:.3f} s (max |qdot|/l so far {self.monitor.ratios_text()})")
        payload = self.seq.payload
        if payload is not None and name == payload.at:
            w = Wrench()
            w.force.x, w.force.y, w.force.z = (float(f) for f in payload.force_n)
            self._payload_pub.publish(w)
            if payload.link is None:
                self.get_logger().info(f"payload picked up at {name}: F_y = {payload.force_n[1]:.1f} N")
            else:
                self.get_logger().info(
                    f"payload picked up at {name}: {payload.mass_kg:g} kg at link {payload.link}, force "
                    f"({payload.force_n[0]:g}, {payload.force_n[1]:g}, {payload.force_n[2]:g}) N in the world frame")
        if self.seq.done:
            doc = self._publish_status("done")
            self.get_logger().info("scenario complete: " + json.dumps(doc))
            if self.summary_path:
                with open(self.summary_path, "w") as f:
                    json.dump(doc, f, indent=2)
            self._status_pub.wait_for_all_acked(Duration(seconds=1.0))
            if not self.keep_running:
                self.stop_requested = True
        else:
            self._publish_reference()
            self._publish_status("running")


def main(args: Optional[List[str]] = None) -> int:
    """``ros2 run constrained_smc_ros manager_node``."""
    return run_node(WaypointManager, args)


if __name__ == "__main__":
    raise SystemExit(main())
