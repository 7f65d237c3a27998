"""What the live view (``live_view`` node) sends: its channel names, the ``ros2msg`` schema texts
of the forwarded ROS messages, the telemetry record and the per-channel rate gate.

The telemetry channel carries, per joint, what a plot shows without arithmetic: q (rad), qdot
(rad/s), the bound in force as signed velocities (``bound_upper`` = l_c1, ``bound_lower`` =
-l_c2, eq. 61: qdot must stay in [bound_lower, bound_upper]), the manifolds as signed velocities
(``eta_upper`` = eta_c1, ``eta_lower`` = -eta_c2, eq. 66), the active law of Algorithm 1
(``law``: tracking, c1 or c2) and the torque ``tau`` (N m), from one ``controller_state`` row
(:mod:`constrained_smc_ros.core.controller_state`) and the newest joint state.

No ROS and no I/O in this module.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Dict, List, Optional, Sequence, Tuple

from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.core.smc import MODE_NAMES

#: the forwarded ROS topics (relative names resolve in the node's namespace): the channel's
#: topic, the ROS type, and whether it is a 1 kHz stream (rate-limited) or a slow one (every message)
ROS_CHANNELS: Tuple[Tuple[str, str, bool], ...] = (
    ("joint_states", "sensor_msgs/msg/JointState", True),
    ("effort_controller/commands", "std_msgs/msg/Float64MultiArray", True),
    ("velocity_bounds", "std_msgs/msg/Float64MultiArray", True),
    ("controller_state", "std_msgs/msg/Float64MultiArray", True),
    ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", False),
    ("manager_status", "std_msgs/msg/String", False),
    ("sim_status", "std_msgs/msg/String", False),
)
#: the latched URDF, forwarded as a topic and served as the parameter :data:`DESCRIPTION_PARAMETER`
DESCRIPTION_TOPIC = ("robot_description", "std_msgs/msg/String")
DESCRIPTION_PARAMETER = "/robot_description"
#: the telemetry channel (JSON) and its schema name
TELEMETRY_TOPIC = "/live_view/telemetry"
TELEMETRY_SCHEMA_NAME = "constrained_smc_ros.LiveTelemetry"

_JOINT_FIELDS = ("q", "qdot", "bound_upper", "bound_lower", "eta_upper", "eta_lower", "tau")
#: JSON schema of one telemetry message
TELEMETRY_SCHEMA: Dict[str, Any] = {
    "type": "object",
    "properties": {
        "stamp_s": {"type": "number", "description": "stamp of the joint state (s)"},
        "joints": {"type": "array", "items": {"type": "object", "properties": {
            "name": {"type": "string"},
            "law": {"type": "string", "description": "active law: " + ", ".join(MODE_NAMES)},
            **{f: {"type": ["number", "null"]} for f in _JOINT_FIELDS},
        }}},
    },
}


def channel_topic(namespace: str, topic: str) -> str:
    """The absolute name of ``topic`` in ``namespace`` ('' or ``/ns``), as the channel is named."""
    if topic.startswith("/"):
        return topic
    return f"{namespace.rstrip('/')}/{topic}"


@lru_cache(maxsize=None)
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def ros2msg_schema(ros_type: str) -> bytes:
    """The ``ros2msg`` schema text of ``ros_type`` (``pkg/msg/Name``): its .msg definition and those
    it uses, each after a ``MSG: pkg/Name`` separator line, as rosbag2 stores it in an MCAP file."""
    text, _ = _typestore().generate_msgdef(ros_type, ros_version=2)
    return text.encode()


def telemetry(state: Sequence[float], n_fields: int, joints: Sequence[str],
              position: Sequence[float], velocity: Sequence[float], stamp_s: float) -> Dict[str, Any]:
    """The telemetry record from the ``controller_state`` data ``state`` (rows of ``n_fields``
    values in :data:`STATE_FIELDS` order, one per controlled joint) and the joint state's
    ``position``/``velocity`` of those joints (None where unknown)."""
    col = {f: k for k, f in enumerate(STATE_FIELDS[:n_fields])}
    rows: List[Dict[str, Any]] = []
    for j in range(len(state) // n_fields if n_fields else 0):
        row = state[j * n_fields:(j + 1) * n_fields]

        def get(field: str, sign: float = 1.0) -> Optional[float]:
            return sign * float(row[col[field]]) if field in col else None

        mode = int(row[col["mode"]]) if "mode" in col else -1
        rows.append({
            "name": joints[j] if j < len(joints) else f"joint{j + 1}",
            "q": position[j] if j < len(position) else None,
            "qdot": velocity[j] if j < len(velocity) else None,
            "bound_upper": get("l_upper"), "bound_lower": get("l_lower", -1.0),   # eq. (61)
            "eta_upper": get("eta_upper"), "eta_lower": get("eta_lower", -1.0),   # eq. (66)
            "law": MODE_NAMES[mode] if 0 <= mode < len(MODE_NAMES) else "unknown",
            "tau": get("tau"),
        })
    return {"stamp_s": stamp_s, "joints": rows}


class RateGate:
    """Passes at most ``rate_hz`` events per second (0: every event): an event passes if at least
    ``1/rate_hz`` s have gone by since the last one that passed.  Times in s (monotonic)."""

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self._next = float("-inf")
        self.passed = 0
        self.dropped = 0

    def __call__(self, now_s: float) -> bool:
        if now_s < self._next:
            self.dropped += 1
            return False
        self._next = now_s + self.period_s
        self.passed += 1
        return True
