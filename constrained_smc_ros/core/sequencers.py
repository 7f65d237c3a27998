"""Waypoint sequencers of Section IV: which waypoint is active, when each is reached, and the
funnel bound of eq. (61) toward it.

Two sequencers share one interface (:class:`Sequencer`):

* :class:`WaypointSequencer`, the paper's scenario: waypoints in Cartesian coordinates (Table I),
  converted to joint set-points by inverse kinematics; the robot moves to the next waypoint once
  the end effector is closer than ``switch_distance_m`` (5 mm in the paper) to the current one.
  The payload (an 80 kg mass, ``F_y = 80 kg * 9.81 m/s^2``) is picked up at WP-B.
* :class:`JointSpaceSequencer`, any arm: waypoints in joint space (a :class:`JointSpaceTask`, read
  from a file by :mod:`constrained_smc_ros.formats.waypoint_file`); a waypoint is reached when
  ``max_j |w_j - q_j| < tolerance_rad``; an optional payload is a weight ``m * 9.81 N`` along
  world ``-z`` at a named link, from the arrival at its waypoint on.

Both bound every joint's velocity by the funnel of eq. (61) toward the active waypoint
(:mod:`constrained_smc_ros.core.funnel`), ``l_j = (a (w_j - q_j)^2 + b) * 2 pi / 360`` rad/s
(``a`` in deg/s per rad^2, ``b`` in deg/s), and give its analytic time derivative (and the
second one, which the manager's send-on-delta needs).

No ROS and no I/O in this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Protocol, Sequence, Tuple, Union

from constrained_smc_ros.core.funnel import funnel_bound
from constrained_smc_ros.core.paper import (
    DEG,
    PAPER_FUNNEL_A_C,
    PAPER_FUNNEL_B_C,
    PAPER_PAYLOAD_FORCE_N,
    PAPER_SWITCH_DISTANCE_M,
)
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, forward_kinematics, inverse_kinematics

#: name of the start waypoint of a joint-space task (its ``start``); no goal may take it
START_NAME = "start"


@dataclass(frozen=True)
class Payload:
    """What is picked up on arrival at waypoint ``at``: a constant force (N) from then on.

    ``link`` None: the paper's two-link model, ``force_n[1]`` is ``F_y`` of eq. (71) at the end
    effector.  Otherwise the force is in the world frame, applied at ``link`` (``mass_kg`` set:
    its weight, ``(0, 0, -mass_kg * 9.81)``).
    """

    at: str
    force_n: Tuple[float, float, float]
    link: Optional[str] = None
    mass_kg: Optional[float] = None


@dataclass(frozen=True)
class Waypoint:
    """A named Cartesian waypoint and its joint-space set-point (rad)."""

    name: str
    x: float
    y: float
    q: Tuple[float, ...]


@dataclass(frozen=True)
class JointWaypoint:
    """A named joint-space waypoint: the set-point ``q`` (rad), one value per controlled joint."""

    name: str
    q: Tuple[float, ...]


AnyWaypoint = Union[Waypoint, JointWaypoint]


def make_waypoints(
    spec: Sequence[Tuple[str, float, float]], model: TwoLinkParams, elbow_negative: bool = True
) -> List[Waypoint]:
    """Convert Cartesian waypoints to joint set-points by inverse kinematics (branch ``q2 < 0``)."""
    if len(spec) < 2:
        raise ValueError(f"need at least two waypoints (a start and a goal), got {len(spec)}")
    names = [s[0] for s in spec]
    if len(set(names)) != len(names):
        raise ValueError(f"waypoint names must be unique, got {names}")
    out = []
    for name, x, y in spec:
        try:
            q = inverse_kinematics(float(x), float(y), model, elbow_negative)
        except ValueError as exc:
            raise ValueError(f"waypoint {name}: {exc}") from None
        out.append(Waypoint(str(name), float(x), float(y), q))
    return out


class Sequencer(Protocol):
    """What the manager (and an offline loop) needs from a waypoint sequence.

    ``waypoints[0]`` is the start (the robot is there at t = 0), the goals follow in order.
    """

    waypoints: List[AnyWaypoint]
    reached: List[Tuple[str, float]]  # (name, t s) of each goal reached, in order
    payload: Optional[Payload]
    distance_unit: str  # "m" (Cartesian) or "rad" (joint space)

    @property
    def done(self) -> bool: ...

    @property
    def target(self) -> AnyWaypoint: ...

    def update(self, t_s: float, q: Sequence[float]) -> Optional[str]: ...

    def distance(self, q: Sequence[float]) -> float: ...

    def bounds(self, q: Sequence[float]) -> List[float]: ...

    def funnel(self, q: Sequence[float], q_dot: Sequence[float]) -> Tuple[List[float], List[float]]: ...

    def funnel_curved(self, q: Sequence[float], q_dot: Sequence[float], q_ddot: Sequence[float]
                      ) -> Tuple[List[float], List[float], List[float]]: ...

    def describe(self) -> str: ...

    def distance_text(self, d: float) -> str: ...


class _FunnelSequencer:
    """The logic both sequencers share: the active goal, switching when :meth:`distance` falls
    below ``tolerance``, and the funnel of eq. (61) toward the active goal, per joint."""

    distance_unit = ""

    def __init__(self, waypoints: Sequence[AnyWaypoint], tolerance: float, funnel_a: float, funnel_b: float,
                 payload: Optional[Payload]) -> None:
        if not (math.isfinite(funnel_a) and funnel_a >= 0.0):
            raise ValueError(f"funnel a must be >= 0 (deg/s per rad^2), got {funnel_a!r}")
        if not (math.isfinite(funnel_b) and funnel_b > 0.0):
            raise ValueError(f"funnel b must be > 0 (deg/s), got {funnel_b!r}")
        names = [w.name for w in waypoints]
        if payload is not None and payload.at not in names[1:]:
            raise ValueError(f"payload_at={payload.at!r} is not one of the goal waypoints {names[1:]}")
        self.waypoints: List[AnyWaypoint] = list(waypoints)
        self.tolerance = tolerance
        self.funnel_a = funnel_a
        self.funnel_b = funnel_b
        self.payload = payload
        self.index = 1  # index of the active goal
        self.reached: List[Tuple[str, float]] = []

    @property
    def payload_at(self) -> Optional[str]:
        """Name of the waypoint where the payload is picked up (None: no payload)."""
        return None if self.payload is None else self.payload.at

    @property
    def done(self) -> bool:
        """True once the last waypoint has been reached."""
        return self.index >= len(self.waypoints)

    @property
    def target(self) -> AnyWaypoint:
        """The active goal (the last one once done)."""
        return self.waypoints[min(self.index, len(self.waypoints) - 1)]

    def distance(self, q: Sequence[float]) -> float:  # pragma: no cover - overridden
        """Distance to the active goal, in :attr:`distance_unit`."""
        raise NotImplementedError

    def update(self, t_s: float, q: Sequence[float]) -> Optional[str]:
        """Advance when :meth:`distance` is below the tolerance; return the reached name."""
        if self.done:
            return None
        if self.distance(q) < self.tolerance:
            name = self.waypoints[self.index].name
            self.reached.append((name, t_s))
            self.index += 1
            return name
        return None

    def bounds(self, q: Sequence[float], a_c: Optional[float] = None, b_c: Optional[float] = None) -> List[float]:
        """Funnel bound l_j of eq. (61) toward the active goal, rad/s, per joint."""
        a = self.funnel_a if a_c is None else a_c
        b = self.funnel_b if b_c is None else b_c
        target = self.target.q
        return [funnel_bound(target[j], q[j], a, b) for j in range(len(target))]

    def funnel(self, q: Sequence[float], q_dot: Sequence[float], a_c: Optional[float] = None,
               b_c: Optional[float] = None) -> Tuple[List[float], List[float]]:
        """Funnel bounds (eq. 61, rad/s) toward the active goal and their time derivatives
        (rad/s^2), per joint.  ``a_c``, ``b_c`` override the sequencer's funnel."""
        a = self.funnel_a if a_c is None else a_c
        b = self.funnel_b if b_c is None else b_c
        bounds: List[float] = []
        rates: List[float] = []
        for w, x, v in zip(self.target.q, q, q_dot):  # funnel_bound(), funnel_bound_rate() written out
            e = w - x
            bounds.append((a * e * e + b) * DEG)  # eq. (61)
            rates.append(-2.0 * a * e * v * DEG)  # its derivative along the motion
        return bounds, rates

    def funnel_curved(self, q: Sequence[float], q_dot: Sequence[float], q_ddot: Sequence[float]
                      ) -> Tuple[List[float], List[float], List[float]]:
        """:meth:`funnel` and the second time derivatives of its bounds (rad/s^3, per joint,
        :func:`funnel_bound_curvature`) for the joint accelerations ``q_ddot`` (rad/s^2)."""
        a, b = self.funnel_a, self.funnel_b
        bounds: List[float] = []
        rates: List[float] = []
        curvatures: List[float] = []
        for w, x, v, acc in zip(self.target.q, q, q_dot, q_ddot):  # the three functions written out
            e = w - x
            bounds.append((a * e * e + b) * DEG)
            rates.append(-2.0 * a * e * v * DEG)
            curvatures.append(2.0 * a * (v * v - e * acc) * DEG)
        return bounds, rates, curvatures

    def distance_text(self, d: float) -> str:
        """``d`` (in :attr:`distance_unit`) for a log line."""
        return f"{d * 1e3:7.1f} mm" if self.distance_unit == "m" else f"{d:7.4f} rad"


class WaypointSequencer(_FunnelSequencer):
    """The paper's Cartesian waypoints (Table I): which one is active and when each is reached.

    The first waypoint is the start (the robot is there at t = 0); the goals are the others, in
    order.  :meth:`update` is called with the measured joint angles and returns the name of a
    waypoint reached at that instant (end effector within ``switch_distance_m``), or ``None``.
    """

    distance_unit = "m"

    def __init__(
        self,
        waypoints: Sequence[Waypoint],
        model: TwoLinkParams,
        switch_distance_m: float = PAPER_SWITCH_DISTANCE_M,
        payload_at: Optional[str] = "B",
        *,
        funnel_a_c: float = PAPER_FUNNEL_A_C,
        funnel_b_c: float = PAPER_FUNNEL_B_C,
        payload_force_n: float = PAPER_PAYLOAD_FORCE_N,
    ) -> None:
        if not (math.isfinite(switch_distance_m) and switch_distance_m > 0.0):
            raise ValueError(f"switch_distance_m must be > 0, got {switch_distance_m!r}")
        payload = None if payload_at is None else Payload(payload_at, (0.0, float(payload_force_n), 0.0))
        super().__init__(waypoints, switch_distance_m, funnel_a_c, funnel_b_c, payload)
        self.model = model
        self.switch_distance_m = switch_distance_m

    def distance(self, q: Sequence[float]) -> float:
        """Euclidean distance of the end effector to the active goal, m."""
        x, y = forward_kinematics(q[0], q[1], self.model)
        t = self.target
        return math.hypot(x - t.x, y - t.y)

    distance_m = distance

    def describe(self) -> str:
        """The waypoints for a log line."""
        return ", ".join(f"{w.name} ({w.x:.3f}, {w.y:.3f}) m" for w in self.waypoints)


@dataclass(frozen=True)
class JointSpaceTask:
    """A joint-space task, as a checked waypoint file gives it
    (:func:`~constrained_smc_ros.formats.waypoint_file.parse_joint_waypoints`): angles in rad,
    funnel ``a`` in deg/s per rad^2 and ``b`` in deg/s (eq. 61), ``goals`` without the start,
    ``source`` the file's name for messages."""

    joints: Tuple[str, ...]
    start: Tuple[float, ...]
    tolerance_rad: float
    funnel_a: float
    funnel_b: float
    goals: Tuple[JointWaypoint, ...]
    payload: Optional[Payload]
    source: str = "<waypoints>"


class JointSpaceSequencer(_FunnelSequencer):
    """Joint-space waypoints: reached when ``max_j |w_j - q_j| < tolerance_rad``; the funnel of
    eq. (61) per joint with the file's ``a``, ``b``.  ``waypoints[0]`` is the file's start,
    named :data:`START_NAME`."""

    distance_unit = "rad"

    def __init__(self, task: JointSpaceTask) -> None:
        if not (math.isfinite(task.tolerance_rad) and task.tolerance_rad > 0.0):
            raise ValueError(f"tolerance_rad must be > 0, got {task.tolerance_rad!r}")
        super().__init__([JointWaypoint(START_NAME, tuple(task.start)), *task.goals], task.tolerance_rad,
                         task.funnel_a, task.funnel_b, task.payload)
        self.task = task
        self.joints: Tuple[str, ...] = tuple(task.joints)

    def distance(self, q: Sequence[float]) -> float:
        """Largest joint error to the active goal, ``max_j |w_j - q_j|``, rad."""
        d = 0.0
        for w, x in zip(self.target.q, q):  # once per state: a loop, not a generator
            e = w - x if w >= x else x - w
            if e > d or e != e:  # a NaN stays (never "reached")
                d = e
        return d

    def describe(self) -> str:
        """The joints and waypoints for a log line."""
        parts = []
        for w in self.waypoints:
            text = f"{w.name} [" + ", ".join(f"{v:.3f}" for v in w.q) + "] rad"
            if self.payload is not None and w.name == self.payload.at:
                text += f" (payload {self.payload.mass_kg:g} kg at {self.payload.link})"
            parts.append(text)
        return f"joints {list(self.joints)}: " + ", ".join(parts)
