"""Parameters of the separation monitor (``separation_monitor``) and of the simulated people
tracker (``people_publisher``), docs/separation.md."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Tuple

from constrained_smc_ros.core.separation import SeparationParams
from constrained_smc_ros.parameters.checks import NON_NEGATIVE, POSITIVE, ParameterError, check_joints, check_per_joint
from constrained_smc_ros.parameters.spec import NodeSpec, Param

_LAW = SeparationParams()

SEPARATION_MONITOR = NodeSpec("separation_monitor", "constrained_smc_ros.separation_monitor", (
    Param("joints", "string_array", None, "the controller's joints, command order (required)",
          rule="non-empty, unique: the controller's joints"),
    Param("robot_description", "string", "", "URDF string; empty: the latched robot_description topic"),
    Param("control_links", "string_array", [""],
          "links whose origins are control points besides the controlled joints' child links (the tool, the "
          "payload link)"),
    Param("max_velocity", "double_array", [3.141592653589793],
          "the joints' bounds without people (rad/s), one value or one per joint; a URDF velocity limit below "
          "it wins (the controller's max_velocity)", unit="rad/s", rule="one value or one per joint, > 0"),
    Param("floor_bound", "double", 0.17181317007977318,
          "the law's smallest bound l_f = bound_margin + 1.02 eta_min of the controller (rad/s): a joint's "
          "share below it stops the joint (bound 0)", unit="rad/s", check=POSITIVE),
    Param("rate_hz", "double", 100.0, "updates per second on the newest joint state and people sample",
          unit="Hz", check=POSITIVE),
    Param("person_radius_m", "double", 0.25, "radius of each person's capsule (m)", unit="m", check=POSITIVE),
    Param("person_height_m", "double", 1.8, "height of each person's capsule (m)", unit="m", check=POSITIVE),
    Param("person_speed_m_s", "double", _LAW.person_speed_m_s, "v_h, the person's approach speed (m/s)",
          unit="m/s", check=NON_NEGATIVE),
    Param("reaction_time_s", "double", _LAW.reaction_time_s,
          "T_r: from a person's position to the bound acting (tracker latency and period, this node's period, "
          "the control step) (s)", unit="s", check=NON_NEGATIVE),
    Param("deceleration_m_s2", "double", _LAW.deceleration_m_s2, "a: the control points' deceleration (m/s^2)",
          unit="m/s^2", check=POSITIVE),
    Param("intrusion_m", "double", _LAW.intrusion_m, "C: intrusion distance (m)", unit="m", check=NON_NEGATIVE),
    Param("uncertainty_m", "double", _LAW.uncertainty_m, "Z_d + Z_r: position uncertainties (m)", unit="m",
          check=NON_NEGATIVE),
    Param("link_radius_m", "double", _LAW.link_radius_m, "radius of the sphere around each control point (m)",
          unit="m", check=NON_NEGATIVE),
    Param("stale_timeout_s", "double", _LAW.stale_timeout_s,
          "no people message for this long: every joint stopped, ERROR in /diagnostics (s)", unit="s",
          check=POSITIVE),
), notes="Publishes velocity_bounds_separation (2N, rad/s; 0 = stop) and /diagnostics; reads joint_states, "
         "people (geometry_msgs/PoseArray in the robot's base frame) and the URDF.")


PEOPLE_PUBLISHER = NodeSpec("people_publisher", "sim_node.ros.people_publisher", (
    Param("people_file", "string", "", "the people file (required; docs/separation.md)", rule="required"),
    Param("base_frame", "string", "base_link", "frame_id of the people messages: the robot's base"),
), notes="The simulated people tracker: publishes people (geometry_msgs/PoseArray) at the file's tracker rate.")


@dataclass(frozen=True)
class SeparationMonitorConfig:
    """The monitor's checked parameters (SI units)."""

    joints: Tuple[str, ...]
    description: str
    control_links: Tuple[str, ...]
    max_velocity: Tuple[float, ...]
    floor: float
    rate_hz: float
    person_radius_m: float
    person_height_m: float
    law: SeparationParams


def separation_monitor_config(values: Mapping[str, Any]) -> SeparationMonitorConfig:
    """Check the monitor's values; :class:`ParameterError` naming the bad one."""
    v = SEPARATION_MONITOR.checked(values)
    if v["joints"] is None:
        raise ParameterError("parameter 'joints' is required (the controller's joints)")
    joints = check_joints("joints", v["joints"])
    try:
        law = SeparationParams(person_speed_m_s=v["person_speed_m_s"], reaction_time_s=v["reaction_time_s"],
                               deceleration_m_s2=v["deceleration_m_s2"], intrusion_m=v["intrusion_m"],
                               uncertainty_m=v["uncertainty_m"], link_radius_m=v["link_radius_m"],
                               stale_timeout_s=v["stale_timeout_s"])
    except ValueError as exc:
        raise ParameterError(f"parameter '{str(exc).split()[0]}': {exc}") from None
    return SeparationMonitorConfig(
        joints=tuple(joints), description=str(v["robot_description"]),
        control_links=tuple(str(x) for x in v["control_links"] if x),
        max_velocity=tuple(check_per_joint("max_velocity", v["max_velocity"], len(joints))),
        floor=v["floor_bound"], rate_hz=v["rate_hz"], person_radius_m=v["person_radius_m"],
        person_height_m=v["person_height_m"], law=law)
