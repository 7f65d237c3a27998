"""The MIMO constrained controller of Section IV: Algorithm 1 per joint inside computed torque.

``tau = B(q) nu + C(q, qdot) qdot + g(q)`` (eq. 62) with ``nu_j`` from Algorithm 1 (eqs. 63-65).
Each joint's manifolds sit ``margin`` below its bounds: ``eta_j = l_j - margin`` (eq. 66).

Units: rad, rad/s, rad/s^2, N m.  No ROS and no I/O in this module.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

from .smc import LawOutput, SmcParams, control_law_detail
from .two_link import TwoLinkParams, computed_torque
from .waypoints import PAPER_MARGIN_RAD_S


def manifold_offset(bound_rad_s: float, margin_rad_s: float, eta_floor_rad_s: float) -> Tuple[float, bool]:
    """``eta = l - margin`` (eq. 66), kept above ``eta_floor`` (eq. 10); returns ``(eta, clamped)``.

    When ``l - margin`` would fall to the floor, the margin shrinks so that ``eta`` stays at the
    floor (the theory still holds, with less distance to the bound).  When the bound itself is
    at or below the floor, no ``eta`` satisfies eq. (10); ``eta = l / 2`` keeps the manifold under
    the bound (the velocity stays admissible) while the convergence proof no longer applies.
    """
    eta = bound_rad_s - margin_rad_s
    if eta > eta_floor_rad_s:
        return eta, False
    if bound_rad_s > eta_floor_rad_s:
        return eta_floor_rad_s, True
    return 0.5 * bound_rad_s, True


class TwoLinkConstrainedController:
    """Two joints, each with its own :class:`SmcParams`, wrapped by computed torque (eq. 62).

    Args:
        params: one ``SmcParams`` for both joints or one per joint.
        model: the nominal robot model used by computed torque.
        margin_rad_s: ``l - eta`` of eq. (66), > 0.
        eta_floor_rad_s: lowest ``eta`` used; default ``1.02 * eta_min`` (eq. 10 needs ``eta > eta_m``).
        effort_limits_nm: optional per-joint torque saturation; the guarantee then holds only while
            the law's demand stays inside the limits.
    """

    n_joints = 2

    def __init__(
        self,
        params: "SmcParams | Sequence[SmcParams]",
        model: Optional[TwoLinkParams] = None,
        margin_rad_s: float = PAPER_MARGIN_RAD_S,
        eta_floor_rad_s: Optional[float] = None,
        effort_limits_nm: Optional[Sequence[float]] = None,
    ) -> None:
        if isinstance(params, SmcParams):
            params = (params, params)
        params = tuple(params)
        if len(params) != 2 or not all(isinstance(p, SmcParams) for p in params):
            raise ValueError("params must be one SmcParams or a sequence of two")
        if not (math.isfinite(margin_rad_s) and margin_rad_s > 0.0):
            raise ValueError(f"margin_rad_s must be > 0, got {margin_rad_s!r}")
        self.params = params
        self.model = model if model is not None else TwoLinkParams()
        self.margin_rad_s = float(margin_rad_s)
        if eta_floor_rad_s is None:
            self.eta_floor = tuple(1.02 * p.eta_min for p in params)
        else:
            if not (math.isfinite(eta_floor_rad_s) and eta_floor_rad_s > 0.0):
                raise ValueError(f"eta_floor_rad_s must be > 0, got {eta_floor_rad_s!r}")
            for p in params:
                if eta_floor_rad_s <= p.eta_min:
                    raise ValueError(
                        f"eta_floor_rad_s must be > eta_min={p.eta_min} (eq. 10), got {eta_floor_rad_s!r}"
                    )
            self.eta_floor = (float(eta_floor_rad_s),) * 2
        if effort_limits_nm is not None:
            limits = tuple(float(v) for v in effort_limits_nm)
            if len(limits) != 2 or not all(math.isfinite(v) and v > 0.0 for v in limits):
                raise ValueError(f"effort_limits_nm must be two positive numbers, got {effort_limits_nm!r}")
            self.effort_limits: Optional[Tuple[float, float]] = limits
        else:
            self.effort_limits = None
        self.saturation_count = 0
        self.clamp_count = 0
        self.last: Tuple[LawOutput, LawOutput] = (LawOutput(0.0, 0, 0.0, 0.0, 0.0),) * 2
        self.last_eta: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def set_params(self, params: "SmcParams | Sequence[SmcParams]") -> None:
        """Swap gains and boundary layers; they take effect at the next :meth:`step`."""
        if isinstance(params, SmcParams):
            params = (params, params)
        params = tuple(params)
        if len(params) != 2 or not all(isinstance(p, SmcParams) for p in params):
            raise ValueError("params must be one SmcParams or a sequence of two")
        self.params = params

    def step(
        self,
        q: Sequence[float],
        q_dot: Sequence[float],
        w: Sequence[float],
        upper: Sequence[float],
        lower: Sequence[float],
        upper_dot: Sequence[float],
        lower_dot: Sequence[float],
    ) -> Tuple[float, float]:
        """One control step: joint torques (N m) from the state and the effective bounds.

        ``upper``/``lower`` are the bound magnitudes ``l_c1``, ``l_c2`` per joint (rad/s),
        ``upper_dot``/``lower_dot`` their time derivatives (rad/s^2).
        """
        margin = self.margin_rad_s
        eu1, cu1 = manifold_offset(upper[0], margin, self.eta_floor[0])
        el1, cl1 = manifold_offset(lower[0], margin, self.eta_floor[0])
        eu2, cu2 = manifold_offset(upper[1], margin, self.eta_floor[1])
        el2, cl2 = manifold_offset(lower[1], margin, self.eta_floor[1])
        if cu1 or cl1 or cu2 or cl2:
            self.clamp_count += 1
        # eq. (66): eta_dot = l_dot (the margin is constant).
        r1 = control_law_detail(q[0], q_dot[0], w[0], eu1, el1, upper_dot[0], lower_dot[0], self.params[0])
        r2 = control_law_detail(q[1], q_dot[1], w[1], eu2, el2, upper_dot[1], lower_dot[1], self.params[1])
        self.last = (r1, r2)
        self.last_eta = (eu1, el1, eu2, el2)
        tau1, tau2 = computed_torque(q[0], q[1], q_dot[0], q_dot[1], r1[0], r2[0], self.model)  # eq. (62)
        lim = self.effort_limits
        if lim is not None:
            if tau1 > lim[0] or tau1 < -lim[0] or tau2 > lim[1] or tau2 < -lim[1]:
                self.saturation_count += 1
                tau1 = max(-lim[0], min(lim[0], tau1))
                tau2 = max(-lim[1], min(lim[1], tau2))
        return tau1, tau2
