"""Parameters of the run recorder (``run_recorder``) and of the description publisher
(``robot_description_publisher``)."""

from __future__ import annotations

from constrained_smc_ros.parameters.spec import NodeSpec, Param

RECORDER = NodeSpec("run_recorder", "constrained_smc_ros.recorder_node", (
    Param("bag_path", "string", "",
          "output directory, must not exist yet (empty: run_<date>-<time> in the working directory)",
          rule="a path that does not exist", read_only=False),
    Param("stats_period_s", "double", 1.0, "period of the ~/stats message (s); 0 disables it", unit="s",
          rule=">= 0", read_only=False, dynamic=False),
    Param("wait_for_topics", "string_array", [""],
          "log one line once each of these recorded topics has a matched publisher", rule="recorded topics",
          read_only=False),
), notes="The recorder reads its parameters once at start-up.")

DESCRIPTION_PUBLISHER = NodeSpec("robot_description_publisher", "constrained_smc_ros.description_publisher", (
    Param("urdf_file", "string", "", "URDF file to publish on robot_description (required)",
          rule="required; a readable URDF (root <robot>)"),
))
