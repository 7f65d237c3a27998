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
from typing import List, Optional

import mujoco
from geometry_msgs.msg import Wrench
from rclpy.node import Node
from std_msgs.msg import String

from constrained_smc_ros.parameters.checks import ParameterError
from constrained_smc_ros.parameters.mujoco_sim import MUJOCO_SIM_PARAMS, mujoco_sim_config
from constrained_smc_ros.ros.inputs import InputTopic
from constrained_smc_ros.ros.params import declare_params
from constrained_smc_ros.ros.qos import QosIncidents
from constrained_smc_ros.ros.spin import run_node
from sim_node.plants.mujoco_arm import Mismatch, MujocoPlant, PlantConfigError, check_settings
from sim_node.ros.drive_ros import DriveTopics, declare_drive_parameters


def _fmt(values) -> str:
    return "[" + ", ".join(f"{v:g}" for v in values) + "]"


class MujocoSimNode(Node):
    """Real-time MuJoCo simulator of an arm from its URDF or MJCF."""

    def __init__(self) -> None:
        super().__init__("mujoco_sim")
        cfg = mujoco_sim_config(declare_params(self, MUJOCO_SIM_PARAMS))
        urdf = cfg.robot_description
        self._mjcf = cfg.mjcf_file
        self.command_joints = list(cfg.command_joints)
        n = len(self.command_joints)
        self._q0 = list(cfg.q0)
        timestep, integrator, armature = cfg.timestep, cfg.integrator, cfg.armature
        self._payload_link = cfg.payload_link
        self._drive_cfg = declare_drive_parameters(self)
        self.executor_kind = self._drive_cfg.executor
        self._plant_args = dict(timestep=timestep, integrator=integrator, armature=armature,
                                payload_link=self._payload_link or None,
                                brake_deceleration=self._drive_cfg.brake_deceleration)
        # what can be checked without the model, at once
        try:
            _, self._mismatch = check_settings(n, timestep, integrator, armature, Mismatch(
                damping=cfg.damping, friction_loss=cfg.friction_loss, armature=cfg.armature_error,
                mass_scale=cfg.mass_scale))
        except PlantConfigError as exc:
            raise ParameterError(f"parameter '{exc.field}': {exc.reason}") from None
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
