"""A recorded run, at the controller rate: what the figures are drawn from.

Filled by the offline simulation directly, or read back from a rosbag2 bag of a ROS run.
Per-joint quantities are stored as lists of 2-tuples; units rad, rad/s, N m, m, s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

Pair = Tuple[float, float]

#: per-sample fields, in the order of :meth:`Trace.append`
FIELDS = ("t", "q", "q_dot", "w", "l_upper", "l_lower", "eta_upper", "eta_lower", "tau", "mode",
          "sigma_r", "sigma_c1", "sigma_c2", "ee")


@dataclass
class Trace:
    """Time series of one run plus its events."""

    waypoint_names: List[str]
    waypoint_xy: List[Pair]
    t: List[float] = field(default_factory=list)
    q: List[Pair] = field(default_factory=list)
    q_dot: List[Pair] = field(default_factory=list)
    w: List[Pair] = field(default_factory=list)
    l_upper: List[Pair] = field(default_factory=list)
    l_lower: List[Pair] = field(default_factory=list)
    eta_upper: List[Pair] = field(default_factory=list)
    eta_lower: List[Pair] = field(default_factory=list)
    tau: List[Pair] = field(default_factory=list)
    mode: List[Tuple[int, int]] = field(default_factory=list)
    sigma_r: List[Pair] = field(default_factory=list)
    sigma_c1: List[Pair] = field(default_factory=list)
    sigma_c2: List[Pair] = field(default_factory=list)
    ee: List[Pair] = field(default_factory=list)
    t_payload: Optional[float] = None
    t_waypoints: Dict[str, float] = field(default_factory=dict)

    @classmethod
    def empty(cls, names: Sequence[str], xy: Sequence[Pair]) -> "Trace":
        """A trace with no samples yet."""
        return cls(list(names), [tuple(p) for p in xy])

    def append(self, t: float, q: Pair, q_dot: Pair, w: Pair, l_upper: Sequence[float],
               l_lower: Sequence[float], eta_upper: Pair, eta_lower: Pair, tau: Pair,
               mode: Tuple[int, int], sigma_r: Pair, sigma_c1: Pair, sigma_c2: Pair, ee: Pair) -> None:
        """Add one sample (the arguments follow :data:`FIELDS`)."""
        self.t.append(t)
        self.q.append(q)
        self.q_dot.append(q_dot)
        self.w.append(w)
        self.l_upper.append((l_upper[0], l_upper[1]))
        self.l_lower.append((l_lower[0], l_lower[1]))
        self.eta_upper.append(eta_upper)
        self.eta_lower.append(eta_lower)
        self.tau.append(tau)
        self.mode.append(mode)
        self.sigma_r.append(sigma_r)
        self.sigma_c1.append(sigma_c1)
        self.sigma_c2.append(sigma_c2)
        self.ee.append(ee)

    def __len__(self) -> int:
        return len(self.t)
