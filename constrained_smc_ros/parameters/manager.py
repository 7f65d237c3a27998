"""Parameters of the waypoint manager (``waypoint_manager``) and their checked form."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, List, Mapping, Optional, Sequence, Tuple

from constrained_smc_ros.core.bound_sender import SendOnDeltaParams
from constrained_smc_ros.core.paper import (
    PAPER_FUNNEL_A_C,
    PAPER_FUNNEL_B_C,
    PAPER_PAYLOAD_FORCE_N,
    PAPER_SWITCH_DISTANCE_M,
    PAPER_WAYPOINTS,
)
from constrained_smc_ros.core.position_limits import PositionRange
from constrained_smc_ros.core.sequencers import JointSpaceSequencer, Sequencer, WaypointSequencer, make_waypoints
from constrained_smc_ros.formats.waypoint_file import load_joint_waypoints
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from constrained_smc_ros.parameters.checks import FINITE, NON_NEGATIVE, POSITIVE, ParameterError, check_joints
from constrained_smc_ros.parameters.shared import MODEL_DEFAULTS, MODEL_RULES, model_from_values
from constrained_smc_ros.parameters.spec import NodeSpec, Param

#: the joints of the paper's arm (the default of ``joints`` without ``waypoints_file``)
PAPER_JOINTS = ["joint1", "joint2"]
#: the condition of the Table I parameters: declared only without a waypoint file
PAPER = "waypoints_file empty"

_SEND = SendOnDeltaParams()

MANAGER = NodeSpec("waypoint_manager", "constrained_smc_ros.manager_node", (
    Param("executor", "string", "events", "events or single", rule="events or single"),
    Param("joints", "string_array", None,
          "controlled joint names, in command order (default: joint1, joint2; with waypoints_file: the "
          "file's joints)", rule="non-empty, unique; 2 for Table I; the file's joints with waypoints_file"),
    Param("waypoints_file", "string", "", "joint-space waypoint file (YAML); '' = the paper's Table I"),
    Param("waypoint_names", "string_array", [w[0] for w in PAPER_WAYPOINTS], "waypoint names; the first is the start",
          rule="as many as waypoints_x, waypoints_y", only=PAPER),
    Param("waypoints_x", "double_array", [w[1] for w in PAPER_WAYPOINTS], "x (m), Table I", unit="m", only=PAPER),
    Param("waypoints_y", "double_array", [w[2] for w in PAPER_WAYPOINTS], "y (m), Table I", unit="m", only=PAPER),
    Param("switch_distance", "double", PAPER_SWITCH_DISTANCE_M, "switch to the next waypoint below this (m)", unit="m",
          check=POSITIVE, only=PAPER),
    Param("funnel_a_c", "double", PAPER_FUNNEL_A_C, "a_c of eq. (61)", unit="deg/s per rad^2", check=POSITIVE,
          only=PAPER),
    Param("funnel_b_c", "double", PAPER_FUNNEL_B_C, "b_c of eq. (61) (deg/s)", unit="deg/s", check=POSITIVE,
          only=PAPER),
    Param("payload_at", "string", "B", "waypoint where the payload is picked up ('' = none)", only=PAPER),
    Param("payload_force", "double", PAPER_PAYLOAD_FORCE_N, "F_y (N) of eq. (71)", unit="N", check=FINITE, only=PAPER),
    *(Param("model." + k, "double", v, f"model {k}, Table II", rule=MODEL_RULES[k], only=PAPER)
      for k, v in MODEL_DEFAULTS.items()),
    Param("velocity_limits", "any", None,
          "per joint (rad/s), e.g. the URDF's <limit velocity>; the velocity ratio is taken against "
          "min(l_j, limit_j); 0 = none for that joint", unit="rad/s", rule="one per joint, >= 0"),
    Param("position_lower", "any", None,
          "per joint (rad), e.g. the URDF's <limit lower> (its soft limit where given): with position_upper, a "
          "goal outside the range less position_margin is refused at load, and the status reports "
          "min_position_margin_rad; a joint with lower >= upper (0, 0) has no range", unit="rad",
          rule="one per joint, with position_upper"),
    Param("position_upper", "any", None, "per joint (rad), e.g. the URDF's <limit upper>", unit="rad",
          rule="one per joint, with position_lower"),
    Param("position_margin", "double", 0.005,
          "a goal must lie this far inside its joint's range (rad): the controller's position_limits.margin",
          unit="rad", check=NON_NEGATIVE),
    Param("keep_running", "bool", False, "stay alive after the last waypoint"),
    Param("summary_path", "string", "", "write the final status as JSON here"),
    Param("wait_for_brake_release", "bool", True, "start the clock at brake release"),
    Param("status_period", "double", 1.0, "period of the progress log line and status message (s)", unit="s",
          check=POSITIVE),
    Param("min_subscribers", "integer", 1,
          "start when joint_reference and velocity_bounds have this many subscribing nodes"),
    Param("start_timeout", "double", 10.0, "start anyway after this long (s), with a warning", unit="s",
          check=POSITIVE),
    Param("bounds_send_on_delta", "bool", True,
          "publish velocity_bounds only when the controller's view of the funnel needs it (false: on every "
          "joint state)"),
    Param("bounds_heartbeat_s", "double", _SEND.heartbeat_s,
          "longest time between velocity_bounds messages (s); keep it well below the controller's "
          "velocity_bounds_timeout", unit="s", check=POSITIVE),
    Param("bounds_tolerance_rad_s", "double", _SEND.tolerance_rad_s,
          "send when the controller's view of the funnel is this far below it (rad/s)", unit="rad/s", check=POSITIVE),
    Param("bounds_latency_s", "double", _SEND.latency_s,
          "largest advance of the joint-state stamps between the state a bound message is computed from and "
          "its reception by the controller (s)", unit="s", check=NON_NEGATIVE),
), notes=f"Parameters marked '{PAPER}' are declared only when `waypoints_file` is empty (the paper's Table I).")


@dataclass(frozen=True)
class PaperWaypoints:
    """Table I as parameters: names, Cartesian positions (m), switching distance (m), funnel, payload."""

    names: Tuple[str, ...]
    xs: Tuple[float, ...]
    ys: Tuple[float, ...]
    switch_distance: float
    funnel_a_c: float
    funnel_b_c: float
    payload_at: Optional[str]
    payload_force: float
    model: TwoLinkParams


@dataclass(frozen=True)
class ManagerConfig:
    """The manager's checked parameters (s, rad/s).  ``joints``: as given (None: the default);
    ``paper``: Table I without a waypoint file; ``velocity_limits`` as given (checked per joint
    by :func:`check_velocity_limits` once the joints are known)."""

    executor: str
    joints: Optional[Tuple[str, ...]]
    waypoints_file: str
    paper: Optional[PaperWaypoints]
    velocity_limits: Optional[Tuple[Any, ...]]
    keep_running: bool
    summary_path: str
    wait_for_brake: bool
    status_period: float
    min_subscribers: int
    start_timeout: float
    send_on_delta: bool
    send: SendOnDeltaParams
    position_lower: Optional[Tuple[Any, ...]] = None
    position_upper: Optional[Tuple[Any, ...]] = None
    position_margin: float = 0.005


def _paper(v: Mapping[str, Any]) -> PaperWaypoints:
    names = [str(n) for n in v["waypoint_names"]]
    xs = [float(x) for x in v["waypoints_x"]]
    ys = [float(y) for y in v["waypoints_y"]]
    if not (len(names) == len(xs) == len(ys)):
        raise ParameterError(f"parameters 'waypoint_names', 'waypoints_x', 'waypoints_y' must have equal "
                             f"lengths, got {len(names)}, {len(xs)}, {len(ys)}")
    try:
        model = model_from_values({k: v["model." + k] for k in MODEL_DEFAULTS})
    except ValueError as exc:
        raise ParameterError(f"waypoint parameters: {exc}") from None
    return PaperWaypoints(tuple(names), tuple(xs), tuple(ys), v["switch_distance"], v["funnel_a_c"], v["funnel_b_c"],
                          str(v["payload_at"]) or None, v["payload_force"], model)


def manager_config(values: Mapping[str, Any]) -> ManagerConfig:
    """Check the manager's parameter values; :class:`ParameterError` naming the bad one."""
    v = MANAGER.checked(values)
    joints = v["joints"]
    paper = None
    if not v["waypoints_file"]:
        joints = check_joints("joints", PAPER_JOINTS if joints is None else joints, 2)
        paper = _paper(v)
    try:
        send = SendOnDeltaParams(v["bounds_heartbeat_s"], v["bounds_tolerance_rad_s"], v["bounds_latency_s"])
    except ValueError as exc:
        raise ParameterError(f"parameters 'bounds_*': {exc}") from None
    limits = v["velocity_limits"]
    lo, hi = v["position_lower"], v["position_upper"]
    if (lo is None) != (hi is None):
        raise ParameterError("parameters 'position_lower' and 'position_upper' go together")
    return ManagerConfig(
        position_lower=None if lo is None else tuple(lo), position_upper=None if hi is None else tuple(hi),
        position_margin=v["position_margin"],
        executor=str(v["executor"]), joints=None if joints is None else tuple(str(j) for j in joints),
        waypoints_file=str(v["waypoints_file"]), paper=paper,
        velocity_limits=None if limits is None else tuple(limits), keep_running=bool(v["keep_running"]),
        summary_path=str(v["summary_path"]), wait_for_brake=bool(v["wait_for_brake_release"]),
        status_period=v["status_period"], min_subscribers=int(v["min_subscribers"]),
        start_timeout=v["start_timeout"], send_on_delta=bool(v["bounds_send_on_delta"]), send=send)


def manager_position_range(cfg: ManagerConfig, joints: Sequence[str], seq: Sequencer) -> Optional[PositionRange]:
    """The joints' position ranges from ``position_lower``/``position_upper`` (None without them),
    with the goals of ``seq`` checked against them: :class:`ParameterError` naming the waypoint,
    the joint, the value and the range."""
    if cfg.position_lower is None:
        return None
    n = len(joints)
    try:
        lo = [float(x) for x in cfg.position_lower]
        hi = [float(x) for x in cfg.position_upper]
    except (TypeError, ValueError):
        lo = hi = []
    if len(lo) != n or len(hi) != n or not all(math.isfinite(x) for x in lo + hi):
        raise ParameterError(f"parameters 'position_lower', 'position_upper' must be {n} finite positions each "
                             f"(rad), got {cfg.position_lower!r}, {cfg.position_upper!r}")
    lower = [a if a < b else -math.inf for a, b in zip(lo, hi)]  # lower >= upper: no range
    upper = [b if a < b else math.inf for a, b in zip(lo, hi)]
    try:
        rng = PositionRange(list(joints), lower, upper, cfg.position_margin)
        rng.check_waypoints([(w.name, w.q) for w in seq.waypoints[1:]])
    except ValueError as exc:
        raise ParameterError(f"parameter 'waypoints_file': {exc}" if cfg.waypoints_file
                             else f"waypoint parameters: {exc}") from None
    return rng


def check_velocity_limits(limits: Optional[Sequence[Any]], n: int) -> Optional[List[float]]:
    """``velocity_limits``: None, or n values >= 0 (rad/s; 0 = no limit, stored as inf)."""
    if not limits:
        return None
    try:
        values = [float(v) for v in limits]
    except (TypeError, ValueError):
        raise ParameterError(f"parameter 'velocity_limits' must be numbers, got {limits!r}") from None
    if len(values) != n or not all(math.isfinite(v) and v >= 0.0 for v in values):
        raise ParameterError(f"parameter 'velocity_limits' must be {n} numbers >= 0 (rad/s, 0 = none), "
                             f"got {values}")
    return [v if v > 0.0 else math.inf for v in values]


def manager_sequencer(cfg: ManagerConfig) -> Tuple[List[str], Sequencer]:
    """The controlled joints (command order) and the waypoint sequencer: Table I from the
    parameters, or the joint-space waypoints of ``waypoints_file`` (its joints are the controlled ones)."""
    if cfg.paper is None:
        try:
            seq = JointSpaceSequencer(load_joint_waypoints(cfg.waypoints_file))
        except ValueError as exc:
            raise ParameterError(f"parameter 'waypoints_file': {exc}") from None
        if cfg.joints is not None and list(cfg.joints) != list(seq.joints):
            raise ParameterError(f"parameter 'joints' {list(cfg.joints)} differs from the joints "
                                 f"{list(seq.joints)} of waypoints_file {cfg.waypoints_file!r}")
        return list(seq.joints), seq
    p = cfg.paper
    try:
        waypoints = make_waypoints(list(zip(p.names, p.xs, p.ys)), p.model)
        return list(cfg.joints), WaypointSequencer(waypoints, p.model, p.switch_distance, p.payload_at,
                                                   funnel_a_c=p.funnel_a_c, funnel_b_c=p.funnel_b_c,
                                                   payload_force_n=p.payload_force)
    except ValueError as exc:
        raise ParameterError(f"waypoint parameters: {exc}") from None
