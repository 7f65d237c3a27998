"""Parameters of the MuJoCo simulator node (``mujoco_sim``); the plant checks its own values
(:func:`sim_node.plants.mujoco_arm.check_settings`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Tuple

from constrained_smc_ros.parameters.checks import ParameterError, check_joints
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


@dataclass(frozen=True)
class MujocoSimConfig:
    """The MuJoCo simulator's parameters as given, with the checks that need no model: the
    command joints, their initial positions (rad; empty: the plant's choice), one robot source.
    The plant checks the rest (:func:`sim_node.plants.mujoco_arm.check_settings`)."""

    robot_description: str
    mjcf_file: str
    command_joints: Tuple[str, ...]
    q0: Tuple[float, ...]
    timestep: Any
    integrator: Any
    armature: Any
    damping: Any
    friction_loss: Any
    armature_error: Any
    mass_scale: Any
    payload_link: str


def mujoco_sim_config(v: Mapping[str, Any]) -> MujocoSimConfig:
    """Check the simulator's own parameter values; :class:`ParameterError` naming the bad one."""
    joints = v["command_joints"]
    command_joints = check_joints("command_joints", [joints] if isinstance(joints, str) else joints or [])
    n = len(command_joints)
    q0 = v["initial_positions"]
    try:
        q = [float(x) for x in (q0 or [])]
    except (TypeError, ValueError):
        raise ParameterError(f"parameter 'initial_positions' must be numbers, got {q0!r}") from None
    if q and (len(q) != n or not all(math.isfinite(x) for x in q)):
        raise ParameterError(f"parameter 'initial_positions' must be {n} finite numbers (one per command "
                             f"joint), got {q}")
    if v["robot_description"] and v["mjcf_file"]:
        raise ParameterError("parameters 'robot_description' and 'mjcf_file': give one, not both")
    return MujocoSimConfig(str(v["robot_description"]), str(v["mjcf_file"]), tuple(command_joints), tuple(q),
                           v["timestep"], v["integrator"], v["armature"], v["mismatch.damping"],
                           v["mismatch.friction_loss"], v["mismatch.armature"], v["mismatch.mass_scale"],
                           str(v["payload_link"]))
