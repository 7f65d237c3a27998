"""The closed loop of the comparison: any controller with the ``step(q, qdot, w, upper, lower,
upper_dot, lower_dot) -> tau`` interface on a :class:`~benchmarks.field_baselines.cases.Rig`, and the
metrics of issue 21 measured at every plant step.

Per control period (as :func:`sim_node.loops.paper.run_scenario` and :func:`sim_node.loops.arm.run_arm`):
the sequencer switches waypoints (and the payload is picked up), the funnel of eq. (61) goes to the
``BoundArbiter`` (source ``velocity_bounds``, 4N layout with its rates; the lower half times the case's
fraction ``f``, not below the funnel's floor ``b``), a monitor's cut goes to source ``monitor``, the
controller gets the effective bounds and returns the torque, which the plant holds for the period
(or receives late, with a delay).  With ``smc`` and the ``base`` case this loop gives the metrics of
``run_scenario`` / ``run_arm`` exactly.

The bound in force, checked at every plant step: ``l_u,j = min(l_j, limit_j, cut_j)`` and
``l_l,j = min(max(f l_j, b), limit_j, cut_j)`` with ``l_j`` the funnel of the active waypoint at that
step's state, ``limit_j`` the URDF's velocity limit, ``cut_j`` the monitor's bound while it is held; a step is
over when ``qdot_j >= l_u,j`` or ``-qdot_j >= l_l,j`` for some joint.

Metrics (one dict per run): ``states_over`` (plant steps over), ``time_over_s`` (their duration),
``max_velocity_ratio`` (max over steps and joints of ``qdot_j / l_u,j`` or ``-qdot_j / l_l,j``),
``t_finish_s`` (when the last waypoint was reached; None: not reached), ``peak_torque_ratio``
(max ``|tau_j| / E_j`` of the commanded torque), ``torque_variation_per_s`` (``sum_k sum_j |tau_j(k) -
tau_j(k-1)| / E_j`` over the run, per second of it: chattering, 1/s), ``us_per_cycle_median``/``_p99``
(the controller's ``step``, with its prediction over a delay, ``perf_counter_ns``), ``reached``.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

from benchmarks.field_baselines.cases import CUT_AT_S, Case, Rig, funnel_floor_rad_s
from constrained_smc_ros.core.paper import DEG
from sim_node.loops.delay import DelayedActuation, DelaySettings


@dataclass
class RunTrace:
    """Per control period: time (s), joint velocities and the bounds in force (rad/s)."""

    t: List[float] = field(default_factory=list)
    qd: List[List[float]] = field(default_factory=list)
    upper: List[List[float]] = field(default_factory=list)
    lower: List[List[float]] = field(default_factory=list)


def percentile(values: List[float], p: float) -> float:
    """The ``p``-th percentile (nearest rank) of ``values``."""
    s = sorted(values)
    return s[min(len(s) - 1, max(0, int(math.ceil(p / 100.0 * len(s))) - 1))]


def run_case(rig: Rig, case: Case, make_controller: Callable[[Rig, Case], object], predict: bool = False,
             record: bool = False) -> "tuple[Dict[str, object], Optional[RunTrace]]":
    """Run one method on one case; ``predict``: the controller predicts over the delay (this
    controller's compensation).  Returns the metrics and, if ``record``, the trace."""
    ctrl = make_controller(rig, case)
    announce = not case.unannounced
    n, h, n_sub, period = rig.n, rig.plant_step_s, rig.n_sub, rig.period_s
    settings = DelaySettings(delay_s=case.delay_ms * 1e-3)
    actuation = DelayedActuation(settings, h) if settings.active else None
    predictor = settings.predictor(rig.model, period) if predict else None
    if actuation is not None:
        rig.set_brake(True)  # until the first command takes effect
    seq, arb = rig.seq, rig.arbiter
    a_c, b_c, lf = rig.funnel_a, rig.funnel_b, case.lower_fraction
    limits = rig.monitor_limits
    effort = rig.effort_limits
    inf = math.inf
    cut = [inf] * n
    cut_at = case.cut_at_s if case.cut_at_s is not None else CUT_AT_S["paper" if rig.robot == "paper" else "arm"]
    cut_state = 0 if case.bound_cut is not None else 2  # 0: before, 1: held, 2: cleared or none
    floor = funnel_floor_rad_s(rig)  # b of eq. (61): the asymmetric lower bound stays above it
    cut_floor = (case.bound_cut or 0.0) * floor
    ratio = 0.0
    over = 0
    peak = [0.0] * n
    variation = 0.0
    prev: Optional[List[float]] = None
    costs: List[float] = []
    trace = RunTrace() if record else None
    q, qd = rig.state()
    t_end = rig.duration_s + 1e-12
    clock = time.perf_counter_ns
    k = 0
    while True:
        t = k * period
        if t > t_end:
            break
        reached = seq.update(t, q)
        if reached is not None:
            rig.reach(reached, announce)
        if seq.done:
            break
        w = list(seq.target.q)
        bounds, rates = seq.funnel(q, qd, a_c, b_c)  # eq. (61)
        if lf == 1.0:
            arb.update("velocity_bounds", t, bounds + bounds + rates + rates)
        else:
            low = [lf * b if lf * b > floor else floor for b in bounds]
            arb.update("velocity_bounds", t, bounds + low + rates
                       + [lf * r if lf * b > floor else 0.0 for b, r in zip(bounds, rates)])
        if cut_state == 0 and t >= cut_at - 1e-12:
            cut = [max(case.bound_cut * abs(v), cut_floor) for v in qd]
            arb.update("monitor", t, cut + cut)  # one message, every bound
            cut_state, t_clear = 1, t + case.cut_hold_s
        elif cut_state == 1 and t >= t_clear - 1e-12:
            arb.update("monitor", t, [])  # cleared
            cut = [inf] * n
            cut_state = 2
        up, lo, upd, lod = arb.effective(t)
        c0 = clock()
        if predictor is None:
            tau = ctrl.step(q, qd, w, up, lo, upd, lod)
        else:  # Algorithm 1 on the state predicted to the instant this torque takes effect
            pq, pv = predictor.predict(q, qd, t, t)
            tau = ctrl.step(pq, pv, w, up, lo, upd, lod)
            predictor.record(t, tau)
        costs.append((clock() - c0) * 1e-3)  # the step, and the prediction where there is one
        if not math.isfinite(math.fsum(tau)):
            raise FloatingPointError(f"non-finite torque at t={t:.4f} s: {tau}")
        for j in range(n):
            a = abs(tau[j])
            if a > peak[j]:
                peak[j] = a
            if prev is not None:
                variation += abs(tau[j] - prev[j]) / effort[j]
        prev = list(tau)
        if trace is not None:
            trace.t.append(t)
            trace.qd.append(list(qd))
            trace.upper.append([min((a_c * (wj - x) ** 2 + b_c) * DEG, lj, cj)
                                for wj, x, lj, cj in zip(w, q, limits, cut)])
            trace.lower.append([min(max(lf * (a_c * (wj - x) ** 2 + b_c) * DEG, floor), lj, cj)
                                for wj, x, lj, cj in zip(w, q, limits, cut)])
        if actuation is None:
            runs = ((tau, n_sub),)
        else:
            actuation.send(t, tau)
            runs = actuation.chunks(k * n_sub, n_sub)
        for applied, steps in runs:
            if actuation is not None:
                rig.set_brake(applied is None)
            for q, qd in rig.advance(applied, steps):
                bad = False
                for x, v, wj, lj, cj in zip(q, qd, w, limits, cut):
                    e = wj - x
                    lim = (a_c * e * e + b_c) * DEG  # eq. (61), the active waypoint
                    lu = lim if lim < lj else lj
                    ll = lf * lim
                    if ll < floor:
                        ll = floor
                    if ll > lj:
                        ll = lj
                    if cj < lu:
                        lu = cj
                    if cj < ll:
                        ll = cj
                    if v >= 0.0:
                        if v > ratio * lu:
                            ratio = v / lu
                        if v >= lu:
                            bad = True
                    else:
                        if -v > ratio * ll:
                            ratio = -v / ll
                        if -v >= ll:
                            bad = True
                over += bad
        k += 1
    sim_t = k * period
    done = seq.done
    metrics: Dict[str, object] = {
        "states_over": over,
        "time_over_s": round(over * h, 6),
        "max_velocity_ratio": round(ratio, 6),
        "t_finish_s": round(seq.reached[-1][1], 6) if done else None,
        "peak_torque_ratio": round(max(p / e for p, e in zip(peak, effort)), 6),
        "torque_variation_per_s": round(variation / sim_t, 4) if sim_t > 0 else 0.0,
        "us_per_cycle_median": round(statistics.median(costs), 3),
        "us_per_cycle_p99": round(percentile(costs, 99.0), 3),
        "reached": done,
        "t_waypoints": {name: round(tw, 6) for name, tw in seq.reached},
        "peak_torque_nm": [round(p, 3) for p in peak],
    }
    return metrics, trace
