"""Parameters of the two-link simulator node (``two_link_sim``)."""

from __future__ import annotations

from constrained_smc_ros.core.waypoints import PAPER_WAYPOINTS, make_waypoints
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from constrained_smc_ros.parameters.checks import NON_NEGATIVE, POSITIVE
from constrained_smc_ros.parameters.drive import DRIVE_PARAMS
from constrained_smc_ros.parameters.shared import MODEL_DEFAULTS, MODEL_RULES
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
