"""``sim_node``: the true two-link plant in real time, as a ROS 2 node (``two_link_sim``).

Integrates eq. (58) with friction (67) and payload (71) by RK4 substeps of ``plant_step``
(<= 0.1 ms) against the wall clock, applies the newest ``effort_controller/commands`` with a
zero-order hold, and publishes ``joint_states`` (position, velocity, effort = applied torque,
stamped) at ``publish_rate_hz``.  Until the first command, and whenever no command arrived for
``command_timeout``, the holding brake of :mod:`sim_node.plant` is engaged (state on ``brake``).
A ``payload`` Wrench sets ``F_y`` = ``force.y`` (N).

Stalls (a non-real-time OS, a shared machine): when this process was not scheduled for longer
than ``max_catch_up`` the simulator integrates only ``max_catch_up``; and it never holds one
command for more than ``max_command_hold`` of simulated time: if the controller is late, the
simulated world waits for it (soft lock-step, like a fieldbus that expects a command every
cycle).  Both pauses are counted in ``dropped_time``.  A controller that is gone for
``command_timeout`` (wall clock) engages the brake, and the braked world runs on.  Joint
states are stamped ``start time + simulated time`` (ROS clock at start-up): in step with the
system clock, lagging it by the dropped time, so that durations computed from stamps are
simulated durations.
"""

from __future__ import annotations

import math
import time
from typing import Dict, List, Optional

from geometry_msgs.msg import Wrench
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from constrained_smc_ros.node_common import (
    QOS_LATCHED,
    QOS_STREAM,
    InputTopic,
    ParameterError,
    QosIncidents,
    check_array,
    check_joints,
    check_non_negative,
    check_positive,
    declare,
    run_node,
)
from constrained_smc_ros.params import MODEL_DEFAULTS, model_from_values
from constrained_smc_ros.waypoints import PAPER_WAYPOINTS, make_waypoints
from constrained_smc_ros.two_link import TwoLinkParams
from sim_node.plant import FrictionParams, TwoLinkPlant

_WP_A = make_waypoints(PAPER_WAYPOINTS, TwoLinkParams())[0].q


class TwoLinkSimNode(Node):
    """Real-time simulator of the paper's robot."""

    def __init__(self) -> None:
        super().__init__("two_link_sim")
        self.executor_kind = declare(self, "executor", "events", "events or single", True)
        joints = check_joints("joints", declare(self, "joints", ["joint1", "joint2"], "joint names", True), 2)
        q0 = check_array("initial_positions", declare(self, "initial_positions", list(_WP_A),
                                                      "initial joint angles (rad); default WP-A", True),
                         2, positive=False)
        fv = check_non_negative("friction.f_v", declare(self, "friction.f_v", 0.2, "viscous friction (N m s/rad), eq. (67)", True))
        fs = check_non_negative("friction.f_s", declare(self, "friction.f_s", 0.4, "static friction (N m), eq. (67)", True))
        h = check_positive("plant_step", declare(self, "plant_step", 1e-4, "RK4 step (s), <= 1e-4", True))
        if h > 1e-4 + 1e-15:
            raise ParameterError(f"parameter 'plant_step' must be <= 1e-4 s, got {h}")
        rate = check_positive("publish_rate_hz", declare(self, "publish_rate_hz", 1000.0, "joint_states rate (Hz)", True))
        self.max_catch_up = check_positive("max_catch_up", declare(
            self, "max_catch_up", 0.003, "longest wall-clock gap integrated at once (s); the rest is dropped", True))
        self.command_timeout = check_positive(
            "command_timeout", declare(self, "command_timeout", 0.5, "watchdog: brake after this long without a command (s, wall clock)", True))
        hold = check_non_negative("max_command_hold", declare(
            self, "max_command_hold", 0.0,
            "longest simulated time one command is held, then a late controller pauses the world "
            "(s); 0 = one joint-state period", True))
        # One period: the interval after state k is integrated with the command that came after
        # state k (the offline loop's timing), or the world waits for it.
        self.max_command_hold = hold if hold > 0.0 else 1.0 / rate
        brake = check_positive("brake_deceleration", declare(self, "brake_deceleration", 20.0,
                                                             "holding brake deceleration (rad/s^2)", True))
        sign = declare(self, "payload_sign", 1.0, "+1: eq. (71) as printed (F_y up), -1: down", True)
        if sign not in (1.0, -1.0):
            raise ParameterError(f"parameter 'payload_sign' must be 1.0 or -1.0, got {sign}")
        values = {k: declare(self, "model." + k, v, f"true model {k}, Table II", True) for k, v in MODEL_DEFAULTS.items()}
        try:
            model = model_from_values(values)
        except ValueError as exc:
            raise ParameterError(f"parameter 'model.{str(exc).split()[0]}': {exc}") from None
        self.plant = TwoLinkPlant((q0[0], q0[1]), model, FrictionParams(fv, fs), brake, sign)
        self.h = h
        self.joints = joints
        self.tau = (0.0, 0.0)
        self._t_cmd_wall = -math.inf
        self._t_cmd_plant = -math.inf
        self._t_wall = time.monotonic()
        self._rest = 0.0
        self._max_steps = max(1, int(round(self.max_catch_up / h)))
        self.dropped_time = 0.0
        self._tag_time: Dict[int, float] = {}  # tag of each recent joint state -> its simulated time
        self._waiting_ticks = 0
        self._pub_period = 1.0 / rate
        self._next_pub = 0.0
        self._stamp0_ns = self.get_clock().now().nanoseconds
        self._js = JointState()
        self._js.name = list(joints)
        self._pub = self.create_publisher(JointState, "joint_states", QOS_STREAM)
        self._brake_pub = self.create_publisher(Bool, "brake", QOS_LATCHED)
        # inputs take publishers of any usual QoS (docs/topics.md)
        incidents = QosIncidents(self.get_logger())
        InputTopic(self, Float64MultiArray, "effort_controller/commands", self._on_command, incidents=incidents)
        InputTopic(self, Wrench, "payload", self._on_payload, latched=True, reliable=True, incidents=incidents)
        self._publish_brake()
        self.create_timer(1.0 / rate, self._tick)
        self.get_logger().info(f"simulating from q = ({q0[0]:.4f}, {q0[1]:.4f}) rad, step {h:g} s, "
                               f"brake engaged until the first command")

    def _on_command(self, msg: Float64MultiArray) -> None:
        d = msg.data
        if len(d) != 2 or not (math.isfinite(d[0]) and math.isfinite(d[1])):
            self.get_logger().warn(f"ignored command {list(d)}: need 2 finite torques",
                                   throttle_duration_sec=1.0)
            return
        self.tau = (d[0], d[1])
        self._t_cmd_wall = time.monotonic()
        # a command tagged with the state it was built from (layout.data_offset, see the
        # controller) counts from that state's simulated time; an untagged one from its arrival
        t_state = self._tag_time.get(msg.layout.data_offset) if msg.layout.data_offset else None
        self._t_cmd_plant = self.plant.t if t_state is None else t_state
        if self.plant.brake_engaged:
            self.plant.brake_engaged = False
            self._publish_brake()
            self.get_logger().info("command received: brake released")

    def _on_payload(self, msg: Wrench) -> None:
        if not math.isfinite(msg.force.y):
            self.get_logger().warn("ignored non-finite payload force")
            return
        self.plant.payload_force_n = float(msg.force.y)
        self.get_logger().info(f"payload force F_y = {msg.force.y:.1f} N applied")

    def _publish_brake(self) -> None:
        self._brake_pub.publish(Bool(data=self.plant.brake_engaged))

    def _tick(self) -> None:
        now = time.monotonic()
        plant = self.plant
        if not plant.brake_engaged and now - self._t_cmd_wall > self.command_timeout:
            plant.brake_engaged = True
            self._publish_brake()
            self.get_logger().warn(f"no command for {self.command_timeout} s: brake engaged")
        self._rest += now - self._t_wall
        self._t_wall = now
        n = int(self._rest / self.h)
        self._rest -= n * self.h
        limit = self._max_steps  # a long scheduling gap of this process: integrate only max_catch_up
        if not plant.brake_engaged:
            # soft lock-step: never hold one command for more than max_command_hold of simulated time
            allowed = int((self._t_cmd_plant + self.max_command_hold - plant.t) / self.h + 1e-9)
            if allowed < limit:
                limit = allowed if allowed > 0 else 0
        if n > limit:
            self.dropped_time += (n - limit) * self.h
            if n - limit > self._max_steps:
                self.get_logger().warn(
                    f"paused the simulated world for {(n - limit) * self.h * 1e3:.1f} ms (late controller or "
                    f"scheduling gap; {self.dropped_time * 1e3:.0f} ms in all)", throttle_duration_sec=1.0)
            n = limit
        tau1, tau2 = self.tau
        if n > 0:
            plant.advance(tau1, tau2, self.h, n)
        # one joint state per publish period of simulated time, on a regular grid of stamps: a
        # tick that integrated less (waiting for the controller) publishes nothing new, except
        # that a world paused for 5 ticks republishes its state, so that a controller that is
        # behind (e.g. it answered states of the braked world) can answer the current one
        if plant.t < self._next_pub - 0.5 * self.h:
            if n > 0 or plant.brake_engaged:
                self._waiting_ticks = 0
                return
            self._waiting_ticks += 1
            if self._waiting_ticks % 5:
                return
        else:
            self._waiting_ticks = 0
            self._next_pub += self._pub_period
            if self._next_pub <= plant.t:
                self._next_pub = plant.t + self._pub_period
        js = self._js
        stamp_ns = self._stamp0_ns + int(plant.t * 1e9)
        js.header.stamp.sec = stamp_ns // 1_000_000_000
        js.header.stamp.nanosec = stamp_ns % 1_000_000_000
        js.position = [plant.q1, plant.q2]
        js.velocity = [plant.qd1, plant.qd2]
        js.effort = [0.0, 0.0] if plant.brake_engaged else [tau1, tau2]
        tag = ((stamp_ns // 1000) & 0xFFFFFFFF) or 1
        self._tag_time[tag] = plant.t
        if len(self._tag_time) > 256:
            for old_tag in list(self._tag_time)[:128]:
                del self._tag_time[old_tag]
        self._pub.publish(js)


def main(args: Optional[List[str]] = None) -> int:
    """``ros2 run constrained_smc_ros sim_node``."""
    return run_node(TwoLinkSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
