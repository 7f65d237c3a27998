"""Parameters of the run recorder (``run_recorder``) and of the description publisher
(``robot_description_publisher``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Tuple

from constrained_smc_ros.parameters.checks import ParameterError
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


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters: the bag directory ('' = a dated name), the ``~/stats`` period
    (s, 0 = none) and the recorded topics to wait for."""

    bag_path: str
    stats_period_s: float
    wait_for_topics: Tuple[str, ...]


def recorder_config(v: Mapping[str, Any]) -> RecorderConfig:
    return RecorderConfig(str(v["bag_path"]), float(v["stats_period_s"]),
                          tuple(str(t) for t in v["wait_for_topics"] if t))


def description_urdf_file(v: Mapping[str, Any]) -> str:
    """The description publisher's ``urdf_file``; :class:`ParameterError` if it is not given."""
    path = str(v["urdf_file"])
    if not path:
        raise ParameterError("parameter 'urdf_file' is required (the URDF to publish)")
    return path
