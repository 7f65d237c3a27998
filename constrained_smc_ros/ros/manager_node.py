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
false``: the analytic rate on every accepted joint state); each message's ``layout.data_offset`` is the tag of the joint state it was computed from
(low 32 bits of its stamp in us, as the controller's commands carry it); publishes the payload
(``payload``, Wrench, latched) when its waypoint is reached; logs one line per waypoint.
``joint_states`` may carry other joints too; a message in which a controlled joint is missing,
named twice, or has a non-finite position or velocity is rejected (counted in the status, one
WARN per second at most).  Scenario time starts at the first joint state after the simulator's
brake is released (``brake`` topic; a robot without that topic can set
``wait_for_brake_release: false`` and time starts at the first joint state).  When the last
waypoint is reached it publishes the final status on ``manager_status``, writes it as JSON to
``summary_path`` if set, and exits 0 (``keep_running: true`` keeps it alive).

Status document (``manager_status`` and the summary), units s, m, rad, rad/s, N m:
``state`` (waiting, running, done), ``active``, ``reached`` ({name: t}), ``waypoints`` (the
goals), ``distance_m`` (Cartesian; None in joint space), ``distance_rad`` (joint space; None in
Cartesian), ``max_velocity_ratio`` (per joint, max |qdot_j| / l_j, with l_j lowered to
``velocity_limits`` where given), ``max_velocity_ratio_by_joint``, ``peak_velocity_rad_s``,
``peak_torque_nm`` (per joint, max |effort_j| of the joint states since the start; None before an
effort is seen), ``t_s``, ``t0_stamp_s``, ``completed``, ``joints``, ``waypoint_space``
(cartesian or joint), ``waypoints_file``, ``payload_at``, ``payload_link``,
``velocity_limits_rad_s``, ``rejected_joint_states``, ``simulator``: the newest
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
from typing import Dict, List, Optional, Sequence, Tuple

from geometry_msgs.msg import Wrench
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, String

from constrained_smc_ros.ros.node_common import (
    QOS_LATCHED,
    QOS_STREAM,
    InputTopic,
    ParameterError,
    QosIncidents,
    check_joints,
    subscriber_nodes,
    volatile_publisher_events,
    check_non_negative,
    check_positive,
    declare,
    run_node,
)
from constrained_smc_ros.core.bound_sender import FunnelStream, SendOnDeltaParams
from constrained_smc_ros.formats.cdr import JointState as CdrJointState
from constrained_smc_ros.formats.cdr import JointStateReader, MalformedMessage
from constrained_smc_ros.parameters.shared import MODEL_DEFAULTS, model_from_values
from constrained_smc_ros.core.joint_names import joint_indices
from constrained_smc_ros.core.paper import (
    PAPER_FUNNEL_A_C,
    PAPER_FUNNEL_B_C,
    PAPER_PAYLOAD_FORCE_N,
    PAPER_SWITCH_DISTANCE_M,
    PAPER_WAYPOINTS,
)
from constrained_smc_ros.core.sequencers import JointSpaceSequencer, Sequencer, WaypointSequencer, make_waypoints
from constrained_smc_ros.formats.waypoint_file import load_joint_waypoints

PAPER_JOINTS = ["joint1", "joint2"]


def _declare_optional(node: Node, name: str, kind: Optional[Parameter.Type], description: str) -> Optional[list]:
    """Declare a read-only array parameter without a default; its value, or None if not given.
    ``kind`` None: any type (integers as well as floats), checked by the caller."""
    descriptor = ParameterDescriptor(description=description, read_only=True, dynamic_typing=kind is None)
    node.declare_parameter(name, kind, descriptor)
    try:
        value = node.get_parameter(name).value
    except ParameterUninitializedException:
        return None
    return None if value is None else list(value)


class WaypointManager(Node):
    """Thin ROS shell around a :class:`~constrained_smc_ros.core.sequencers.Sequencer` and the funnel of eq. (61)."""

    def __init__(self) -> None:
        super().__init__("waypoint_manager")
        self.executor_kind = declare(self, "executor", "events", "events or single", True)
        self.stop_requested = False
        self.exit_code = 0
        joints_param = _declare_optional(self, "joints", Parameter.Type.STRING_ARRAY,
                                         "controlled joint names, in command order (default: joint1, joint2; "
                                         "with waypoints_file: the file's joints)")
        self.waypoints_file = str(declare(self, "waypoints_file", "",
                                          "joint-space waypoint file (YAML); '' = the paper's Table I", True))
        self.joints: List[str]  # the controlled joints, in command order
        self.seq: Sequencer
        self.joints, self.seq = (self._file_sequencer(joints_param) if self.waypoints_file
                                 else self._paper_sequencer(joints_param))
        n = len(self.joints)
        limits = _declare_optional(self, "velocity_limits", None,
                                   "per joint (rad/s), e.g. the URDF's <limit velocity>; the velocity ratio is "
                                   "taken against min(l_j, limit_j); 0 = none for that joint")
        self.velocity_limits = self._check_limits(limits, n)
        self.keep_running = bool(declare(self, "keep_running", False, "stay alive after the last waypoint", True))
        self.summary_path = str(declare(self, "summary_path", "", "write the final status as JSON here", True))
        self.wait_for_brake = bool(declare(self, "wait_for_brake_release", True, "start the clock at brake release", True))
        self.status_period = check_positive("status_period", declare(
            self, "status_period", 1.0, "period of the progress log line and status message (s)", True))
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
        self._sim_status: Optional[Dict[str, object]] = None
        self._braked: Optional[bool] = None
        self._t0: Optional[float] = None
        self._t_now = 0.0
        self._max_ratio = [0.0] * n
        self._peak_velocity = [0.0] * n
        self._peak_torque: Optional[List[float]] = None
        self._distance = math.nan
        self._bounds = Float64MultiArray()
        self._funnel = self._funnel_stream()
        self._last_state: Optional[Tuple[Tuple[int, int], List[float], List[float]]] = None  # stamp, q, qdot
        self._sent_at_start = 0  # bound messages sent before the scenario's time started
        self._wall_t0 = math.nan  # monotonic wall time (s) at which it started
        self.rejected_states = 0
        self._reject_logged = -math.inf
        self._last_status_t = -math.inf
        # start gate: publish the first set-point (which starts the motion) once joint_reference
        # and velocity_bounds each have min_subscribers (the controller; a recorder too)
        self.min_subscribers = int(declare(self, "min_subscribers", 1,
                                           "start when joint_reference and velocity_bounds have this many subscribing nodes", True))
        self.start_timeout = check_positive("start_timeout", declare(
            self, "start_timeout", 10.0, "start anyway after this long (s), with a warning", True))
        self._started = False
        self._state_seen = False  # a valid joint state has arrived (part of the start gate)
        self._t_created = time.monotonic()
        self._start_timer = self.create_timer(0.02, self._try_start)
        self._publish_status("waiting")
        self.get_logger().info("waypoints: " + self.seq.describe())
        payload = self.seq.payload
        if payload is not None and payload.link is not None:
            self.get_logger().info(f"payload at {payload.at}: {payload.mass_kg:g} kg at link {payload.link}")

    # -- configuration ------------------------------------------------------------------------
    def _paper_sequencer(self, joints_param: Optional[List[str]]) -> Tuple[List[str], Sequencer]:
        """The joints and Table I from the parameters (the default)."""
        joints = check_joints("joints", PAPER_JOINTS if joints_param is None else joints_param, 2)
        names = [str(n) for n in declare(self, "waypoint_names", [w[0] for w in PAPER_WAYPOINTS],
                                         "waypoint names; the first is the start", True)]
        xs = [float(v) for v in declare(self, "waypoints_x", [w[1] for w in PAPER_WAYPOINTS], "x (m), Table I", True)]
        ys = [float(v) for v in declare(self, "waypoints_y", [w[2] for w in PAPER_WAYPOINTS], "y (m), Table I", True)]
        if not (len(names) == len(xs) == len(ys)):
            raise ParameterError(f"parameters 'waypoint_names', 'waypoints_x', 'waypoints_y' must have equal "
                                 f"lengths, got {len(names)}, {len(xs)}, {len(ys)}")
        switch_distance = check_positive("switch_distance", declare(
            self, "switch_distance", PAPER_SWITCH_DISTANCE_M, "switch to the next waypoint below this (m)", True))
        a_c = check_positive("funnel_a_c", declare(self, "funnel_a_c", PAPER_FUNNEL_A_C, "a_c of eq. (61)", True))
        b_c = check_positive("funnel_b_c", declare(self, "funnel_b_c", PAPER_FUNNEL_B_C, "b_c of eq. (61) (deg/s)", True))
        payload_at = str(declare(self, "payload_at", "B", "waypoint where the payload is picked up ('' = none)", True))
        payload_force = float(declare(self, "payload_force", PAPER_PAYLOAD_FORCE_N, "F_y (N) of eq. (71)", True))
        if not math.isfinite(payload_force):
            raise ParameterError("parameter 'payload_force' must be finite")
        values = {k: declare(self, "model." + k, v, f"model {k}, Table II", True) for k, v in MODEL_DEFAULTS.items()}
        try:
            model = model_from_values(values)
            waypoints = make_waypoints(list(zip(names, xs, ys)), model)
            return joints, WaypointSequencer(waypoints, model, switch_distance, payload_at or None,
                                             funnel_a_c=a_c, funnel_b_c=b_c, payload_force_n=payload_force)
        except ValueError as exc:
            raise ParameterError(f"waypoint parameters: {exc}") from None

    def _file_sequencer(self, joints_param: Optional[List[str]]) -> Tuple[List[str], Sequencer]:
        """Joint-space waypoints from ``waypoints_file``; its joints are the controlled ones."""
        try:
            seq = JointSpaceSequencer(load_joint_waypoints(self.waypoints_file))
        except ValueError as exc:
            raise ParameterError(f"parameter 'waypoints_file': {exc}") from None
        if joints_param is not None and list(joints_param) != list(seq.joints):
            raise ParameterError(f"parameter 'joints' {list(joints_param)} differs from the joints "
                                 f"{list(seq.joints)} of waypoints_file {self.waypoints_file!r}")
        return list(seq.joints), seq

    def _funnel_stream(self) -> FunnelStream:
        """The ``velocity_bounds`` stream from the ``bounds_*`` parameters."""
        on = bool(declare(self, "bounds_send_on_delta", True,
                          "publish velocity_bounds only when the controller's view of the funnel needs it "
                          "(false: on every joint state)", True))
        d = SendOnDeltaParams()
        heartbeat = check_positive("bounds_heartbeat_s", declare(
            self, "bounds_heartbeat_s", d.heartbeat_s,
            "longest time between velocity_bounds messages (s); keep it well below the controller's "
            "velocity_bounds_timeout", True))
        tolerance = check_positive("bounds_tolerance_rad_s", declare(
            self, "bounds_tolerance_rad_s", d.tolerance_rad_s,
            "send when the controller's view of the funnel is this far below it (rad/s)", True))
        latency = check_non_negative("bounds_latency_s", declare(
            self, "bounds_latency_s", d.latency_s,
            "largest advance of the joint-state stamps between the state a bound message is computed "
            "from and its reception by the controller (s)", True))
        try:
            params = SendOnDeltaParams(heartbeat, tolerance, latency)
        except ValueError as exc:
            raise ParameterError(f"parameters 'bounds_*': {exc}") from None
        return FunnelStream(self.seq, params, enabled=on)

    @staticmethod
    def _check_limits(limits: Optional[Sequence[float]], n: int) -> Optional[List[float]]:
        """``velocity_limits``: None, or n values >= 0 (0 = no limit, stored as inf)."""
        if not limits:
            return None
        try:
            values = [float(v) for v in limits]
        except (TypeError, ValueError):
            raise ParameterError(f"parameter 'velocity_limits' must be numbers, got {limits!r}") from None
        if len(values) != n or not all(math.isfinite(v) and v >= 0.0 for v in values):
            raise ParameterError(f"parameter 'velocity_limits' must be {n} numbers >= 0 (rad/s, 0 = none), "
                                 f"got {values}")
        return [v if v > 0.0 else math.inf for v in values]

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
        reached = {n: round(t, 4) for n, t in self.seq.reached}
        distance = None if math.isnan(self._distance) else round(self._distance, 5)
        cartesian = self.seq.distance_unit == "m"
        ratios = [round(r, 5) for r in self._max_ratio]
        payload = self.seq.payload
        return {
            "state": state,
            "active": None if self.seq.done else self.seq.target.name,
            "reached": reached,
            "waypoints": [w.name for w in self.seq.waypoints[1:]],
            "distance_m": distance if cartesian else None,
            "max_velocity_ratio": ratios,
            "t_s": round(self._t_now, 4),
            "t0_stamp_s": self._t0,  # joint-state stamp (s) at which scenario time starts
            "completed": self.seq.done and max(self._max_ratio) < 1.0,
            "joints": list(self.joints),
            "waypoint_space": "cartesian" if cartesian else "joint",
            "waypoints_file": self.waypoints_file or None,
            "distance_rad": None if cartesian else distance,
            "max_velocity_ratio_by_joint": dict(zip(self.joints, ratios)),
            "peak_velocity_rad_s": [round(v, 5) for v in self._peak_velocity],
            "peak_torque_nm": None if self._peak_torque is None else [round(v, 4) for v in self._peak_torque],
            "velocity_limits_rad_s": (None if self.velocity_limits is None else
                                      [v if math.isfinite(v) else None for v in self.velocity_limits]),
            "payload_at": None if payload is None else payload.at,
            "payload_link": None if payload is None else payload.link,
            "rejected_joint_states": self.rejected_states,
            "simulator": self._sim_status,
            "velocity_bounds_sent": dict(self._funnel.sent),
            "velocity_bounds_per_s": self._bounds_per_s(),
        }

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

    def _ratios_text(self) -> str:
        return ", ".join(f"{r:.3f}" for r in self._max_ratio)

    # -- inputs -------------------------------------------------------------------------------
    def _on_brake(self, msg: Bool) -> None:
        self._braked = bool(msg.data)

    def _on_sim_status(self, msg: String) -> None:
        try:
            doc = json.loads(msg.data)
        except ValueError:
            doc = None
        if not isinstance(doc, dict):
            self.get_logger().warn("ignored sim_status: not a JSON object", throttle_duration_sec=10.0)
            return
        self._sim_status = doc

    def _reject(self, why: str) -> None:
        """Count a rejected joint state; one WARN per second at most."""
        self.rejected_states += 1
        now = time.monotonic()
        if now - self._reject_logged >= 1.0:
            self._reject_logged = now
            self.get_logger().warn(f"rejected joint_states: {why} ({self.rejected_states} so far)")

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
            self._check_start(q)
            self._publish_status("running")
        if self._t0 is not None:
            t = stamp - self._t0
            self._t_now = t
            self._monitor(q, qd, eff)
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
                    f"max |qdot|/l = {self._ratios_text()}")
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

    def _monitor(self, q: Sequence[float], qd: Sequence[float], eff: Optional[Sequence[float]]) -> None:
        """|qdot_j| / l_j with the active waypoint's bound (eq. 61), lowered to the joint's
        velocity limit where given; peak |qdot_j| and peak |effort_j|."""
        bounds = self.seq.bounds(q)
        lim = self.velocity_limits
        for j, v in enumerate(qd):
            a = abs(v)
            r = a / (bounds[j] if lim is None else min(bounds[j], lim[j]))
            if r > self._max_ratio[j]:
                self._max_ratio[j] = r
            if a > self._peak_velocity[j]:
                self._peak_velocity[j] = a
        if eff is not None and all(math.isfinite(e) for e in eff):
            if self._peak_torque is None:
                self._peak_torque = [0.0] * len(eff)
            for j, e in enumerate(eff):
                if abs(e) > self._peak_torque[j]:
                    self._peak_torque[j] = abs(e)

    def _check_start(self, q: Sequence[float]) -> None:
        """WARN if the robot does not start where the waypoints start (the file's ``start``)."""
        start = self.seq.waypoints[0].q
        errors = [abs(a - b) for a, b in zip(start, q)]
        worst = max(range(len(errors)), key=errors.__getitem__)
        if errors[worst] > 0.05:
            self.get_logger().warn(
                f"the robot starts {errors[worst]:.3f} rad from the start waypoint at joint {self.joints[worst]}: "
                "is the simulator's initial position the waypoints' start?")

    def _on_reached(self, name: str, t: float) -> None:
        self.get_logger().info(f"reached {name} at t = {t:.3f} s (max |qdot|/l so far {self._ratios_text()})")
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
