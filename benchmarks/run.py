"""Performance and behaviour benchmarks of the constrained SMC (issue 6); all offline, no ROS.

Prints a Markdown report; ``--json FILE`` writes the same figures, ``--markdown FILE`` the same
text, ``--quick`` a short version for smoke tests.  Sections (numbers as in the issue):

1. ``control_law``: cost of Algorithm 1 (``control_law``) and of the two-joint controller step.
2. ``offline``: wall time and real-time factor of the 1 kHz / 0.1 ms offline scenario.
5. ``time_to_finish``: time to reach C against ``T_min`` of the funnel of eq. (61).
6. ``baselines``: tracking law alone, computed-torque PD with a ros2_control-style limiter, and
   this controller, on the same plant, scenario and payload.
7. ``robustness``: payload x friction grid, with the true uncertainty against the assumed one.

Sections 3 (controller-node loop timing at 1 kHz, default executor vs EventsExecutor) and 4
(state-to-command latency) need the ROS nodes; they plug in as further entries of
:data:`SECTIONS` (a function ``(quick) -> Section``).

Usage: ``.venv/bin/python benchmarks/run.py [--quick] [--json FILE] [--markdown FILE] [--jobs 2]``.
The machine is assumed shared and noisy: timings are medians of repeats within one run, and the
load average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field
from multiprocessing import Pool
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from benchmarks.baselines import (  # noqa: E402
    InstrumentedController,
    TrackingOnlyController,
    capture,
    pd_factory,
)
from benchmarks.tune import TUNED, config_of, theory_checks  # noqa: E402
from constrained_smc_ros.controller import TwoLinkConstrainedController  # noqa: E402
from constrained_smc_ros.smc import DEFAULT_EPS, SmcParams, control_law  # noqa: E402
from constrained_smc_ros.two_link import TwoLinkParams, forward_kinematics  # noqa: E402
from constrained_smc_ros.waypoints import DEG, make_waypoints  # noqa: E402
from sim_node.offline import ScenarioConfig, run_scenario  # noqa: E402

#: PD baseline (b): kp (1/s^2), kd (1/s) critically damped, effort clamp per joint (N m).
PD_KP = 400.0
PD_KD = 40.0
PD_EFFORT_NM = (3000.0, 1500.0)

GRID_PAYLOAD_KG = (0.0, 30.0, 60.0, 90.0, 120.0)
GRID_FRICTION = (0.5, 1.0, 2.0, 3.0)
QUICK_GRID_PAYLOAD_KG = (0.0, 120.0)
QUICK_GRID_FRICTION = (1.0, 3.0)


@dataclass
class Section:
    """One report section: its number, key in the JSON, title, figures and Markdown text."""

    number: int
    key: str
    title: str
    data: Dict[str, Any] = field(default_factory=dict)
    lines: List[str] = field(default_factory=list)


def paper_config(**overrides: Any) -> ScenarioConfig:
    """Section IV with the paper's parameters and the project's boundary layers (``DEFAULT_EPS``)."""
    return ScenarioConfig(smc=SmcParams(**DEFAULT_EPS), **overrides)


def _pct(values: Sequence[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, int(math.ceil(q * len(s))) - 1))]


def _load() -> Optional[float]:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


# ----------------------------------------------------------------------------- section 1


def _time_batches(call: Callable[[int], None], batch: int, repeats: int) -> List[float]:
    """ns per call for ``repeats`` batches of ``batch`` calls (``call(n)`` makes n calls)."""
    out = []
    clock = time.perf_counter_ns
    call(batch)  # warm up
    for _ in range(repeats):
        t0 = clock()
        call(batch)
        out.append((clock() - t0) / batch)
    return out


def bench_control_law(quick: bool) -> Section:
    """Section 1: us per ``control_law`` call and per ``TwoLinkConstrainedController.step``."""
    batch, repeats = (200, 30) if quick else (1000, 300)
    p = SmcParams(**DEFAULT_EPS)
    # Representative inputs: tracking (sigma_c <= 0), upper constraint c1 active, lower c2 active.
    cases = {
        "tracking": (0.2, 0.05, 1.0, 0.5, 0.5, 0.0, 0.0),
        "c1 active": (0.2, 0.6, 1.0, 0.5, 0.5, -0.3, -0.3),
        "c2 active": (0.2, -0.6, -1.0, 0.5, 0.5, -0.3, -0.3),
    }
    rows: Dict[str, Dict[str, float]] = {}

    def empty(n: int) -> None:
        for _ in range(n):
            pass

    overhead = statistics.median(_time_batches(empty, batch, repeats))
    for name, (y, yd, w, eu, el, eud, eld) in cases.items():
        def calls(n: int, y: float = y, yd: float = yd, w: float = w, eu: float = eu, el: float = el,
                  eud: float = eud, eld: float = eld) -> None:
            f = control_law
            for _ in range(n):
                f(y, yd, w, eu, el, eud, eld, p)

        ns = _time_batches(calls, batch, repeats)
        rows["control_law, " + name] = {"median_us": statistics.median(ns) / 1e3, "p99_us": _pct(ns, 0.99) / 1e3}

    model = TwoLinkParams()
    ctrl = TwoLinkConstrainedController(p, model)
    steps = {
        "tracking": ((0.1, -0.5), (0.05, -0.02), (0.2, -0.4), (0.5, 0.5), (0.5, 0.5), (0.0, 0.0), (0.0, 0.0)),
        "both joints constrained": ((0.1, -0.5), (0.6, -0.6), (1.0, -1.5), (0.5, 0.5), (0.5, 0.5),
                                    (-0.3, 0.2), (-0.3, 0.2)),
    }
    for name, args in steps.items():
        def calls2(n: int, args: Tuple[Any, ...] = args) -> None:
            f = ctrl.step
            q, qd, w, up, lo, upd, lod = args
            for _ in range(n):
                f(q, qd, w, up, lo, upd, lod)

        ns = _time_batches(calls2, batch, repeats)
        rows["controller step, " + name] = {"median_us": statistics.median(ns) / 1e3,
                                            "p99_us": _pct(ns, 0.99) / 1e3}
    worst_law = max(v["median_us"] for k, v in rows.items() if k.startswith("control_law"))
    s = Section(1, "control_law", "Cost of the control law")
    s.data = {"batch": batch, "repeats": repeats, "loop_overhead_us": overhead / 1e3, "rows": rows,
              "target_us": 5.0, "target_met": worst_law <= 5.0, "load_avg_1min": _load()}
    s.lines = [
        f"{repeats} batches of {batch} calls timed with `time.perf_counter_ns`; per-call time = batch "
        f"time / {batch} (loop included; an empty loop costs {overhead / 1e3:.3f} us per iteration). "
        "Median and p99 over the batches.",
        "",
        "| call | median (us) | p99 (us) |",
        "|---|---|---|",
    ]
    s.lines += [f"| {k} | {v['median_us']:.3f} | {v['p99_us']:.3f} |" for k, v in rows.items()]
    s.lines += ["", f"Target <= 5 us per `control_law` call: **{'met' if s.data['target_met'] else 'not met'}** "
                f"(slowest mode {worst_law:.3f} us). The controller step is two laws plus computed torque (62)."]
    return s


# ----------------------------------------------------------------------------- section 2


def bench_offline(quick: bool) -> Section:
    """Section 2: wall time and real-time factor of the default offline scenario."""
    runs = 2 if quick else 7
    walls = []
    cpus = []
    metrics: Dict[str, Any] = {}
    load0 = _load()
    for _ in range(runs):
        c0 = time.process_time()
        t0 = time.perf_counter()
        metrics, _ = run_scenario(paper_config())
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    sim = float(metrics["sim_time_s"])
    med = statistics.median(walls)
    rtf = sim / med
    cpu_med = statistics.median(cpus)
    s = Section(2, "offline", "Offline scenario at 1 kHz, 0.1 ms RK4")
    s.data = {"runs": runs, "sim_time_s": sim, "wall_median_s": med, "wall_min_s": min(walls),
              "wall_max_s": max(walls), "real_time_factor_median": rtf, "real_time_factor_best": sim / min(walls),
              "cpu_median_s": cpu_med, "real_time_factor_cpu_median": sim / cpu_med,
              "target_rtf": 20.0, "target_met": rtf >= 20.0, "load_avg_1min_before": load0,
              "load_avg_1min_after": _load(), "completed": bool(metrics["completed"])}
    s.lines = [
        f"`run_scenario(ScenarioConfig())` (A -> B -> C, friction, 80 kg at B, {metrics['rate_hz']:g} Hz "
        f"controller, {metrics['plant_step_s']:g} s RK4 step, {sim:g} s simulated), {runs} runs.",
        "",
        "| wall median (s) | min (s) | max (s) | real-time factor (median wall) | best | CPU time median (s) | "
        "real-time factor (CPU time) | load avg (1 min) |",
        "|---|---|---|---|---|---|---|---|",
        f"| {med:.4f} | {min(walls):.4f} | {max(walls):.4f} | {rtf:.1f}x | {sim / min(walls):.1f}x | "
        f"{cpu_med:.4f} | {sim / cpu_med:.1f}x | {load0} -> {s.data['load_avg_1min_after']} |",
        "",
        f"Target >= 20x (median wall time): **{'met' if s.data['target_met'] else 'not met'}** on this run.  A load "
        "average near or above the core count means other processes shared the CPU; the CPU-time factor "
        "(`time.process_time`) is what an idle core would give, up to cache and clock effects.",
    ]
    return s


# ----------------------------------------------------------------------------- section 5


def _segment_joint_time(d0: float, a_c: float, b_c: float) -> float:
    """``int_0^d0 dDelta / l(Delta)`` with ``l = (a_c Delta^2 + b_c) * 2 pi / 360`` (eq. 61), closed form."""
    return math.atan(d0 * math.sqrt(a_c / b_c)) / (DEG * math.sqrt(a_c * b_c))


def _delta_at(d0: float, t: float, a_c: float, b_c: float) -> float:
    """Distance left after ``t`` s of riding the bound: solves ``dDelta/dt = -l(Delta)`` (eq. 61)."""
    th = math.atan(d0 * math.sqrt(a_c / b_c)) - DEG * math.sqrt(a_c * b_c) * t
    return math.sqrt(b_c / a_c) * math.tan(th) if th > 0.0 else 0.0


def funnel_t_min(cfg: ScenarioConfig) -> Dict[str, Any]:
    """``T_min`` of the funnel: every joint moves exactly at its bound ``l_j`` of eq. (61).

    Per segment (start waypoint -> goal), joint ``j`` needs ``int dDelta / l(Delta)`` from its
    start distance ``Delta_0`` (rad) to 0; the segment takes the max over the joints.  Two end
    points: to 0 (the waypoint itself), and to the first instant at which the end effector of that
    bound-riding motion is within the switch distance (5 mm) of the goal, which is when the
    manager switches.  Acceleration is unbounded in this limit (the velocity jumps to ``l``).
    """
    model = TwoLinkParams()
    wps = make_waypoints(cfg.waypoints, model)
    a_c, b_c = cfg.funnel_a_c, cfg.funnel_b_c
    segs = []
    for i in range(1, len(wps)):
        s, g = wps[i - 1].q, wps[i].q
        d0 = [abs(g[j] - s[j]) for j in range(2)]
        sgn = [math.copysign(1.0, g[j] - s[j]) for j in range(2)]
        tj = [_segment_joint_time(d, a_c, b_c) for d in d0]
        t_zero = max(tj)

        def dist(t: float) -> float:
            q = [g[j] - sgn[j] * _delta_at(d0[j], t, a_c, b_c) for j in range(2)]
            x, y = forward_kinematics(q[0], q[1], model)
            return math.hypot(x - wps[i].x, y - wps[i].y) - cfg.switch_distance_m

        # first sign change of dist on a 1 ms grid, then bisection
        dt = 1e-3
        t_hi = 0.0
        while dist(t_hi) >= 0.0 and t_hi < t_zero:
            t_hi += dt
        t_hi = min(t_hi, t_zero)
        t_lo = max(0.0, t_hi - dt)
        for _ in range(60):
            mid = 0.5 * (t_lo + t_hi)
            if dist(mid) >= 0.0:
                t_lo = mid
            else:
                t_hi = mid
        segs.append({"segment": f"{wps[i - 1].name}->{wps[i].name}", "delta0_rad": d0, "t_joint_s": tj,
                     "t_min_zero_s": t_zero, "t_min_switch_s": t_hi})
    return {"segments": segs, "t_min_zero_s": sum(x["t_min_zero_s"] for x in segs),
            "t_min_switch_s": sum(x["t_min_switch_s"] for x in segs)}


def _instrumented_run(cfg: ScenarioConfig) -> Dict[str, Any]:
    factory, built = capture(InstrumentedController)
    m, _ = run_scenario(cfg, controller_factory=factory, measure_psi=True)
    ctrl = built[0]
    checks = theory_checks(cfg, ctrl.max_eta_dot, ctrl.min_eta, m["max_abs_psi"])  # type: ignore[arg-type]
    return {"metrics": m, "checks": checks, "max_eta_dot": ctrl.max_eta_dot, "min_eta": ctrl.min_eta}


def bench_time_to_finish(quick: bool) -> Section:
    """Section 5: ``T / T_min`` with the paper's parameters and with :data:`benchmarks.tune.TUNED`."""
    tm = funnel_t_min(paper_config())
    sets = {"paper": (paper_config(), "Section IV values, margin 4 deg/s (eq. 66), eps = DEFAULT_EPS"),
            "tuned": (config_of(TUNED), "benchmarks/tune.py TUNED")}
    res: Dict[str, Any] = {}
    for name, (cfg, _) in sets.items():
        r = _instrumented_run(cfg)
        m = r["metrics"]
        tw = m["t_waypoints"]
        t_end = tw.get(m["waypoints"][-1]) if m["completed"] else None
        seg_t = []
        prev = 0.0
        for wn in m["waypoints"]:
            seg_t.append(tw[wn] - prev if wn in tw else None)
            prev = tw.get(wn, prev)
        p = cfg.smc
        res[name] = {
            "params": {"margin_deg_s": cfg.margin_rad_s / DEG, "a0": p.a0, "mu_r": p.mu_r, "mu_c": p.mu_c,
                       "psi_max": p.psi_max, "gamma_min": p.gamma_min, "gamma_max": p.gamma_max,
                       "eta_dot_max": p.eta_dot_max, "eta_min": p.eta_min, "mu_a": p.mu_a, "eps_r": p.eps_r,
                       "eps_b": p.eps_b, "eps_c": p.eps_c, "eps_q": p.eps_q},
            "completed": bool(m["completed"]), "t_s": t_end, "segment_t_s": seg_t,
            "t_over_t_min_switch": t_end / tm["t_min_switch_s"] if t_end else None,
            "t_over_t_min_zero": t_end / tm["t_min_zero_s"] if t_end else None,
            "max_velocity_ratio": m["max_velocity_ratio"], "violation_plant_steps": m["violation_plant_steps"],
            "chattering_rms_dtau_nm": m["chattering_rms_dtau_nm"], "peak_torque_nm": m["peak_torque_nm"],
            "max_abs_psi": m["max_abs_psi"], "max_eta_dot": r["max_eta_dot"], "min_eta": r["min_eta"],
            "theory_checks": r["checks"],
        }
    tuned = res["tuned"]
    met = tuned["t_over_t_min_switch"] is not None and tuned["t_over_t_min_switch"] <= 1.10 and \
        tuned["violation_plant_steps"] == 0
    s = Section(5, "time_to_finish", "Time to finish against the funnel's physical limit")
    s.data = {"t_min": tm, "runs": res, "target": 1.10, "target_met": met}
    L = [
        "`T_min` = sum over the segments A->B, B->C of max_j of the integral of dDelta / l_j(Delta), with "
        "l_j of eq. (61) (a_c = %g, b_c = %g) and Delta the joint's distance to the waypoint (rad): the time if "
        "every joint moved exactly at its bound, with unbounded acceleration.  Closed form "
        "atan(Delta_0 sqrt(a_c/b_c)) / (sqrt(a_c b_c) 2pi/360).  Two end points: Delta = 0, and the instant the "
        "bound-riding motion brings the end effector within the 5 mm switch distance (what `T` measures, so "
        "**T / T_min uses this one**)." % (paper_config().funnel_a_c, paper_config().funnel_b_c),
        "",
        "| segment | Delta_0 (rad) | joint times to 0 (s) | T_min to 0 (s) | T_min to 5 mm (s) |",
        "|---|---|---|---|---|",
    ]
    for g in tm["segments"]:
        L.append(f"| {g['segment']} | {g['delta0_rad'][0]:.4f}, {g['delta0_rad'][1]:.4f} | "
                 f"{g['t_joint_s'][0]:.3f}, {g['t_joint_s'][1]:.3f} | {g['t_min_zero_s']:.3f} | "
                 f"{g['t_min_switch_s']:.3f} |")
    L.append(f"| total | | | {tm['t_min_zero_s']:.3f} | {tm['t_min_switch_s']:.3f} |")
    L += ["", "| parameter set | T (s) | per segment (s) | T / T_min (5 mm) | T / T_min (0) | max qdot/l | "
          "violation steps | chattering (N m) |", "|---|---|---|---|---|---|---|---|"]
    for name, r in res.items():
        segs = ", ".join(f"{x:.3f}" if x is not None else "-" for x in r["segment_t_s"])
        tt = f"{r['t_over_t_min_switch']:.3f}" if r["t_over_t_min_switch"] else "-"
        t0 = f"{r['t_over_t_min_zero']:.3f}" if r["t_over_t_min_zero"] else "-"
        ts = f"{r['t_s']:.3f}" if r["t_s"] else "not reached"
        L.append(f"| {name} | {ts} | {segs} | {tt} | {t0} | {max(r['max_velocity_ratio']):.4f} | "
                 f"{r['violation_plant_steps']} | {r['chattering_rms_dtau_nm']} |")
    L += ["", "Parameters and the theory's conditions measured along each run (eq. 15 a0 >= etadot_M/eta_m + "
          "mu_a; eqs. 10, 12 eta > eta_m; eq. 11 |eta_dot| <= etadot_M; eq. 8 |Psi_j| <= Psi_M and "
          "Gamma_m <= Gamma = 1 <= Gamma_M):", "",
          "| set | margin (deg/s) | a0 | mu_r | mu_c | Psi_M | Gamma_m..M | etadot_M | eta_m | eps r/b/c/q | "
          "min eta | max abs eta_dot | max abs Psi_j | conditions |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in res.items():
        p = r["params"]
        bad = [k for k, v in r["theory_checks"].items() if not v]
        L.append(f"| {name} | {p['margin_deg_s']:g} | {p['a0']:.2f} | {p['mu_r']:g} | {p['mu_c']:g} | "
                 f"{p['psi_max']:g} | {p['gamma_min']:g}..{p['gamma_max']:g} | {p['eta_dot_max']:g} | "
                 f"{p['eta_min']:g} | {p['eps_r']:g}/{p['eps_b']:g}/{p['eps_c']:g}/{p['eps_q']:g} | "
                 f"{r['min_eta']:.4f} | {r['max_eta_dot']:.3f} | {r['max_abs_psi'][0]:.3f}, "
                 f"{r['max_abs_psi'][1]:.3f} | {'all hold' if not bad else 'violated: ' + ', '.join(bad)} |")
    eq = [n for n, r in res.items() if r["max_eta_dot"] >= r["params"]["eta_dot_max"] * (1.0 - 1e-9)]
    if eq:
        L += ["", f"max |eta_dot| = etadot_M in {', '.join(eq)}: at the waypoint switch the bound toward the next "
              "waypoint jumps up and the arbiter raises it at exactly etadot_M, so eq. (11) holds as <=, not as "
              "the strict < the paper writes (the funnel rates of eq. 61 do not exceed it either)."]
    L += ["", f"Target T / T_min <= 1.10 with zero violations (tuned set): **{'met' if met else 'not met'}**.",
          "",
          "What remains between T and T_min: the velocity rides on eta = l - margin plus the boundary-layer "
          "offset of sigma_c (eps_c) instead of on l; the start of each segment needs finite acceleration "
          "(T_min assumes a jump to l); after the switch at B the bound toward C rises at most at "
          "etadot_M (the arbiter's rise limit, eq. 11) and the 80 kg payload is picked up.  A smaller margin "
          "or a wider eps_c brings the velocity closer to l but the ripple then crosses the bound (see "
          "benchmarks/tune.py for the grid)."]
    s.lines = L
    return s


# ----------------------------------------------------------------------------- section 6


def _row(m: Dict[str, Any], h: float) -> Dict[str, Any]:
    tw = m["t_waypoints"]
    last = m["waypoints"][-1]
    return {"reached": m["reached"], "all_reached": last in tw, "time_s": tw.get(last),
            "max_velocity_ratio": m["max_velocity_ratio"],
            "time_above_bound_s": m["violation_plant_steps"] * h,
            "max_violation_deg_s": m["max_violation_deg_s"], "peak_torque_nm": m["peak_torque_nm"],
            "chattering_rms_dtau_nm": m["chattering_rms_dtau_nm"]}


def bench_baselines(quick: bool) -> Section:
    """Section 6: baselines (a), (b) and this controller through the same loop and monitor."""
    cfg = paper_config()
    h = cfg.plant_step_s
    pd_make, pd_built = capture(pd_factory(PD_KP, PD_KD, PD_EFFORT_NM))
    rows: Dict[str, Dict[str, Any]] = {}
    m, _ = run_scenario(cfg, controller_factory=TrackingOnlyController)
    rows["(a) tracking law alone (32)"] = _row(m, h)
    m, _ = run_scenario(cfg, controller_factory=pd_make)
    rows["(b) computed-torque PD + velocity/effort clamp"] = _row(m, h)
    pd = pd_built[0]
    rows["(b) computed-torque PD + velocity/effort clamp"].update(
        {"velocity_clamp_steps": pd.velocity_clamps, "effort_clamp_steps": pd.effort_clamps})  # type: ignore
    m, _ = run_scenario(cfg)
    rows["(c) this controller (Algorithm 1 + 62), paper set"] = _row(m, h)
    m, _ = run_scenario(config_of(TUNED))
    rows["(c) this controller, tuned set"] = _row(m, h)
    s = Section(6, "baselines", "Baselines on the same plant, scenario and payload")
    s.data = {"rows": rows, "pd": {"kp": PD_KP, "kd": PD_KD, "effort_limits_nm": list(PD_EFFORT_NM)}}
    L = [
        "All through `run_scenario` (same plant, friction, 80 kg at B, waypoint switch, arbiter and per-plant-step "
        "monitor of |qdot_j| / l_j, eq. 61).  (a): Algorithm 1 with bounds of 1e6 rad/s so sigma_c never becomes "
        f"positive.  (b): v_cmd = clamp((kp/kd)(w - q), -l_c2, l_c1), nu = kd (v_cmd - qdot), computed torque "
        f"(62), effort clamped to +-{PD_EFFORT_NM[0]:g} / {PD_EFFORT_NM[1]:g} N m (kp = {PD_KP:g} 1/s^2, "
        f"kd = {PD_KD:g} 1/s, critically damped), as ros2_control's joint-limits saturation does with a "
        "velocity limit equal to the funnel bound.  Chattering = RMS of the torque change per control step.",
        "",
        "| controller | reached | time to C (s) | max qdot/l (j1, j2) | time above bound (s) | "
        "peak torque (N m) | chattering (N m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        t = f"{r['time_s']:.3f}" if r["time_s"] is not None else "-"
        L.append(f"| {name} | {', '.join(r['reached']) or '-'} | {t} | {r['max_velocity_ratio'][0]:.3f}, "
                 f"{r['max_velocity_ratio'][1]:.3f} | {r['time_above_bound_s']:.4f} | "
                 f"{r['peak_torque_nm'][0]:.0f}, {r['peak_torque_nm'][1]:.0f} | {r['chattering_rms_dtau_nm']} |")
    b = rows["(b) computed-torque PD + velocity/effort clamp"]
    L += ["", f"(b) clamped the velocity command in {b['velocity_clamp_steps']} and the effort in "
          f"{b['effort_clamp_steps']} control steps: a clamp on the *command* does not bound the *velocity* "
          "(the velocity loop lags, the bound falls while the arm moves, and the effort clamp removes authority)."]
    s.lines = L
    return s


# ----------------------------------------------------------------------------- section 7


def _grid_cell(job: Tuple[str, float, float]) -> Dict[str, Any]:
    name, payload, friction = job
    base = paper_config() if name == "paper" else config_of(TUNED)
    cfg = ScenarioConfig(smc=base.smc, margin_rad_s=base.margin_rad_s, payload_kg=payload, friction_scale=friction)
    m, _ = run_scenario(cfg, measure_psi=True)
    tw = m["t_waypoints"]
    psi = max(m["max_abs_psi"])
    return {"set": name, "payload_kg": payload, "friction_scale": friction, "reached": m["reached"],
            "all_reached": m["waypoints"][-1] in tw, "time_s": tw.get(m["waypoints"][-1]),
            "max_velocity_ratio": max(m["max_velocity_ratio"]), "violation_plant_steps": m["violation_plant_steps"],
            "max_abs_psi": psi, "psi_max_assumed": cfg.smc.psi_max, "outside_assumptions": psi > cfg.smc.psi_max,
            "gamma_in_range": cfg.smc.gamma_min <= 1.0 <= cfg.smc.gamma_max}


def bench_robustness(quick: bool, jobs: int = 2) -> Section:
    """Section 7: payload x friction grid; reached / max ratio / violation and the true uncertainty."""
    pays = QUICK_GRID_PAYLOAD_KG if quick else GRID_PAYLOAD_KG
    fricts = QUICK_GRID_FRICTION if quick else GRID_FRICTION
    sets = ("paper",) if quick else ("paper", "tuned")
    cells = [(n, p, f) for n in sets for p in pays for f in fricts]
    with Pool(max(1, min(2, jobs))) as pool:
        res = pool.map(_grid_cell, cells)
    s = Section(7, "robustness", "Robustness grid: payload x friction")
    s.data = {"payload_kg": list(pays), "friction_scale": list(fricts), "cells": res}
    L = [
        "Each cell is the offline scenario with the payload (kg, picked up at B) and both friction coefficients of "
        "Table II scaled.  Criterion for *outside the assumptions*: computed torque (62) with the exact nominal "
        "model turns the plant into q_ddot_j = Psi_j + nu_j with Gamma_j = 1 (eqs. 64-65), "
        "Psi = B(q)^-1 (xi(q, F_y) - f_v qdot - f_s sgn(qdot)); its max |Psi_j| over every plant step of the run "
        "is compared with the assumed Psi_M (eq. 8).  Gamma = 1 always lies in [Gamma_m, Gamma_M].  Cell = "
        "reached waypoints / max qdot/l / violation steps / max |Psi|; **bold** = max |Psi| > Psi_M "
        "(the guarantee of Theorem III.1 does not apply).",
    ]
    for n in sets:
        psi_m = next(c["psi_max_assumed"] for c in res if c["set"] == n)
        L += ["", f"Set **{n}** (Psi_M = {psi_m:g}):", "",
              "| payload \\ friction | " + " | ".join(f"x{f:g}" for f in fricts) + " |",
              "|---|" + "---|" * len(fricts)]
        for p in pays:
            row = []
            for f in fricts:
                c = next(c for c in res if c["set"] == n and c["payload_kg"] == p and c["friction_scale"] == f)
                txt = (f"{'+'.join(c['reached']) or 'none'} / {c['max_velocity_ratio']:.3f} / "
                       f"{c['violation_plant_steps']} / {c['max_abs_psi']:.2f}")
                row.append(f"**{txt}**" if c["outside_assumptions"] else txt)
            L.append(f"| {p:g} kg | " + " | ".join(row) + " |")
        inside = [c for c in res if c["set"] == n and not c["outside_assumptions"]]
        ok_in = sum(1 for c in inside if c["all_reached"] and c["violation_plant_steps"] == 0)
        out = [c for c in res if c["set"] == n and c["outside_assumptions"]]
        ok_out = sum(1 for c in out if c["all_reached"] and c["violation_plant_steps"] == 0)
        L += ["", f"Inside the assumptions: {ok_in}/{len(inside)} cells reach C with no violation; outside: "
              f"{ok_out}/{len(out)}."]
    s.lines = L
    return s


#: The report, in order: (number, function(quick) -> Section).  Sections 3 and 4 (ROS node loop
#: timing, state-to-command latency) are added here once the nodes exist.
SECTIONS: List[Tuple[int, Callable[[bool], Section]]] = [
    (1, bench_control_law),
    (2, bench_offline),
    (5, bench_time_to_finish),
    (6, bench_baselines),
    (7, bench_robustness),
]


def render(sections: Sequence[Section], meta: Dict[str, Any]) -> str:
    """The Markdown report."""
    out = ["# Benchmarks of the constrained SMC (offline)", "",
           f"Generated by `{meta['command']}` on {meta['date']} ({meta['python']}, {meta['machine']}, "
           f"{meta['cpus']} CPUs, load average {meta['load_avg_start']} at start); total {meta['wall_s']:.1f} s.",
           "Sections 3 and 4 (ROS node loop timing and latency) are not part of this report yet: they need the "
           "ROS nodes.", ""]
    for s in sections:
        out += [f"## {s.number}. {s.title}", ""] + s.lines + [""]
    return "\n".join(out)


def _check_finite(obj: Any, path: str = "") -> None:
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"non-finite number at {path}")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{path}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite(v, f"{path}[{i}]")


def main(argv: Optional[List[str]] = None) -> int:
    """Run the sections, print the report, write ``--json`` / ``--markdown`` if asked."""
    ap = argparse.ArgumentParser(description="Offline benchmarks of the constrained SMC (Markdown report).")
    ap.add_argument("--quick", action="store_true", help="short version for a smoke test")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    ap.add_argument("--markdown", metavar="FILE", help="write the Markdown report to FILE as well")
    ap.add_argument("--jobs", type=int, default=2, help="processes for the robustness grid (at most 2)")
    ap.add_argument("--sections", default="", help="comma-separated section numbers (default all)")
    args = ap.parse_args(argv)
    wanted = {int(x) for x in args.sections.split(",") if x.strip()}
    t0 = time.perf_counter()
    meta: Dict[str, Any] = {
        "command": "benchmarks/run.py" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version(),
        "machine": platform.machine(), "cpus": os.cpu_count(), "load_avg_start": _load(), "quick": args.quick,
        "default_eps": dict(DEFAULT_EPS),
    }
    sections = []
    for number, fn in SECTIONS:
        if wanted and number not in wanted:
            continue
        if fn is bench_robustness:
            sections.append(bench_robustness(args.quick, args.jobs))
        else:
            sections.append(fn(args.quick))
    meta["wall_s"] = time.perf_counter() - t0
    text = render(sections, meta)
    print(text)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text + "\n")
    if args.json:
        doc = {"meta": meta, "sections": {s.key: dict(s.data, number=s.number, title=s.title) for s in sections}}
        _check_finite(doc)
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=1, sort_keys=True, allow_nan=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
