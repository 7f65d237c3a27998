"""What the waypoint manager watches during a run, and its status document (no rclpy).

:class:`RunMonitor` keeps, per joint, the largest ``|qdot_j| / l_j`` against the active
waypoint's funnel bound (eq. 61, lowered to the joint's velocity limit where given), the peak
``|qdot_j|`` (rad/s) and the peak ``|effort_j|`` (N m).  :func:`status_document` assembles the
status the manager publishes on ``manager_status`` and writes as its summary (keys in
:mod:`constrained_smc_ros.ros.manager_node`).
"""

from __future__ import annotations

import math
from typing import Dict, List, Mapping, Optional, Sequence

from constrained_smc_ros.core.position_limits import PositionRange
from constrained_smc_ros.core.sequencers import Sequencer


class RunMonitor:
    """Velocity ratios and peaks of ``n`` joints; ``velocity_limits`` (rad/s, inf = none) or None."""

    def __init__(self, n: int, velocity_limits: Optional[Sequence[float]] = None) -> None:
        self.velocity_limits = None if velocity_limits is None else list(velocity_limits)
        self.max_ratio = [0.0] * n
        self.peak_velocity = [0.0] * n
        self.peak_torque: Optional[List[float]] = None
        #: least distance of each joint to its position range's limits (rad; None without ranges)
        self.min_position_margin: Optional[List[float]] = None
        self._range: Optional[PositionRange] = None

    def watch_positions(self, position_range: PositionRange) -> None:
        """Track each joint's least distance to the limits of ``position_range``."""
        self._range = position_range
        self.min_position_margin = [math.inf] * len(position_range.lower)

    def update_positions(self, q: Sequence[float]) -> None:
        """One joint state's positions (rad), if ranges are watched."""
        if self._range is not None:
            self.min_position_margin = [min(a, b) for a, b in zip(self.min_position_margin, self._range.margins(q))]

    def update(self, bounds: Sequence[float], qd: Sequence[float], eff: Optional[Sequence[float]]) -> None:
        """One joint state: velocities ``qd`` (rad/s) against ``bounds`` (rad/s), efforts ``eff``
        (N m; None or a non-finite one: not counted)."""
        lim = self.velocity_limits
        for j, v in enumerate(qd):
            a = abs(v)
            r = a / (bounds[j] if lim is None else min(bounds[j], lim[j]))
            if r > self.max_ratio[j]:
                self.max_ratio[j] = r
            if a > self.peak_velocity[j]:
                self.peak_velocity[j] = a
        if eff is not None and all(math.isfinite(e) for e in eff):
            if self.peak_torque is None:
                self.peak_torque = [0.0] * len(eff)
            for j, e in enumerate(eff):
                if abs(e) > self.peak_torque[j]:
                    self.peak_torque[j] = abs(e)

    def ratios_text(self) -> str:
        return ", ".join(f"{r:.3f}" for r in self.max_ratio)


def start_offset(start: Sequence[float], q: Sequence[float], joints: Sequence[str],
                 tolerance_rad: float = 0.05) -> Optional[str]:
    """A warning if the robot's first pose ``q`` is more than ``tolerance_rad`` from the start
    waypoint at some joint; None otherwise."""
    errors = [abs(a - b) for a, b in zip(start, q)]
    worst = max(range(len(errors)), key=errors.__getitem__)
    if errors[worst] <= tolerance_rad:
        return None
    return (f"the robot starts {errors[worst]:.3f} rad from the start waypoint at joint {joints[worst]}: "
            "is the simulator's initial position the waypoints' start?")


def status_document(state: str, seq: Sequencer, monitor: RunMonitor, *, joints: Sequence[str], distance: float,
                    t_s: float, t0_stamp_s: Optional[float], waypoints_file: str, rejected: int,
                    simulator: Optional[Mapping[str, object]], bounds_sent: Dict[str, int],
                    bounds_per_s: Optional[float], separation: Optional[Mapping[str, object]] = None
                    ) -> Dict[str, object]:
    """The manager's status (units s, m, rad, rad/s, N m; ``distance`` nan before the first state)."""
    cartesian = seq.distance_unit == "m"
    dist = None if math.isnan(distance) else round(distance, 5)
    ratios = [round(r, 5) for r in monitor.max_ratio]
    payload = seq.payload
    limits = monitor.velocity_limits
    return {
        "state": state,
        "active": None if seq.done else seq.target.name,
        "reached": {n: round(t, 4) for n, t in seq.reached},
        "waypoints": [w.name for w in seq.waypoints[1:]],
        "distance_m": dist if cartesian else None,
        "max_velocity_ratio": ratios,
        "t_s": round(t_s, 4),
        "t0_stamp_s": t0_stamp_s,  # joint-state stamp (s) at which scenario time starts
        "completed": seq.done and max(monitor.max_ratio) < 1.0,
        "joints": list(joints),
        "waypoint_space": "cartesian" if cartesian else "joint",
        "waypoints_file": waypoints_file or None,
        "distance_rad": None if cartesian else dist,
        "max_velocity_ratio_by_joint": dict(zip(joints, ratios)),
        "peak_velocity_rad_s": [round(v, 5) for v in monitor.peak_velocity],
        "peak_torque_nm": None if monitor.peak_torque is None else [round(v, 4) for v in monitor.peak_torque],
        "velocity_limits_rad_s": None if limits is None else [v if math.isfinite(v) else None for v in limits],
        "min_position_margin_rad": None if monitor.min_position_margin is None else
        [round(v, 6) if math.isfinite(v) else None for v in monitor.min_position_margin],
        "payload_at": None if payload is None else payload.at,
        "payload_link": None if payload is None else payload.link,
        "rejected_joint_states": rejected,
        "simulator": simulator,
        "separation": None if separation is None else dict(separation),
        "velocity_bounds_sent": dict(bounds_sent),
        "velocity_bounds_per_s": bounds_per_s,
    }
