"""The MIMO constrained controller of Section IV: Algorithm 1 per joint inside computed torque.

``tau = M(q) nu + C(q, qdot) qdot + g(q)`` (eq. 62, general form, from a
:class:`~constrained_smc_ros.models.RobotModel`) with ``nu_j`` from Algorithm 1 (eqs. 63-65),
one channel per joint.  Each joint's manifolds sit ``margin_j`` below its bounds:
``eta_j = l_j - margin_j`` (eq. 66).

Units: rad, rad/s, rad/s^2, N m.  No ROS and no I/O in this module.
"""

from __future__ import annotations

import math
from array import array
from typing import List, Optional, Sequence, Tuple

from constrained_smc_ros.core import compiled
from constrained_smc_ros.core.checks import per_joint, positive_values
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S
from constrained_smc_ros.core.smc import LawOutput, SmcParams, law_step
from constrained_smc_ros.models import RobotModel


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


class ConstrainedController:
    """``model.nv`` channels of Algorithm 1, each with its own :class:`SmcParams`, wrapped by
    computed torque (eq. 62).

    Args:
        params: one ``SmcParams`` for every joint or one per joint.
        model: the nominal robot model (its joint order is the command order).
        margin_rad_s: ``l - eta`` of eq. (66), > 0: one value or one per joint.
        eta_floor_rad_s: lowest ``eta`` used; default ``1.02 * eta_min`` (eq. 10 needs ``eta > eta_m``).
        effort_limits_nm: optional per-joint torque saturation; the guarantee then holds only while
            the law's demand stays inside the limits.
        use_compiled: run the channels' loop in C (:mod:`constrained_smc_ros.core.compiled`, bit for bit
            the Python loop); ``None`` (default) uses it where it was built, ``False`` never.

    After a :meth:`step`, ``last_eta`` holds (eta upper, eta lower) per joint and ``last_nu`` the
    virtual inputs (rad/s, rad/s^2), as arrays of doubles that each step overwrites.
    """

    def __init__(
        self,
        params: "SmcParams | Sequence[SmcParams]",
        model: RobotModel,
        margin_rad_s: "float | Sequence[float]" = PAPER_MARGIN_RAD_S,
        eta_floor_rad_s: Optional[float] = None,
        effort_limits_nm: Optional[Sequence[float]] = None,
        use_compiled: Optional[bool] = None,
    ) -> None:
        if not isinstance(model, RobotModel):
            raise ValueError(f"model must be a RobotModel, got {type(model).__name__}")
        self.model = model
        self.n_joints = n = model.nv
        if use_compiled and compiled.ALGORITHM1 is None:
            raise ValueError("use_compiled=True but constrained_smc_ros.core._algorithm1 is not built "
                             "(see constrained_smc_ros.core.compiled)")
        fast = compiled.ALGORITHM1 if use_compiled is not False else None
        self._compiled = fast.channels_step if fast is not None else None
        self.set_params(params)
        self.margin = positive_values("margin_rad_s", per_joint("margin_rad_s", margin_rad_s, n))
        if eta_floor_rad_s is not None:
            if not (math.isfinite(eta_floor_rad_s) and eta_floor_rad_s > 0.0):
                raise ValueError(f"eta_floor_rad_s must be > 0, got {eta_floor_rad_s!r}")
            for p in self.params:
                if eta_floor_rad_s <= p.eta_min:
                    raise ValueError(
                        f"eta_floor_rad_s must be > eta_min={p.eta_min} (eq. 10), got {eta_floor_rad_s!r}")
            self.eta_floor = (float(eta_floor_rad_s),) * n
        self._update_channels()
        if effort_limits_nm is not None:
            limits = tuple(float(v) for v in effort_limits_nm)
            if len(limits) != n or not all(v > 0.0 for v in limits):
                raise ValueError(f"effort_limits_nm must be {n} values > 0 (inf = none), got {effort_limits_nm!r}")
            self.effort_limits: Optional[Tuple[float, ...]] = limits
        else:
            self.effort_limits = None
        self.saturation_count = 0
        self.clamp_count = 0
        self.peak_torque = [0.0] * n  # max |tau_j| commanded so far, N m (before saturation)
        self._out = array("d", bytes(8 * 5 * n))  # (u, mode, sigma_r, sigma_c1, sigma_c2) per joint
        self.last_eta = array("d", bytes(8 * 2 * n))  # eta upper, eta lower per joint, rad/s
        self.last_nu = array("d", bytes(8 * n))  # the virtual inputs nu of the last step, rad/s^2
        self._joints = range(n)

    @property
    def uses_compiled(self) -> bool:
        """Whether :meth:`step` runs the compiled loop."""
        return self._compiled is not None

    @property
    def last(self) -> List[LawOutput]:
        """Algorithm 1's output of the last step per joint (input, mode, sliding variables)."""
        o = self._out
        return [LawOutput(o[k], int(o[k + 1]), o[k + 2], o[k + 3], o[k + 4]) for k in range(0, len(o), 5)]

    def set_params(self, params: "SmcParams | Sequence[SmcParams]") -> None:
        """Swap gains and boundary layers (and the eta floor ``1.02 eta_min``); they take effect
        at the next :meth:`step`."""
        n = self.model.nv
        seq = per_joint("params", params, n)
        if not all(isinstance(p, SmcParams) for p in seq):
            raise ValueError(f"params must be one SmcParams or {n}")
        self.params = seq
        self.eta_floor = tuple(1.02 * p.eta_min for p in seq)
        self._update_channels()

    def set_margin(self, margin_rad_s: "float | Sequence[float]") -> None:
        """Set ``l - eta`` of eq. (66), rad/s (one value or one per joint)."""
        self.margin = positive_values("margin_rad_s", per_joint("margin_rad_s", margin_rad_s, self.n_joints))
        self._update_channels()

    def _update_channels(self) -> None:
        """(margin, eta floor, params) per joint, as the hot loop of :meth:`step` reads them."""
        margin = getattr(self, "margin", None)  # None while __init__ has not set it yet
        if margin is not None:
            self._channels = tuple(zip(margin, self.eta_floor, self.params))
            # the same per joint for the compiled loop: margin, floor, law_coefficients (11 doubles)
            self._table = array("d", [v for m, f, p in self._channels for v in (m, f, *p.law_coefficients)])

    def step(
        self,
        q: Sequence[float],
        q_dot: Sequence[float],
        w: Sequence[float],
        upper: Sequence[float],
        lower: Sequence[float],
        upper_dot: Sequence[float],
        lower_dot: Sequence[float],
    ) -> List[float]:
        """One control step: joint torques (N m) from the state and the effective bounds.

        ``upper``/``lower`` are the bound magnitudes ``l_c1``, ``l_c2`` per joint (rad/s),
        ``upper_dot``/``lower_dot`` their time derivatives (rad/s^2).
        """
        nu = self.last_nu
        if self._compiled is not None:  # _step_channels in C (constrained_smc_ros.core.compiled)
            clamped = self._compiled(q, q_dot, w, upper, lower, upper_dot, lower_dot, self._table, self._out,
                                     self.last_eta, nu)
        else:
            clamped = self._step_channels(q, q_dot, w, upper, lower, upper_dot, lower_dot)
        if clamped:
            self.clamp_count += 1
        tau = self.model.computed_torque(q, q_dot, nu)  # eq. (62)
        peak = self.peak_torque
        lim = self.effort_limits
        saturated = False
        for j in self._joints:
            t = tau[j]
            a = t if t >= 0.0 else -t
            if a > peak[j]:
                peak[j] = a
            if lim is not None and a > lim[j]:
                saturated = True
                tau[j] = lim[j] if t > 0.0 else -lim[j]
        if saturated:
            self.saturation_count += 1
        return tau

    def _step_channels(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float],
                       upper: Sequence[float], lower: Sequence[float], upper_dot: Sequence[float],
                       lower_dot: Sequence[float]) -> bool:
        """Eq. (66) and Algorithm 1 per joint into ``_out``, ``last_eta``, ``last_nu`` (the Python
        reference of ``_algorithm1.channels_step``); returns whether an eta was clamped."""
        out, eta, nu = self._out, self.last_eta, self.last_nu
        law = law_step
        clamped = False
        j = 0
        for qj, vj, wj, lu, ll, lud, lld, (m, f, p) in zip(q, q_dot, w, upper, lower, upper_dot, lower_dot,
                                                            self._channels):
            # eq. (66), manifold_offset() written out (the hot loop): eta = l - margin above the floor
            eu = lu - m
            if eu <= f:
                eu = f if lu > f else 0.5 * lu
                clamped = True
            el = ll - m
            if el <= f:
                el = f if ll > f else 0.5 * ll
                clamped = True
            # eq. (66): eta_dot = l_dot (the margin is constant).
            u, mode, sr, s1, s2 = law(qj, vj, wj, eu, el, lud, lld, p)
            k = 5 * j
            out[k], out[k + 1], out[k + 2], out[k + 3], out[k + 4] = u, mode, sr, s1, s2
            eta[2 * j] = eu
            eta[2 * j + 1] = el
            nu[j] = u
            j += 1
        if j != self.n_joints:
            raise ValueError(f"step needs {self.n_joints} values per argument, got fewer")
        return clamped
