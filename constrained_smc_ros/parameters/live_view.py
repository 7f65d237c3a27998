"""Parameters of the live view (``live_view``): the Foxglove WebSocket server's address, the rate
of each 1 kHz channel, the URDF and the joints of the telemetry."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Mapping, Tuple

from constrained_smc_ros.parameters.checks import AT_LEAST_ONE, NON_NEGATIVE, Check, ParameterError
from constrained_smc_ros.parameters.spec import NodeSpec, Param


def _check_port(name: str, value: Any) -> int:
    v = int(value)
    if not 0 <= v <= 65535:
        raise ParameterError(f"parameter '{name}' must be a TCP port 0..65535 (0: any free port), got {v}")
    return v


#: the rate-limited channels: parameter name -> the forwarded topic (or the telemetry)
RATE_PARAMS: Dict[str, str] = {
    "joint_states_rate_hz": "joint_states",
    "commands_rate_hz": "effort_controller/commands",
    "bounds_rate_hz": "velocity_bounds",
    "controller_state_rate_hz": "controller_state",
    "telemetry_rate_hz": "telemetry",
}

LIVE_VIEW = NodeSpec("live_view", "constrained_smc_ros.live_view", (
    Param("host", "string", "localhost", "address the WebSocket server listens on (0.0.0.0: every interface)"),
    Param("port", "integer", 8765, "TCP port of the WebSocket server", rule="0..65535 (0: any free port)",
          check=Check("0..65535 (0: any free port)", _check_port)),
    *(Param(name, "double", 50.0, f"most messages per second forwarded from {topic} (0: every one)",
            unit="Hz", check=NON_NEGATIVE) for name, topic in RATE_PARAMS.items()),
    Param("joints", "string_array", ["joint1", "joint2"],
          "the controller's joints, command order: the rows of controller_state in the telemetry"),
    Param("urdf_file", "string", "",
          "URDF served as robot_description (empty: the latched robot_description topic)"),
    Param("package_roots", "string_array", [""],
          "folders holding PKG/... for package://PKG/... mesh URIs (searched before the ROS and Python prefixes)"),
    Param("message_backlog", "integer", 64,
          "messages buffered per client; the oldest is dropped when a client is slower", check=AT_LEAST_ONE),
), notes="The live view reads its parameters once at start-up; the slow topics (/diagnostics, manager_status, "
         "sim_status, robot_description) are forwarded message by message.")


@dataclass(frozen=True)
class LiveViewConfig:
    """The live view's parameters (rates in Hz, 0 = every message)."""

    host: str
    port: int
    rates_hz: Mapping[str, float]
    joints: Tuple[str, ...]
    urdf_file: str
    package_roots: Tuple[str, ...]
    message_backlog: int


def live_view_config(v: Mapping[str, Any]) -> LiveViewConfig:
    """The checked configuration from the declared values."""
    c = LIVE_VIEW.checked(v)
    return LiveViewConfig(str(c["host"]), int(c["port"]), {RATE_PARAMS[k]: float(c[k]) for k in RATE_PARAMS},
                          tuple(str(j) for j in c["joints"] if j), str(c["urdf_file"]),
                          tuple(str(r) for r in c["package_roots"] if r), int(c["message_backlog"]))
