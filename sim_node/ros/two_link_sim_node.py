"""``sim_node``: the true two-link plant in real time, as a ROS 2 node (``two_link_sim``).

Integrates eq. (58) with friction (67) and payload (71) by RK4 substeps of ``plant_step``
(<= 0.1 ms) against the wall clock, applies the newest ``effort_controller/commands`` with a
zero-order hold, and publishes ``joint_states`` (position, velocity, effort = applied torque,
stamped) at ``publish_rate_hz``.  Until the first command, and whenever no command arrived for
``command_timeout``, the holding brake of :mod:`sim_node.plants.two_link` is engaged (state on ``brake``).
A ``payload`` Wrench sets ``F_y`` = ``force.y`` (N).

Stalls (a non-real-time OS, a shared machine), ``sync: lockstep`` (the default): when this
process was not scheduled for longer than ``max_catch_up`` the simulator integrates only
``max_catch_up``; and it never holds one command for more than ``max_command_hold`` of
simulated time: if the controller is late, the simulated world waits for it (soft lock-step,
like a fieldbus that expects a command every cycle).  Both pauses are counted in
``dropped_time``.  ``sync: realtime``: the world runs on the wall clock and never waits (up to
``realtime_max_catch_up`` per tick); a command older than ``command_validity`` (beyond the
emulated delays) engages the brake until a valid one arrives.  ``actuation_delay_s``,
``actuation_jitter_s`` and ``sensor_delay_s`` emulate a fieldbus in either mode.  A controller
that is gone for ``command_timeout`` (wall clock) engages the brake, and the braked world runs
on.  Joint states are stamped ``start time + simulated time`` of their sample (ROS clock at
start-up): in step with the system clock, lagging it by the dropped time, so that durations
computed from stamps are simulated durations.  The drive's counters (real-time factor, time
paused, expiries) go out on ``sim_status``.  The drive logic (modes, fieldbus, brake, watchdog,
lock-step, stamps, tags) is :class:`sim_node.drive.base.Drive`, on the node through
:class:`sim_node.ros.drive_ros.DriveTopics`.
"""

from __future__ import annotations

import math
from typing import List, Optional

from geometry_msgs.msg import Wrench
from rclpy.node import Node

from constrained_smc_ros.ros.node_common import (
    InputTopic,
    ParameterError,
    check_array,
    check_joints,
    check_non_negative,
    check_positive,
    declare,
    run_node,
)
from constrained_smc_ros.parameters.shared import MODEL_DEFAULTS, model_from_values
from constrained_smc_ros.core.paper import PAPER_WAYPOINTS
from constrained_smc_ros.core.sequencers import make_waypoints
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from sim_node.ros.drive_ros import DriveTopics, declare_drive_parameters
from sim_node.plants.two_link import FrictionParams, TwoLinkPlant

_WP_A = make_waypoints(PAPER_WAYPOINTS, TwoLinkParams())[0].q


class TwoLinkSimNode(Node):
    """Real-time simulator of the paper's robot."""

    def __init__(self) -> None:
        super().__init__("two_link_sim")
        joints = check_joints("joints", declare(self, "joints", ["joint1", "joint2"], "joint names", True), 2)
        q0 = check_array("initial_positions", declare(self, "initial_positions", list(_WP_A),
                                                      "initial joint angles (rad); default WP-A", True),
                         2, positive=False)
        fv = check_non_negative("friction.f_v", declare(self, "friction.f_v", 0.2, "viscous friction (N m s/rad), eq. (67)", True))
        fs = check_non_negative("friction.f_s", declare(self, "friction.f_s", 0.4, "static friction (N m), eq. (67)", True))
        h = check_positive("plant_step", declare(self, "plant_step", 1e-4, "RK4 step (s), <= 1e-4", True))
        if h > 1e-4 + 1e-15:
            raise ParameterError(f"parameter 'plant_step' must be <= 1e-4 s, got {h}")
        drive = declare_drive_parameters(self)
        self.executor_kind = drive.executor
        sign = declare(self, "payload_sign", 1.0, "+1: eq. (71) as printed (F_y up), -1: down", True)
        if sign not in (1.0, -1.0):
            raise ParameterError(f"parameter 'payload_sign' must be 1.0 or -1.0, got {sign}")
        values = {k: declare(self, "model." + k, v, f"true model {k}, Table II", True) for k, v in MODEL_DEFAULTS.items()}
        try:
            model = model_from_values(values)
        except ValueError as exc:
            raise ParameterError(f"parameter 'model.{str(exc).split()[0]}': {exc}") from None
        self.plant = TwoLinkPlant((q0[0], q0[1]), model, FrictionParams(fv, fs), drive.brake_deceleration, sign)
        self.joints = joints
        self.io = DriveTopics(self, self.plant, joints, 2, drive, h)
        InputTopic(self, Wrench, "payload", self._on_payload, latched=True, reliable=True, incidents=self.io.incidents)
        self.get_logger().info(f"simulating from q = ({q0[0]:.4f}, {q0[1]:.4f}) rad, step {h:g} s, "
                               f"brake engaged until the first command")

    @property
    def _pub(self):
        """The joint-state publisher (benchmarks/node_timing.py wraps it)."""
        return self.io.pub

    @_pub.setter
    def _pub(self, pub) -> None:
        self.io.pub = pub

    @property
    def dropped_time(self) -> float:
        """Simulated time the world paused (late controller, scheduling gaps), s."""
        return self.io.drive.dropped_time

    def _on_payload(self, msg: Wrench) -> None:
        if not math.isfinite(msg.force.y):
            self.get_logger().warn("ignored non-finite payload force")
            return
        self.plant.payload_force_n = float(msg.force.y)
        self.get_logger().info(f"payload force F_y = {msg.force.y:.1f} N applied")


def main(args: Optional[List[str]] = None) -> int:
    """``ros2 run constrained_smc_ros sim_node``."""
    return run_node(TwoLinkSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
