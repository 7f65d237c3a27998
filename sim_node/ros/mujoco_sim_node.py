"""``mujoco_sim``: the true robot of :mod:`sim_node.plants.mujoco_arm` in real time, as a ROS 2 node.

The robot comes from the ``robot_description`` parameter (a URDF string), or, when that is
empty, from the latched ``robot_description`` topic (std_msgs/String, as robot_state_publisher
publishes it; the simulation starts when it arrives), or from ``mjcf_file``.  Torques on
``effort_controller/commands`` (std_msgs/Float64MultiArray, one per ``command_joints`` joint, in
that order) drive those joints; every other joint is held by a stiff PD.  ``joint_states``
carries every joint of the model (position, velocity, effort = applied torque or PD force).  A
``payload`` Wrench (world frame: force N, torque N m) acts at the origin of ``payload_link``.

Brake, watchdog, the sync modes (``sync: lockstep`` with its soft lock-step, or ``realtime``
with ``command_validity``), the emulated fieldbus (``actuation_delay_s``, ``actuation_jitter_s``,
``sensor_delay_s``), stamps, tags, the publish schedule and ``sim_status`` are those of the
two-link simulator (:class:`sim_node.drive.base.Drive`, same parameter names and defaults).

Parameters of the true robot: ``armature`` (kg m^2 per command joint, a rotor inertia the
controller's model has too), and what the controller does not know, added to the model's own
values: ``mismatch.damping`` (N m s/rad), ``mismatch.friction_loss`` (N m, dry friction),
``mismatch.armature`` (kg m^2), each one value for all command joints or one per joint, and
``mismatch.mass_scale`` (every link's mass and inertia times this).
"""

from __future__ import annotations

import math
import sys
from typing import Any, List, Optional

import mujoco
from geometry_msgs.msg import Wrench
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import String

from constrained_smc_ros.ros.node_common import InputTopic, ParameterError, QosIncidents, check_joints, declare, run_node
from sim_node.ros.drive_ros import DriveTopics, declare_drive_parameters
from sim_node.plants.mujoco_arm import INTEGRATORS, MAX_TIMESTEP_S, Mismatch, MujocoPlant, PlantConfigError, check_settings


def _fmt(values) -> str:
    return "[" + ", ".join(f"{v:g}" for v in values) + "]"


class MujocoSimNode(Node):
    """Real-time MuJoCo simulator of an arm from its URDF or MJCF."""

    def __init__(self) -> None:
        super().__init__("mujoco_sim")
        urdf = declare(self, "robot_description", "", "URDF (string); empty: the latched robot_description topic", True)
        self._mjcf = declare(self, "mjcf_file", "", "MJCF file, instead of a URDF", True)
        joints = self._declare_unset("command_joints", "joints the commands drive, in command order (required)")
        self.command_joints = check_joints("command_joints", [joints] if isinstance(joints, str) else joints or [])
        n = len(self.command_joints)
        q0 = self._declare_unset("initial_positions", "initial positions of command_joints (rad); "
                                                      "empty: 0, or the middle of the joint range")
        try:
            self._q0 = [float(v) for v in (q0 or [])]
        except (TypeError, ValueError):
            raise ParameterError(f"parameter 'initial_positions' must be numbers, got {q0!r}") from None
        if self._q0 and (len(self._q0) != n or not all(math.isfinite(v) for v in self._q0)):
            raise ParameterError(f"parameter 'initial_positions' must be {n} finite numbers (one per command "
                                 f"joint), got {self._q0}")
        timestep = declare(self, "timestep", MAX_TIMESTEP_S, f"MuJoCo timestep (s), <= {MAX_TIMESTEP_S}", True)
        integrator = declare(self, "integrator", "rk4", "MuJoCo integrator: " + ", ".join(INTEGRATORS), True)
        armature = declare(self, "armature", [0.0], "rotor inertia per command joint (kg m^2), known to the "
                                                    "controller's model too; one value for all", True)
        damping = declare(self, "mismatch.damping", [0.0], "extra joint damping (N m s/rad); one value for all", True)
        friction = declare(self, "mismatch.friction_loss", [0.0], "joint dry friction (N m); one value for all", True)
        arm_error = declare(self, "mismatch.armature", [0.0], "extra armature (kg m^2); one value for all", True)
        scale = declare(self, "mismatch.mass_scale", 1.0, "every link's mass and inertia times this", True)
        self._payload_link = declare(self, "payload_link", "", "link whose origin the payload wrench acts at", True)
        self._drive_cfg = declare_drive_parameters(self)
        self.executor_kind = self._drive_cfg.executor
        self._plant_args = dict(timestep=timestep, integrator=integrator, armature=armature,
                                payload_link=self._payload_link or None,
                                brake_deceleration=self._drive_cfg.brake_deceleration)
        # what can be checked without the model, at once
        try:
            _, self._mismatch = check_settings(n, timestep, integrator, armature, Mismatch(
                damping=damping, friction_loss=friction, armature=arm_error, mass_scale=scale))
        except PlantConfigError as exc:
            raise ParameterError(f"parameter '{exc.field}': {exc.reason}") from None
        if urdf and self._mjcf:
            raise ParameterError("parameters 'robot_description' and 'mjcf_file': give one, not both")
        self.plant: Optional[MujocoPlant] = None
        self.io: Optional[DriveTopics] = None
        self.stop_requested = False
        self.exit_code = 0
        self._payload: Optional[Wrench] = None
        self._description: Optional[str] = None
        self._incidents = QosIncidents(self.get_logger())
        InputTopic(self, Wrench, "payload", self._on_payload, latched=True, reliable=True, incidents=self._incidents)
        if urdf or self._mjcf:
            self._build(urdf)
        else:
            InputTopic(self, String, "robot_description", self._on_description, latched=True, reliable=True,
                       incidents=self._incidents)
            self.get_logger().info(f"waiting for the URDF on {self.resolve_topic_name('robot_description')}")

    def _declare_unset(self, name: str, description: str) -> Any:
        """A parameter without a default (any type); None when not given."""
        self.declare_parameter(name, None, ParameterDescriptor(description=description, read_only=True,
                                                               dynamic_typing=True))
        return self.get_parameter_or(name).value

    # -- the model -------------------------------------------------------------------------------
    def _build(self, urdf: str) -> None:
        """Build the plant and start the drive; a bad model or parameter raises ParameterError."""
        try:
            if self._mjcf:
                plant = MujocoPlant.from_mjcf_file(self._mjcf, self.command_joints, self._q0,
                                                   mismatch=self._mismatch, **self._plant_args)
            else:
                plant = MujocoPlant.from_urdf(urdf, self.command_joints, self._q0, mismatch=self._mismatch,
                                              **self._plant_args)
        except PlantConfigError as exc:
            raise ParameterError(f"parameter '{exc.field}': {exc.reason}") from None
        self.plant = plant
        self.io = DriveTopics(self, plant, plant.joint_names, len(self.command_joints), self._drive_cfg,
                              plant.timestep, self._incidents)
        mm = plant.mismatch
        self.get_logger().info(
            f"simulating {plant.source} in MuJoCo {mujoco.__version__}: joints {plant.joint_names}; commanded "
            f"{self.command_joints} from q = {_fmt(plant.q)} rad; held by PD: {plant.held_joints or 'none'}; "
            f"timestep {plant.timestep:g} s ({plant.integrator}); armature {_fmt(plant.armature)} kg m^2; mismatch: "
            f"damping {_fmt(mm.damping)} N m s/rad, friction_loss {_fmt(mm.friction_loss)} N m, armature "
            f"{_fmt(mm.armature)} kg m^2, mass_scale {mm.mass_scale:g}; payload_link {plant.payload_link or 'none'}; "
            f"brake engaged until the first command")
        if self._payload is not None:
            self._on_payload(self._payload)

    def _on_description(self, msg: String) -> None:
        if self._description is not None:
            if msg.data != self._description:
                self.get_logger().warn("robot_description changed: ignored (restart the simulator to load it)",
                                       throttle_duration_sec=10.0)
            return
        self._description = msg.data
        try:
            self._build(msg.data)
        except ParameterError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            self.get_logger().error(str(exc))
            self.exit_code = 2
            self.stop_requested = True

    # -- inputs ----------------------------------------------------------------------------------
    def _on_payload(self, msg: Wrench) -> None:
        f, m = msg.force, msg.torque
        w = [f.x, f.y, f.z, m.x, m.y, m.z]
        if not all(math.isfinite(v) for v in w):
            self.get_logger().warn(f"ignored non-finite payload {w}", throttle_duration_sec=1.0)
            return
        if not self._payload_link:
            self.get_logger().warn("ignored payload: parameter 'payload_link' is not set", throttle_duration_sec=1.0)
            return
        if self.plant is None:
            self._payload = msg  # applied once the model is loaded
            return
        self.plant.set_payload(w[:3], w[3:])
        self.get_logger().info(f"payload F = {_fmt(w[:3])} N, M = {_fmt(w[3:])} N m at {self._payload_link}")


def main(args: Optional[List[str]] = None) -> int:
    """``ros2 run constrained_smc_ros mujoco_sim``."""
    return run_node(MujocoSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
