"""Parameters of the MuJoCo simulator node (``mujoco_sim``); the plant checks its own values
(:func:`sim_node.plants.mujoco_arm.check_settings`)."""

from __future__ import annotations

from constrained_smc_ros.parameters.drive import DRIVE_PARAMS
from constrained_smc_ros.parameters.spec import NodeSpec, Param
from sim_node.plants.mujoco_arm import INTEGRATORS, MAX_TIMESTEP_S

_ONE_OR_PER_JOINT = "one value or one per command joint, >= 0"

#: the simulator's own parameters (the drive's come from :data:`DRIVE_PARAMS`)
MUJOCO_SIM_PARAMS = (
    Param("robot_description", "string", "", "URDF (string); empty: the latched robot_description topic",
          rule="not with mjcf_file"),
    Param("mjcf_file", "string", "", "MJCF file, instead of a URDF"),
    Param("command_joints", "any", None, "joints the commands drive, in command order (required)",
          rule="non-empty, unique joint names"),
    Param("initial_positions", "any", None,
          "initial positions of command_joints (rad); empty: 0, or the middle of the joint range", unit="rad",
          rule="one finite number per command joint"),
    Param("timestep", "double", MAX_TIMESTEP_S, f"MuJoCo timestep (s), <= {MAX_TIMESTEP_S}", unit="s",
          rule=f"> 0, <= {MAX_TIMESTEP_S}"),
    Param("integrator", "string", "rk4", "MuJoCo integrator: " + ", ".join(INTEGRATORS),
          rule="one of " + ", ".join(INTEGRATORS)),
    Param("armature", "double_array", [0.0],
          "rotor inertia per command joint (kg m^2), known to the controller's model too; one value for all",
          unit="kg m^2", rule=_ONE_OR_PER_JOINT),
    Param("mismatch.damping", "double_array", [0.0], "extra joint damping (N m s/rad); one value for all",
          unit="N m s/rad", rule=_ONE_OR_PER_JOINT),
    Param("mismatch.friction_loss", "double_array", [0.0], "joint dry friction (N m); one value for all",
          unit="N m", rule=_ONE_OR_PER_JOINT),
    Param("mismatch.armature", "double_array", [0.0], "extra armature (kg m^2); one value for all", unit="kg m^2",
          rule=_ONE_OR_PER_JOINT),
    Param("mismatch.mass_scale", "double", 1.0, "every link's mass and inertia times this", rule="> 0"),
    Param("payload_link", "string", "", "link whose origin the payload wrench acts at"),
)

MUJOCO_SIM = NodeSpec("mujoco_sim", "sim_node.mujoco_sim_node", MUJOCO_SIM_PARAMS + DRIVE_PARAMS)
