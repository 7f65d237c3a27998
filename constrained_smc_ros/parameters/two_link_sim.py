"""Parameters of the two-link simulator node (``two_link_sim``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Tuple

from constrained_smc_ros.core.paper import PAPER_WAYPOINTS
from constrained_smc_ros.core.sequencers import make_waypoints
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from constrained_smc_ros.parameters.checks import NON_NEGATIVE, POSITIVE, ParameterError, check_array, check_joints
from constrained_smc_ros.parameters.drive import DRIVE_PARAMS
from constrained_smc_ros.parameters.shared import MODEL_DEFAULTS, MODEL_RULES, model_from_values
from constrained_smc_ros.parameters.spec import NodeSpec, Param

#: the largest RK4 step of the plant (s)
MAX_PLANT_STEP_S = 1e-4
_WP_A = make_waypoints(PAPER_WAYPOINTS, TwoLinkParams())[0].q

#: the simulator's own parameters (the drive's come from :data:`DRIVE_PARAMS`)
TWO_LINK_SIM_PARAMS = (
    Param("joints", "string_array", ["joint1", "joint2"], "joint names", rule="2, non-empty, unique"),
    Param("initial_positions", "double_array", list(_WP_A), "initial joint angles (rad); default WP-A", unit="rad",
          rule="2 finite numbers"),
    Param("friction.f_v", "double", 0.2, "viscous friction (N m s/rad), eq. (67)", unit="N m s/rad",
          check=NON_NEGATIVE),
    Param("friction.f_s", "double", 0.4, "static friction (N m), eq. (67)", unit="N m", check=NON_NEGATIVE),
    Param("plant_step", "double", MAX_PLANT_STEP_S, "RK4 step (s), <= 1e-4", unit="s", check=POSITIVE,
          rule="> 0, <= 1e-4"),
    Param("payload_sign", "double", 1.0, "+1: eq. (71) as printed (F_y up), -1: down", rule="1.0 or -1.0"),
    *(Param("model." + k, "double", v, f"true model {k}, Table II", rule=MODEL_RULES[k])
      for k, v in MODEL_DEFAULTS.items()),
)

TWO_LINK_SIM = NodeSpec("two_link_sim", "sim_node.two_link_sim_node", TWO_LINK_SIM_PARAMS + DRIVE_PARAMS)


@dataclass(frozen=True)
class TwoLinkSimConfig:
    """The two-link simulator's checked parameters: joint names, initial angles (rad), friction of
    eq. (67) (N m s/rad, N m), RK4 step (s), the sign of eq. (71)'s payload force, the true model."""

    joints: Tuple[str, str]
    q0: Tuple[float, float]
    friction_viscous: float
    friction_static: float
    plant_step: float
    payload_sign: float
    model: TwoLinkParams


def two_link_sim_config(values: Mapping[str, Any]) -> TwoLinkSimConfig:
    """Check the simulator's own parameter values; :class:`ParameterError` naming the bad one."""
    v = TWO_LINK_SIM.checked(values)
    joints = check_joints("joints", v["joints"], 2)
    q0 = check_array("initial_positions", v["initial_positions"], 2, positive=False)
    h = v["plant_step"]
    if h > MAX_PLANT_STEP_S + 1e-15:
        raise ParameterError(f"parameter 'plant_step' must be <= 1e-4 s, got {h}")
    sign = v["payload_sign"]
    if sign not in (1.0, -1.0):
        raise ParameterError(f"parameter 'payload_sign' must be 1.0 or -1.0, got {sign}")
    try:
        model = model_from_values({k: v["model." + k] for k in MODEL_DEFAULTS})
    except ValueError as exc:
        raise ParameterError(f"parameter 'model.{str(exc).split()[0]}': {exc}") from None
    return TwoLinkSimConfig((joints[0], joints[1]), (q0[0], q0[1]), v["friction.f_v"], v["friction.f_s"], h,
                            float(sign), model)
