"""``manager_node``: sequences the waypoints of Table I (node ``waypoint_manager``).

Publishes the set-point on ``joint_reference`` (transient local), and on every joint state the
funnel bound of eq. (61) with its analytic time derivative on ``velocity_bounds`` (4N layout);
switches at ``switch_distance`` (5 mm); publishes the payload (``payload``, Wrench) when
``payload_at`` is reached; logs one line per waypoint.  Scenario time starts at the first joint
state after the simulator's brake is released (``brake`` topic; a robot without that topic can
set ``wait_for_brake_release: false`` and time starts at the first joint state).  When the last
waypoint is reached it publishes the final status on ``manager_status``, writes it as JSON to
``summary_path`` if set, and exits 0 (``keep_running: true`` keeps it alive).
"""

from __future__ import annotations

import json
import math
import time
from typing import Dict, List, Optional

from geometry_msgs.msg import Wrench
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, String

from .node_common import (
    QOS_LATCHED,
    QOS_STREAM,
    InputTopic,
    ParameterError,
    QosIncidents,
    check_joints,
    subscriber_nodes,
    volatile_publisher_events,
    check_positive,
    declare,
    run_node,
)
from .params import MODEL_DEFAULTS, model_from_values
from .waypoints import (
    PAPER_FUNNEL_A_C,
    PAPER_FUNNEL_B_C,
    PAPER_PAYLOAD_FORCE_N,
    PAPER_SWITCH_DISTANCE_M,
    PAPER_WAYPOINTS,
    WaypointSequencer,
    funnel_bound,
    make_waypoints,
)


class WaypointManager(Node):
    """Thin ROS shell around :class:`WaypointSequencer` and the funnel of eq. (61)."""

    def __init__(self) -> None:
        super().__init__("waypoint_manager")
        self.executor_kind = declare(self, "executor", "events", "events or single", True)
        self.stop_requested = False
        self.exit_code = 0
        self.joints = check_joints("joints", declare(self, "joints", ["joint1", "joint2"], "joint names", True), 2)
        names = [str(n) for n in declare(self, "waypoint_names", [w[0] for w in PAPER_WAYPOINTS],
                                         "waypoint names; the first is the start", True)]
        xs = [float(v) for v in declare(self, "waypoints_x", [w[1] for w in PAPER_WAYPOINTS], "x (m), Table I", True)]
        ys = [float(v) for v in declare(self, "waypoints_y", [w[2] for w in PAPER_WAYPOINTS], "y (m), Table I", True)]
        if not (len(names) == len(xs) == len(ys)):
            raise ParameterError(f"parameters 'waypoint_names', 'waypoints_x', 'waypoints_y' must have equal "
                                 f"lengths, got {len(names)}, {len(xs)}, {len(ys)}")
        self.switch_distance = check_positive("switch_distance", declare(
            self, "switch_distance", PAPER_SWITCH_DISTANCE_M, "switch to the next waypoint below this (m)", True))
        self.a_c = check_positive("funnel_a_c", declare(self, "funnel_a_c", PAPER_FUNNEL_A_C, "a_c of eq. (61)", True))
        self.b_c = check_positive("funnel_b_c", declare(self, "funnel_b_c", PAPER_FUNNEL_B_C, "b_c of eq. (61) (deg/s)", True))
        payload_at = str(declare(self, "payload_at", "B", "waypoint where the payload is picked up ('' = none)", True))
        self.payload_force = float(declare(self, "payload_force", PAPER_PAYLOAD_FORCE_N, "F_y (N) of eq. (71)", True))
        if not math.isfinite(self.payload_force):
            raise ParameterError("parameter 'payload_force' must be finite")
        self.keep_running = bool(declare(self, "keep_running", False, "stay alive after the last waypoint", True))
        self.summary_path = str(declare(self, "summary_path", "", "write the final status as JSON here", True))
        self.wait_for_brake = bool(declare(self, "wait_for_brake_release", True, "start the clock at brake release", True))
        self.status_period = check_positive("status_period", declare(
            self, "status_period", 1.0, "period of the progress log line and status message (s)", True))
        values = {k: declare(self, "model." + k, v, f"model {k}, Table II", True) for k, v in MODEL_DEFAULTS.items()}
        try:
            model = model_from_values(values)
            waypoints = make_waypoints(list(zip(names, xs, ys)), model)
            self.seq = WaypointSequencer(waypoints, model, self.switch_distance, payload_at or None)
        except ValueError as exc:
            raise ParameterError(f"waypoint parameters: {exc}") from None
        self._ref_pub = self.create_publisher(JointState, "joint_reference", QOS_LATCHED)
        self._bounds_pub = self.create_publisher(Float64MultiArray, "velocity_bounds", QOS_STREAM,
                                                 event_callbacks=volatile_publisher_events(self.get_logger()))
        self._payload_pub = self.create_publisher(Wrench, "payload", QOS_LATCHED)
        self._status_pub = self.create_publisher(String, "manager_status", QOS_LATCHED)
        incidents = QosIncidents(self.get_logger())  # inputs take publishers of any usual QoS
        InputTopic(self, JointState, "joint_states", self._on_state, incidents=incidents)
        InputTopic(self, Bool, "brake", self._on_brake, latched=True, reliable=True, incidents=incidents)
        self._braked: Optional[bool] = None
        self._t0: Optional[float] = None
        self._t_now = 0.0
        self._max_ratio = [0.0, 0.0]
        self._distance = math.nan
        self._bounds = Float64MultiArray()
        self._idx = None
        self._last_status_t = -math.inf
        # start gate: publish the first set-point (which starts the motion) once joint_reference
        # and velocity_bounds each have min_subscribers (the controller; a recorder too)
        self.min_subscribers = int(declare(self, "min_subscribers", 1,
                                           "start when joint_reference and velocity_bounds have this many subscribing nodes", True))
        self.start_timeout = check_positive("start_timeout", declare(
            self, "start_timeout", 10.0, "start anyway after this long (s), with a warning", True))
        self._started = False
        self._t_created = time.monotonic()
        self._start_timer = self.create_timer(0.02, self._try_start)
        self._publish_status("waiting")
        self.get_logger().info(
            "waypoints: " + ", ".join(f"{w.name} ({w.x:.3f}, {w.y:.3f}) m" for w in waypoints))

    def _try_start(self) -> None:
        ready = (min(self._ref_pub.get_subscription_count(), subscriber_nodes(self, "joint_reference"))
                 >= self.min_subscribers
                 and min(self._bounds_pub.get_subscription_count(), subscriber_nodes(self, "velocity_bounds"))
                 >= self.min_subscribers)
        late = time.monotonic() - self._t_created > self.start_timeout
        if not (ready or late):
            return
        if not ready:
            self.get_logger().warn(f"fewer than {self.min_subscribers} subscribers after {self.start_timeout} s: "
                                   "publishing the set-point anyway")
        self.destroy_timer(self._start_timer)
        self._started = True
        self._publish_reference()

    def _publish_reference(self) -> None:
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(self.joints)
        msg.position = list(self.seq.target.q)
        self._ref_pub.publish(msg)

    def status(self, state: str) -> Dict[str, object]:
        """The status document (also the launch script's summary)."""
        reached = {n: round(t, 4) for n, t in self.seq.reached}
        return {
            "state": state,
            "active": None if self.seq.done else self.seq.target.name,
            "reached": reached,
            "waypoints": [w.name for w in self.seq.waypoints[1:]],
            "distance_m": None if math.isnan(self._distance) else round(self._distance, 5),
            "max_velocity_ratio": [round(r, 5) for r in self._max_ratio],
            "t_s": round(self._t_now, 4),
            "t0_stamp_s": self._t0,  # joint-state stamp (s) at which scenario time starts
            "completed": self.seq.done and max(self._max_ratio) < 1.0,
        }

    def _publish_status(self, state: str) -> Dict[str, object]:
        doc = self.status(state)
        self._status_pub.publish(String(data=json.dumps(doc)))
        return doc

    def _on_brake(self, msg: Bool) -> None:
        self._braked = bool(msg.data)

    def _on_state(self, msg: JointState) -> None:
        if self.seq.done:
            return
        if self._idx is None or len(msg.name) != len(self._idx[1]) or list(msg.name) != self._idx[1]:
            try:
                self._idx = ([list(msg.name).index(j) for j in self.joints], list(msg.name))
            except ValueError:
                self.get_logger().warn(f"joint_states without joints {self.joints}", throttle_duration_sec=1.0)
                self._idx = None
                return
        i = self._idx[0]
        if len(msg.position) != len(msg.name) or len(msg.velocity) != len(msg.name):
            return
        q = (msg.position[i[0]], msg.position[i[1]])
        qd = (msg.velocity[i[0]], msg.velocity[i[1]])
        if not all(math.isfinite(v) for v in q + qd):
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        # the simulator reports effort 0 while braked: the first state with a torque is the start
        # (same stream, so no race with the separate brake topic)
        if self._t0 is None and (not self.wait_for_brake or self._braked is False
                                 or any(e != 0.0 for e in msg.effort)):
            self._t0 = stamp
            self.get_logger().info(f"motion started: moving to {self.seq.target.name}")
            self._publish_status("running")
        if self._t0 is not None:
            t = stamp - self._t0
            self._t_now = t
            target = self.seq.target.q
            for j in (0, 1):  # monitor |qdot_j| / l_j with the active waypoint's bound (eq. 61)
                r = abs(qd[j]) / funnel_bound(target[j], q[j], self.a_c, self.b_c)
                if r > self._max_ratio[j]:
                    self._max_ratio[j] = r
            reached = self.seq.update(t, q)
            self._distance = self.seq.distance_m(q)
            if reached is not None:
                self._on_reached(reached, t)
                if self.seq.done:
                    return
            if t - self._last_status_t >= self.status_period:
                self._last_status_t = t
                doc = self._publish_status("running")
                self.get_logger().info(
                    f"t = {t:6.2f} s  -> {doc['active']}  distance {self._distance * 1e3:7.1f} mm  "
                    f"max |qdot|/l = {self._max_ratio[0]:.3f}, {self._max_ratio[1]:.3f}")
        bounds, rates = self.seq.funnel(q, qd, self.a_c, self.b_c)  # eq. (61), analytic rate
        self._bounds.data = bounds + bounds + rates + rates
        self._bounds_pub.publish(self._bounds)

    def _on_reached(self, name: str, t: float) -> None:
        self.get_logger().info(f"reached {name} at t = {t:.3f} s "
                               f"(max |qdot|/l so far {self._max_ratio[0]:.3f}, {self._max_ratio[1]:.3f})")
        if name == self.seq.payload_at:
            w = Wrench()
            w.force.y = self.payload_force
            self._payload_pub.publish(w)
            self.get_logger().info(f"payload picked up at {name}: F_y = {self.payload_force:.1f} N")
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
