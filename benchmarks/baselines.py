"""Controllers compared with the paper's in section 6 of benchmarks/run.py (``section_baselines``), all on
the same offline loop.

Each class has the ``step(q, q_dot, w, upper, lower, upper_dot, lower_dot) -> (tau1, tau2)``
interface of :class:`constrained_smc_ros.core.controller.ConstrainedController`, so that
``sim_node.loops.paper.run_scenario(cfg, controller_factory=...)`` runs it through the same plant,
waypoint manager, bound arbiter and funnel monitor (eq. 61).  Units: rad, rad/s, rad/s^2, N m.
"""

from __future__ import annotations

import math
from typing import Callable, List, Optional, Sequence, Tuple

from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.smc import LawOutput
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, computed_torque
from sim_node.loops.paper import ScenarioConfig

#: bound handed to the tracking-only baseline: so large that sigma_c = |y_dot| - eta is never > 0.
UNBOUNDED_RAD_S = 1.0e6


class TrackingOnlyController:
    """Baseline (a): the tracking law (32) of Algorithm 1 alone inside computed torque (62).

    The paper's controller with its constraint laws disabled: every joint gets the bound
    :data:`UNBOUNDED_RAD_S` with zero rate, so ``sigma_c`` never becomes positive and only
    ``u_s,r`` acts.  The offline monitor still measures the velocity against the funnel.
    """

    def __init__(self, cfg: ScenarioConfig, model: TwoLinkParams) -> None:
        self.inner = ConstrainedController(cfg.smc, TwoLinkModel(model), cfg.margin_rad_s)
        self._big = (UNBOUNDED_RAD_S, UNBOUNDED_RAD_S)
        self._zero = (0.0, 0.0)

    @property
    def last(self) -> Tuple[LawOutput, LawOutput]:
        return self.inner.last

    @property
    def last_eta(self) -> Tuple[float, float, float, float]:
        return self.inner.last_eta

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float],
             lower_dot: Sequence[float]) -> Tuple[float, float]:
        big, zero = self._big, self._zero
        return self.inner.step(q, q_dot, w, big, big, zero, zero)


class JointLimiterPDController:
    """Baseline (b): computed-torque PD with velocity and effort saturation, as ros2_control does it.

    ``joint_limits``' saturation limiter clamps the commanded velocity to the joint's velocity
    limit and the commanded effort to its effort limit.  Here the velocity limit is the current
    funnel bound ``[-l_c2, l_c1]`` (eq. 61) and the PD law is written in its cascaded form:

    ``v_cmd = clamp((kp / kd) (w - q), -l_c2, l_c1)``, ``nu = kd (v_cmd - q_dot)``,
    ``tau = clamp(B nu + C q_dot + g, -tau_max, tau_max)`` (computed torque, eq. 62).

    Without the clamps ``nu = kp (w - q) - kd q_dot``, a plain PD law.

    Args:
        kp: position gain (1/s^2); kd: velocity gain (1/s); critically damped for ``kd = 2 sqrt(kp)``.
        effort_limits_nm: per-joint torque clamp.
    """

    def __init__(self, model: TwoLinkParams, kp: float = 400.0, kd: float = 40.0,
                 effort_limits_nm: Sequence[float] = (3000.0, 1500.0)) -> None:
        for name, v in (("kp", kp), ("kd", kd)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        lim = tuple(float(v) for v in effort_limits_nm)
        if len(lim) != 2 or not all(math.isfinite(v) and v > 0.0 for v in lim):
            raise ValueError(f"effort_limits_nm must be two positive numbers, got {effort_limits_nm!r}")
        self.model = model
        self.kp = float(kp)
        self.kd = float(kd)
        self.kv = self.kp / self.kd
        self.effort_limits = lim
        self.velocity_clamps = 0  # control steps with a clamped velocity command
        self.effort_clamps = 0  # control steps with a clamped effort
        self.last: Tuple[LawOutput, LawOutput] = (LawOutput(0.0, 0, 0.0, 0.0, 0.0),) * 2
        self.last_eta: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float],
             lower_dot: Sequence[float]) -> Tuple[float, float]:
        kv, kd = self.kv, self.kd
        nu: List[float] = [0.0, 0.0]
        clamped = False
        for j in (0, 1):
            v = kv * (w[j] - q[j])
            if v > upper[j]:
                v = upper[j]
                clamped = True
            elif v < -lower[j]:
                v = -lower[j]
                clamped = True
            nu[j] = kd * (v - q_dot[j])
        if clamped:
            self.velocity_clamps += 1
        tau1, tau2 = computed_torque(q[0], q[1], q_dot[0], q_dot[1], nu[0], nu[1], self.model)
        l1, l2 = self.effort_limits
        if tau1 > l1 or tau1 < -l1 or tau2 > l2 or tau2 < -l2:
            self.effort_clamps += 1
            tau1 = max(-l1, min(l1, tau1))
            tau2 = max(-l2, min(l2, tau2))
        self.last = (LawOutput(nu[0], 0, 0.0, 0.0, 0.0), LawOutput(nu[1], 0, 0.0, 0.0, 0.0))
        self.last_eta = (upper[0], lower[0], upper[1], lower[1])
        return tau1, tau2


class InstrumentedController:
    """The paper's controller, recording what the theory assumes about ``eta`` along the run.

    Records ``max |eta_dot|`` (eq. 11 needs it ``< etadot_M``), the smallest ``eta`` used
    (eqs. 10, 12 need it ``> eta_m``) and how often :func:`manifold_offset` had to clamp.
    """

    def __init__(self, cfg: ScenarioConfig, model: TwoLinkParams) -> None:
        self.inner = ConstrainedController(cfg.smc, TwoLinkModel(model), cfg.margin_rad_s)
        self.max_eta_dot = 0.0
        self.min_eta = math.inf

    @property
    def last(self) -> Tuple[LawOutput, LawOutput]:
        return self.inner.last

    @property
    def last_eta(self) -> Tuple[float, float, float, float]:
        return self.inner.last_eta

    @property
    def clamp_count(self) -> int:
        return self.inner.clamp_count

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float],
             lower_dot: Sequence[float]) -> Tuple[float, float]:
        tau = self.inner.step(q, q_dot, w, upper, lower, upper_dot, lower_dot)
        m = max(abs(upper_dot[0]), abs(upper_dot[1]), abs(lower_dot[0]), abs(lower_dot[1]))
        if m > self.max_eta_dot:
            self.max_eta_dot = m
        e = min(self.inner.last_eta)
        if e < self.min_eta:
            self.min_eta = e
        return tau


def capture(factory: Callable[[ScenarioConfig, TwoLinkParams], object]
            ) -> Tuple[Callable[[ScenarioConfig, TwoLinkParams], object], List[object]]:
    """Wrap a controller factory so that the built controller can be inspected after the run."""
    built: List[object] = []

    def make(cfg: ScenarioConfig, model: TwoLinkParams) -> object:
        c = factory(cfg, model)
        built.append(c)
        return c

    return make, built


def pd_factory(kp: float = 400.0, kd: float = 40.0, effort_limits_nm: Optional[Sequence[float]] = None
               ) -> Callable[[ScenarioConfig, TwoLinkParams], JointLimiterPDController]:
    """Factory of :class:`JointLimiterPDController` for ``run_scenario``."""
    lim = tuple(effort_limits_nm) if effort_limits_nm is not None else (3000.0, 1500.0)

    def make(cfg: ScenarioConfig, model: TwoLinkParams) -> JointLimiterPDController:
        return JointLimiterPDController(model, kp, kd, lim)

    return make
