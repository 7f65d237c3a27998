"""A recorded run, at the controller rate: what the figures are drawn from.

Filled by the offline simulation directly, or read back from a rosbag2 bag of a ROS run.
Per-joint quantities are stored as tuples of N values, one per controlled joint in command
order (N = 2 for the paper's two-link arm); units rad, rad/s, N m, m, s.

Two kinds of trace:

* the paper's two-link trace (:attr:`Trace.is_paper_two_link`): N = 2, Cartesian waypoints
  (``waypoint_xy``, m) and the end-effector position ``ee`` (m) per sample, drawn as Fig. 2;
* any other arm: ``joint_names`` names the N joints, ``waypoint_q`` holds the joint-space
  waypoints (rad, the start first), ``ee`` is empty per sample and ``waypoint_xy`` is empty.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

Pair = Tuple[float, float]  # the two-link arm's per-joint values (kept for existing annotations)
Row = Tuple[float, ...]  # one value per joint

#: per-sample fields, in the order of :meth:`Trace.append`
FIELDS = ("t", "q", "q_dot", "w", "l_upper", "l_lower", "eta_upper", "eta_lower", "tau", "mode",
          "sigma_r", "sigma_c1", "sigma_c2", "ee")


@dataclass
class Trace:
    """Time series of one run plus its events."""

    waypoint_names: List[str]
    waypoint_xy: List[Pair]
    t: List[float] = field(default_factory=list)
    q: List[Row] = field(default_factory=list)
    q_dot: List[Row] = field(default_factory=list)
    w: List[Row] = field(default_factory=list)
    l_upper: List[Row] = field(default_factory=list)
    l_lower: List[Row] = field(default_factory=list)
    eta_upper: List[Row] = field(default_factory=list)
    eta_lower: List[Row] = field(default_factory=list)
    tau: List[Row] = field(default_factory=list)
    mode: List[Tuple[int, ...]] = field(default_factory=list)
    sigma_r: List[Row] = field(default_factory=list)
    sigma_c1: List[Row] = field(default_factory=list)
    sigma_c2: List[Row] = field(default_factory=list)
    ee: List[Row] = field(default_factory=list)
    t_payload: Optional[float] = None
    t_waypoints: Dict[str, float] = field(default_factory=dict)
    #: the controlled joints in command order ([] = unnamed: "joint 1", "joint 2", ...)
    joint_names: List[str] = field(default_factory=list)
    #: joint-space waypoints (rad), one per name of ``waypoint_names`` ([] = not recorded)
    waypoint_q: List[Row] = field(default_factory=list)
    #: the link the payload is applied at (None: the paper's end-effector force, or no payload)
    payload_link: Optional[str] = None
    #: per sample and joint: 1 where the upper bound in force is the position limit's, 2 the lower,
    #: 3 both, 0 neither (controller_state's position_limited); [] = not recorded
    position_limited: List[Tuple[int, ...]] = field(default_factory=list)

    @classmethod
    def empty(cls, names: Sequence[str], xy: Sequence[Sequence[float]] = (), joint_names: Sequence[str] = (),
              waypoint_q: Sequence[Sequence[float]] = ()) -> "Trace":
        """A trace with no samples yet: waypoint names, their (x, y) in m (the paper's
        trace) or none, the joint names, and the joint-space waypoints (rad) if known."""
        return cls(list(names), [tuple(p) for p in xy], joint_names=list(joint_names),
                   waypoint_q=[tuple(float(v) for v in p) for p in waypoint_q])

    def append(self, t: float, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float],
               l_upper: Sequence[float], l_lower: Sequence[float], eta_upper: Sequence[float],
               eta_lower: Sequence[float], tau: Sequence[float], mode: Sequence[int], sigma_r: Sequence[float],
               sigma_c1: Sequence[float], sigma_c2: Sequence[float], ee: Optional[Sequence[float]] = None) -> None:
        """Add one sample (the arguments follow :data:`FIELDS`): t in s, then per joint, in
        ``joint_names`` order, q (rad), q_dot (rad/s), the set-point w (rad), the bounds and
        manifolds (rad/s, positive magnitudes), tau (N m), the mode, the sliding variables
        (rad/s); ``ee`` the end effector (x, y) in m, or None for an arm without one."""
        self.t.append(t)
        per_joint = (q, q_dot, w, l_upper, l_lower, eta_upper, eta_lower, tau, mode, sigma_r, sigma_c1, sigma_c2)
        for name, values in zip(FIELDS[1:-1], per_joint):
            getattr(self, name).append(tuple(values))
        self.ee.append(() if ee is None else tuple(ee))

    def __len__(self) -> int:
        return len(self.t)

    @property
    def n_joints(self) -> int:
        """N: from the samples, else from ``joint_names`` (0 for an empty unnamed trace)."""
        return len(self.q[0]) if self.q else len(self.joint_names)

    def joint_labels(self) -> List[str]:
        """Axis labels: ``joint j`` (1-based), with the name when it is not ``joint<j>``."""
        out = []
        for j in range(self.n_joints):
            name = self.joint_names[j] if j < len(self.joint_names) else ""
            out.append(f"joint {j + 1}" + (f" ({name})" if name and name != f"joint{j + 1}" else ""))
        return out

    @property
    def is_paper_two_link(self) -> bool:
        """The paper's two-link trace (Fig. 2): two joints, Cartesian waypoints and an end
        effector position in every sample."""
        return (self.n_joints == 2 and len(self.waypoint_xy) == len(self.waypoint_names) > 0
                and all(len(e) == 2 for e in self.ee))
