"""Performance and behaviour benchmarks of the constrained SMC (issue 6).

Prints a Markdown report; ``--json FILE`` writes the same figures, ``--markdown FILE`` the same
text, ``--quick`` a short version for smoke tests.  Sections (numbers as in the issue):

1. ``control_law``: cost of Algorithm 1 (``control_law``) and of the two-joint controller step.
2. ``offline``: wall time and real-time factor of the 1 kHz / 0.1 ms offline scenario.
5. ``time_to_finish``: time to reach C against ``T_min`` of the funnel of eq. (61).
6. ``baselines``: tracking law alone, computed-torque PD with a ros2_control-style limiter, and
   this controller, on the same plant, scenario and payload.
7. ``robustness``: payload x friction grid, with the true uncertainty against the assumed one.

3. ``node_loop``: the controller node's 1 kHz loop (achieved rate, periods, missed periods, CPU of
   the controller and of the whole sim + manager + controller system), SingleThreadedExecutor vs
   rclpy.experimental.EventsExecutor, while it controls the simulator.
3b. ``recorder_impact``: section 3's loop on the EventsExecutor (timer trigger) without and with
   the rosbag2 recorder node running (issue 5): period p99 and CPU with / without, the recorder's
   own CPU, the window's joint states found in the bag against those the simulator published.
4. ``latency``: joint state published -> command built from it received back, decomposed into
   transport, wait for the controller's tick, compute; timer design vs a state-triggered variant.

Sections 3, 3b and 4 start ROS processes (``benchmarks/node_timing.py`` helpers, the simulator and the
manager) in their own ``ROS_DOMAIN_ID`` (``test/rosutil.DomainLease``); this process never imports
rclpy, so the robustness grid's process pool forks a ROS-free process.  Each section is a
function ``(quick) -> Section`` listed in :data:`SECTIONS`; shared helpers are in
``benchmarks/common.py``, the scenario and its funnel limit ``T_min`` in ``benchmarks/scenario.py``.

Usage: ``.venv/bin/python benchmarks/run.py [--quick] [--json FILE] [--markdown FILE] [--jobs 2]``.
The machine is assumed shared and noisy: timings are medians of repeats within one run, and the
load average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from multiprocessing import Pool
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from benchmarks.baselines import (  # noqa: E402
    InstrumentedController,
    TrackingOnlyController,
    capture,
    pd_factory,
)
from benchmarks.common import (  # noqa: E402
    MISSED_FACTOR,
    NOMINAL_PERIOD_MS,
    Section,
    check_finite,
    cpu_steal_ticks,
    fmt,
    load_avg,
    load_rosutil,
    loop_figures,
    percentile,
    render,
    run_helpers,
    stats_ms,
)
from benchmarks.scenario import funnel_t_min, paper_config  # noqa: E402
from benchmarks.tune import TUNED, config_of, theory_checks  # noqa: E402
from constrained_smc_ros.controller import TwoLinkConstrainedController  # noqa: E402
from constrained_smc_ros.smc import DEFAULT_EPS, SmcParams, control_law  # noqa: E402
from constrained_smc_ros.two_link import TwoLinkParams  # noqa: E402
from constrained_smc_ros.waypoints import DEG  # noqa: E402
from sim_node.offline import ScenarioConfig, run_scenario  # noqa: E402

#: PD baseline (b): kp (1/s^2), kd (1/s) critically damped, effort clamp per joint (N m).
PD_KP = 400.0
PD_KD = 40.0
PD_EFFORT_NM = (3000.0, 1500.0)

GRID_PAYLOAD_KG = (0.0, 30.0, 60.0, 90.0, 120.0)
GRID_FRICTION = (0.5, 1.0, 2.0, 3.0)
QUICK_GRID_PAYLOAD_KG = (0.0, 120.0)
QUICK_GRID_FRICTION = (1.0, 3.0)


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
        rows["control_law, " + name] = {"median_us": statistics.median(ns) / 1e3, "p99_us": percentile(ns, 0.99) / 1e3}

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
                                            "p99_us": percentile(ns, 0.99) / 1e3}
    worst_law = max(v["median_us"] for k, v in rows.items() if k.startswith("control_law"))
    s = Section(1, "control_law", "Cost of the control law")
    s.data = {"batch": batch, "repeats": repeats, "loop_overhead_us": overhead / 1e3, "rows": rows,
              "target_us": 5.0, "target_met": worst_law <= 5.0, "load_avg_1min": load_avg()}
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
    load0 = load_avg()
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
              "load_avg_1min_after": load_avg(), "completed": bool(metrics["completed"])}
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


# ----------------------------------------------------------------------------- section 0


def bench_host_floor(quick: bool) -> Section:
    """Section 0: what the host itself gives a 1 kHz loop (no ROS, no work): the timing floor."""
    duration = 1.0 if quick else 10.0
    load0 = load_avg()
    steal0 = cpu_steal_ticks()
    ts: List[int] = []
    t_end = time.perf_counter() + duration
    while time.perf_counter() < t_end:
        time.sleep(0.001)
        ts.append(time.perf_counter_ns())
    steal1 = cpu_steal_ticks()
    periods = sorted((b - a) / 1e6 for a, b in zip(ts, ts[1:]))
    gaps = [p for p in periods if p > 5.0]
    s = Section(0, "host_floor", "Timing floor of the host (a 1 ms sleep loop, no ROS)")
    s.data = {"duration_s": duration, "n": len(periods), "median_ms": percentile(periods, 0.5),
              "p99_ms": percentile(periods, 0.99), "max_ms": periods[-1], "gaps_over_5ms": len(gaps),
              "time_in_gaps_over_5ms_s": sum(gaps) / 1e3,
              "steal_s": None if steal0 is None or steal1 is None else (steal1 - steal0) / os.sysconf("SC_CLK_TCK"),
              "load_avg_1min_before": load0}
    d = s.data
    s.lines = [
        f"A plain Python loop of `time.sleep(0.001)` for {duration:g} s, nothing else: the best any 1 kHz "
        "node can do on this host.",
        "",
        "| period median (ms) | p99 (ms) | max (ms) | gaps > 5 ms | time in those gaps (s) | CPU steal (s) | load avg (1 min) |",
        "|---|---|---|---|---|---|---|",
        f"| {d['median_ms']:.3f} | {d['p99_ms']:.3f} | {d['max_ms']:.1f} | {d['gaps_over_5ms']} | "
        f"{d['time_in_gaps_over_5ms_s']:.3f} | {fmt(d['steal_s'])} | {load0} |",
        "",
        "Gaps of tens of milliseconds (the host does not schedule the virtual CPU) bound the loop p99 and "
        "maximum of sections 3 and 4 from below; the 1.2 ms p99 target of issue 6 needs a host without them "
        "(an idle real machine or an RT kernel).",
    ]
    return s


# ----------------------------------------------------------------------------- section 5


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


# ----------------------------------------------------------------------------- sections 3 and 4 (ROS)

def _one_loop_run(kind: str, duration: float, config: str) -> Dict[str, Any]:
    nodes = [("sim", "sim_node.two_link_sim_node", ["--params-file", config, "-p", f"executor:={kind}",
                                                      "--disable-external-lib-logs"]),
             ("manager", "constrained_smc_ros.manager_node",
              ["--params-file", config, "-p", f"executor:={kind}", "-p", "keep_running:=true",
               "--disable-external-lib-logs"])]
    spec = [("controller", ["controller", "--executor", kind, "--trigger", "timer", "--duration", str(duration),
                            "--warmup", "0.5", "--params-file", config,
                            "--peer-pids", "{pid:sim}", "{pid:manager}"])]
    res, outs, load = run_helpers(spec, nodes, duration + 60.0)
    r = res.get("controller")
    row: Dict[str, Any] = {"executor": kind, "load_avg_1min": load}
    if not r or "tick_pc_ns" not in r:
        row["error"] = (r or {}).get("error", "controller helper wrote no result") + ": " + \
            outs.get("controller", "")[-500:]
        return row
    row.update(loop_figures(r))
    pc = r["tick_pc_ns"]
    row["_periods_ns"] = [b - a for a, b in zip(pc, pc[1:])]
    w = r["window_s"]
    peers = list(r["peer_cpu_s"].values())
    row["window_s"] = w
    row["cpu_controller_pct"] = 100.0 * r["cpu_s"] / w
    row["cpu_sim_pct"] = 100.0 * peers[0] / w if peers[0] is not None else None
    row["cpu_manager_pct"] = 100.0 * peers[1] / w if peers[1] is not None else None
    row["cpu_system_pct"] = sum(x for x in (row["cpu_controller_pct"], row["cpu_sim_pct"],
                                            row["cpu_manager_pct"]) if x is not None)
    row["reached"] = [ln.split("reached ")[1].split()[0] for ln in outs.get("manager", "").splitlines()
                      if "reached " in ln and " at t = " in ln]
    row["q_start"], row["q_end"] = r["q_start"], r["q_end"]
    row["stale_at_end"] = r["stale"]
    return row


def bench_node_loop(quick: bool) -> Section:
    """Section 3: the controller node's 1 kHz loop, SingleThreadedExecutor vs EventsExecutor, while controlling.

    Full mode runs the two executors in the order single, events, events, single (drift in the
    machine's load over the section then weighs on both alike) and pools the two runs of each."""
    duration = 2.0 if quick else 10.0
    config = str(load_rosutil().CONFIG)
    order = ["single", "events"] if quick else ["single", "events", "events", "single"]
    runs = [_one_loop_run(kind, duration, config) for kind in order]
    agg: Dict[str, Dict[str, Any]] = {}
    for kind in ("single", "events"):
        good = [r for r in runs if r["executor"] == kind and "error" not in r]
        if not good:
            continue
        periods = [p for r in good for p in r["_periods_ns"]]
        agg[kind] = {
            "runs": len(good), "achieved_hz": statistics.fmean(r["achieved_hz"] for r in good),
            "period": stats_ms(periods),
            "missed_periods": sum(r["missed_periods"] for r in good),
            "missed_fraction": sum(r["missed_periods"] for r in good) / max(1, len(periods)),
            **{k: statistics.fmean(r[k] for r in good if r[k] is not None)
               for k in ("cpu_controller_pct", "cpu_sim_pct", "cpu_manager_pct", "cpu_system_pct")},
            "load_avg_1min": [r["load_avg_1min"] for r in good],
        }
    for r in runs:
        r.pop("_periods_ns", None)
    s = Section(3, "node_loop", "Controller node loop at 1 kHz: SingleThreadedExecutor vs EventsExecutor")
    verdict: Dict[str, Any] = {}
    if len(agg) == 2:
        a, b = agg["single"], agg["events"]
        cpu_better = b["cpu_system_pct"] < a["cpu_system_pct"]
        timing_better = b["missed_fraction"] <= a["missed_fraction"]
        verdict = {"cpu_controller_ratio_events_over_single": b["cpu_controller_pct"] / a["cpu_controller_pct"],
                   "cpu_system_ratio_events_over_single": b["cpu_system_pct"] / a["cpu_system_pct"],
                   "p99_ratio_events_over_single": b["period"]["p99_ms"] / a["period"]["p99_ms"],
                   "missed_ratio_events_over_single": (b["missed_fraction"] / a["missed_fraction"]
                                                       if a["missed_fraction"] > 0 else None),
                   "better": "events" if cpu_better and timing_better else
                   ("single" if not cpu_better and not timing_better else "mixed")}
    s.data = {"duration_s": duration, "nominal_period_ms": NOMINAL_PERIOD_MS, "missed_factor": MISSED_FACTOR,
              "order": order, "runs": runs, "per_executor": agg, "verdict": verdict}
    L = [
        f"The real `ConstrainedSmcController` (subclassed only to timestamp each `_tick`, "
        f"`benchmarks/node_timing.py controller`) in its own process, spun by a `spin_once(timeout_sec=0.1)` loop "
        f"on the executor named, while it controls the simulator (`sim_node.two_link_sim_node`) with the waypoint "
        f"manager (`keep_running: true`) for the bounds: A -> B -> C of `config/two_link.yaml`, all three nodes on the "
        f"same executor, each its own process, own `ROS_DOMAIN_ID`, localhost discovery.  Recording starts 0.5 s "
        f"after the controller first has state and reference and is publishing commands, and lasts {duration:g} s "
        f"per run; runs in the order {', '.join(order)}.  "
        f"Period = time between consecutive tick starts (`perf_counter_ns`); **missed** = periods > "
        f"{MISSED_FACTOR:g} x the nominal {NOMINAL_PERIOD_MS:g} ms.  CPU = process CPU time (all threads; "
        f"`time.process_time` in the controller, utime + stime of `/proc/<pid>/stat` for the others) over the "
        f"recording window, in % of one core (2 cores = 200 %).  The timestamps cost about 1 us per tick "
        f"(0.1 % of a core).",
        "",
        "| run | executor | achieved (Hz) | period median / p99 / max (ms) | missed (> 1.5 ms) | CPU controller | "
        "CPU sim | CPU manager | CPU system | waypoints reached in the run | load avg (1 min) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(runs, 1):
        if "error" in r:
            L.append(f"| {i} | {r['executor']} | error: {r['error'][:200]!r} | | | | | | | | {r['load_avg_1min']} |")
            continue
        p = r["period"]
        L.append(f"| {i} | {r['executor']} | {r['achieved_hz']:.1f} | {p['median_ms']:.3f} / {p['p99_ms']:.3f} / "
                 f"{p['max_ms']:.2f} | {r['missed_periods']} of {p['n']} | {r['cpu_controller_pct']:.0f} % | "
                 f"{fmt(r['cpu_sim_pct'], '.0f')} % | {fmt(r['cpu_manager_pct'], '.0f')} % | "
                 f"{r['cpu_system_pct']:.0f} % | {', '.join(r['reached']) or '-'} | {r['load_avg_1min']} |")
    if agg:
        L += ["", "Per executor (runs pooled: periods together, CPU averaged):", "",
              "| executor | achieved (Hz) | period median / p99 / max (ms) | missed | CPU controller | CPU system |",
              "|---|---|---|---|---|---|"]
        for kind, r in agg.items():
            p = r["period"]
            L.append(f"| {kind} | {r['achieved_hz']:.1f} | {p['median_ms']:.3f} / {p['p99_ms']:.3f} / "
                     f"{p['max_ms']:.2f} | {r['missed_periods']} of {p['n']} ({100 * r['missed_fraction']:.2f} %) | "
                     f"{r['cpu_controller_pct']:.0f} % | {r['cpu_system_pct']:.0f} % |")
    if verdict:
        mr = verdict["missed_ratio_events_over_single"]
        L += ["", f"Events / single in this run: controller CPU x{verdict['cpu_controller_ratio_events_over_single']:.2f}, "
              f"system CPU x{verdict['cpu_system_ratio_events_over_single']:.2f}, period p99 "
              f"x{verdict['p99_ratio_events_over_single']:.2f}, missed periods x{fmt(mr, '.2f')}.  "
              f"Better here: **{verdict['better']}**.  "
              "The EventsExecutor dispatches from a C++ event queue instead of rebuilding a wait set and "
              "walking every entity in Python on each `spin_once`, so each callback costs less CPU; with "
              "three 1 kHz nodes on 2 shared cores that CPU is what decides whether ticks come late.  "
              "Runs are sequential, so a load change between them shows in the load column; compare ratios "
              "from one report, not absolute values across reports."]
    s.lines = L
    return s


# ----------------------------------------------------------------------------- section 3b (ROS)

RECORDER_MODULE = "constrained_smc_ros.recorder_node"


def _bag_joint_state_stamps(bag: str) -> List[int]:
    """Header stamps (ns) of every ``/joint_states`` message in the bag, from the raw CDR (4-byte
    encapsulation header, then the JointState's header stamp: int32 sec, uint32 nanosec)."""
    import struct

    from rosbags.rosbag2 import Reader

    out: List[int] = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        for _, _, raw in reader.messages(connections=conns):
            sec, nsec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
            out.append(sec * 1_000_000_000 + nsec)
    return out


def _one_recorder_run(with_recorder: bool, duration: float, config: str) -> Dict[str, Any]:
    """One section-3b run: instrumented sim + manager + instrumented controller (EventsExecutor,
    forced timer trigger), plus the recorder node if ``with_recorder``."""
    import shutil
    import tempfile
    from collections import Counter

    from constrained_smc_ros.bag_io import topic_counts

    tmp = tempfile.mkdtemp(prefix="csmc_bench_bag_")
    bag = os.path.join(tmp, "bag")
    nodes = [("manager", "constrained_smc_ros.manager_node",
              ["--params-file", config, "-p", "executor:=events", "-p", "keep_running:=true",
               # as the launch does with a recorder: the motion starts once the recorder subscribes too
               "-p", f"min_subscribers:={2 if with_recorder else 1}", "--disable-external-lib-logs"])]
    if with_recorder:
        nodes.append(("recorder", RECORDER_MODULE, ["-p", f"bag_path:={bag}", "--disable-external-lib-logs"]))
    services = [("sim", ["sim", "--executor", "events", "--params-file", config])]
    peers = ["{pid:sim}", "{pid:manager}"] + (["{pid:recorder}"] if with_recorder else [])
    # with the recorder: the window starts only once the recorder subscribes to what it must hold
    wait = (["--wait-subscribers", "joint_states=3", "effort_controller/commands=2"] if with_recorder else [])
    spec = [("controller", ["controller", "--executor", "events", "--trigger", "timer", "--duration", str(duration),
                            "--warmup", "0.5", "--params-file", config, "--peer-pids"] + peers + wait)]
    row: Dict[str, Any] = {"recorder": with_recorder}
    try:
        res, outs, load = run_helpers(spec, nodes, duration + 60.0, services)
        row["load_avg_1min"] = load
        r, sim = res.get("controller"), res.get("sim")
        if not r or "tick_pc_ns" not in r or not sim or "pub_wall_ns" not in sim:
            row["error"] = ((r or {}).get("error") or (sim or {}).get("error") or "helper wrote no result") + \
                ": " + (outs.get("controller", "") + outs.get("sim", ""))[-500:]
            return row
        row.update(loop_figures(r))
        pc = r["tick_pc_ns"]
        row["_periods_ns"] = [b - a for a, b in zip(pc, pc[1:])]
        w = r["window_s"]
        cpu = [None if x is None else 100.0 * x / w for x in r["peer_cpu_s"].values()]
        row["window_s"] = w
        row["cpu_controller_pct"] = 100.0 * r["cpu_s"] / w
        row["cpu_sim_pct"], row["cpu_manager_pct"] = cpu[0], cpu[1]
        row["cpu_recorder_pct"] = cpu[2] if with_recorder else None
        control = [row["cpu_controller_pct"], cpu[0], cpu[1]]
        row["cpu_control_system_pct"] = sum(x for x in control if x is not None)
        row["cpu_system_pct"] = row["cpu_control_system_pct"] + (row["cpu_recorder_pct"] or 0.0)
        row["reached"] = [ln.split("reached ")[1].split()[0] for ln in outs.get("manager", "").splitlines()
                          if "reached " in ln and " at t = " in ln]
        w0, w1 = r["window_wall_ns"]
        pub = [st for t, st in zip(sim["pub_wall_ns"], sim["pub_stamp_ns"]) if w0 <= t <= w1]
        row["joint_states_published_in_window"] = len(pub)
        if with_recorder:
            try:
                counts = topic_counts(bag)
                in_bag = Counter(_bag_joint_state_stamps(bag))
            except Exception as exc:  # not finalized (recorder killed) or unreadable
                row["bag_error"] = f"{type(exc).__name__}: {exc}: " + outs.get("recorder", "")[-300:]
            else:
                got = sum(min(n, in_bag[st]) for st, n in Counter(pub).items())
                row["bag_counts"] = counts
                row["bag_joint_states_total"] = counts.get("/joint_states", 0)
                row["bag_messages_total"] = sum(counts.values())
                row["joint_states_in_bag_of_window"] = got
                row["joint_states_lost_in_window"] = len(pub) - got
        return row
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _pc(x: Optional[float]) -> str:
    return "-" if x is None else f"{x:.0f} %"


def _ratio(a: Optional[float], b: Optional[float]) -> Optional[float]:
    return a / b if a is not None and b else None


def bench_recorder_impact(quick: bool) -> Section:
    """Section 3b: the controller loop with and without the rosbag2 recorder running (issue 5).

    Full mode: without, with, with, without (10 s each); quick: without, with (2 s each)."""
    duration = 2.0 if quick else 10.0
    config = str(load_rosutil().CONFIG)
    order = [False, True] if quick else [False, True, True, False]
    runs = [_one_recorder_run(w, duration, config) for w in order]
    agg: Dict[str, Dict[str, Any]] = {}
    for arm, flag in (("without", False), ("with", True)):
        good = [r for r in runs if r["recorder"] is flag and "error" not in r]
        if not good:
            continue
        periods = [p for r in good for p in r["_periods_ns"]]

        def mean(k: str) -> Optional[float]:
            v = [r[k] for r in good if r.get(k) is not None]
            return statistics.fmean(v) if v else None

        agg[arm] = {
            "runs": len(good), "achieved_hz": mean("achieved_hz"), "period": stats_ms(periods),
            "missed_periods": sum(r["missed_periods"] for r in good),
            "missed_fraction": sum(r["missed_periods"] for r in good) / max(1, len(periods)),
            **{k: mean(k) for k in ("cpu_controller_pct", "cpu_sim_pct", "cpu_manager_pct", "cpu_recorder_pct",
                                     "cpu_control_system_pct", "cpu_system_pct")},
            "joint_states_published_in_window": sum(r["joint_states_published_in_window"] for r in good),
            "load_avg_1min": [r["load_avg_1min"] for r in good],
        }
        if flag:
            bagged = [r for r in good if "joint_states_in_bag_of_window" in r]
            agg[arm]["joint_states_in_bag_of_window"] = sum(r["joint_states_in_bag_of_window"] for r in bagged)
            agg[arm]["joint_states_lost_in_window"] = sum(r["joint_states_lost_in_window"] for r in bagged)
            agg[arm]["bag_joint_states_total"] = sum(r["bag_joint_states_total"] for r in bagged)
    for r in runs:
        r.pop("_periods_ns", None)
    ratios: Dict[str, Any] = {}
    if len(agg) == 2:
        a, b = agg["without"], agg["with"]
        ratios = {
            "period_median": _ratio(b["period"]["median_ms"], a["period"]["median_ms"]),
            "period_p99": _ratio(b["period"]["p99_ms"], a["period"]["p99_ms"]),
            "period_max": _ratio(b["period"]["max_ms"], a["period"]["max_ms"]),
            "missed_fraction": _ratio(b["missed_fraction"], a["missed_fraction"]),
            "cpu_controller": _ratio(b["cpu_controller_pct"], a["cpu_controller_pct"]),
            "cpu_control_system": _ratio(b["cpu_control_system_pct"], a["cpu_control_system_pct"]),
            "cpu_system": _ratio(b["cpu_system_pct"], a["cpu_system_pct"]),
        }
    s = Section("3b", "recorder_impact", "Recorder impact on the 1 kHz controller loop")
    s.data = {"duration_s": duration, "nominal_period_ms": NOMINAL_PERIOD_MS, "missed_factor": MISSED_FACTOR,
              "executor": "events", "trigger": "timer",
              "order": ["with" if w else "without" for w in order], "runs": runs, "per_arm": agg,
              "ratio_with_over_without": ratios}
    L = [
        f"Section 3's set-up on the EventsExecutor (controller forced to `trigger: timer`, so the period is its "
        f"1 kHz timer's; simulator and manager on `executor: events`), once without and once with the rosbag2 "
        f"recorder (`python -m {RECORDER_MODULE} --ros-args -p bag_path:=<tmp>`, MCAP, every topic of "
        f"docs/topics.md) running as a fourth process; runs in the order "
        f"{', '.join(s.data['order'])}, {duration:g} s each, every run a fresh system in its own domain.  "
        "The simulator is the real node subclassed only to log `time_ns` and the header stamp of every "
        "`joint_states` it publishes (`benchmarks/node_timing.py sim`).  With the recorder the manager waits for "
        "two subscribers (controller and recorder, `min_subscribers: 2`, as the launch does), and the window "
        "starts 0.5 s after the recorder is subscribed to `joint_states` and `effort_controller/commands` and "
        "the controller is controlling.  **CPU control** = controller + simulator + manager; **CPU system** = "
        "that + recorder (% of one core, 2 cores = 200 %).  **bag / published**: joint states the simulator "
        "published within the controller's window (wall clock) against those of them found in the bag "
        "(matched by header stamp), after the recorder was stopped with SIGINT and the bag finalized; the "
        "bag's total joint_states (`bag_io.topic_counts`, the whole recording) beside it.",
        "",
        "| run | recorder | achieved (Hz) | period median / p99 / max (ms) | missed (> 1.5 ms) | CPU controller | "
        "CPU sim | CPU manager | CPU recorder | CPU control | CPU system | joint_states bag / published in "
        "window (lost) | bag total joint_states / all topics | load avg (1 min) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(runs, 1):
        arm = "with" if r["recorder"] else "without"
        if "error" in r:
            L.append(f"| {i} | {arm} | error: {r['error'][:200]!r} | | | | | | | | | | | {r.get('load_avg_1min')} |")
            continue
        p = r["period"]
        if not r["recorder"]:
            bagtxt, tot = f"- / {r['joint_states_published_in_window']}", "-"
        elif "bag_error" in r:
            bagtxt, tot = f"bag error: {r['bag_error'][:120]!r}", "-"
        else:
            bagtxt = (f"{r['joint_states_in_bag_of_window']} / {r['joint_states_published_in_window']} "
                      f"({r['joint_states_lost_in_window']})")
            tot = f"{r['bag_joint_states_total']} / {r['bag_messages_total']}"
        L.append(f"| {i} | {arm} | {r['achieved_hz']:.1f} | {p['median_ms']:.3f} / {p['p99_ms']:.3f} / "
                 f"{p['max_ms']:.2f} | {r['missed_periods']} of {p['n']} | {r['cpu_controller_pct']:.0f} % | "
                 f"{fmt(r['cpu_sim_pct'], '.0f')} % | {fmt(r['cpu_manager_pct'], '.0f')} % | "
                 f"{_pc(r['cpu_recorder_pct'])} | {r['cpu_control_system_pct']:.0f} % | "
                 f"{r['cpu_system_pct']:.0f} % | {bagtxt} | {tot} | {r['load_avg_1min']} |")
    if agg:
        L += ["", "Per arm (runs pooled: periods together, CPU averaged):", "",
              "| recorder | achieved (Hz) | period median / p99 / max (ms) | missed | CPU controller | CPU recorder | "
              "CPU control | CPU system | joint_states bag / published in window (lost) |",
              "|---|---|---|---|---|---|---|---|---|"]
        for arm, r in agg.items():
            p = r["period"]
            bagtxt = (f"{r['joint_states_in_bag_of_window']} / {r['joint_states_published_in_window']} "
                      f"({r['joint_states_lost_in_window']})" if "joint_states_in_bag_of_window" in r
                      else f"- / {r['joint_states_published_in_window']}")
            L.append(f"| {arm} | {r['achieved_hz']:.1f} | {p['median_ms']:.3f} / {p['p99_ms']:.3f} / "
                     f"{p['max_ms']:.2f} | {r['missed_periods']} of {p['n']} ({100 * r['missed_fraction']:.2f} %) | "
                     f"{r['cpu_controller_pct']:.0f} % | {_pc(r['cpu_recorder_pct'])} | "
                     f"{r['cpu_control_system_pct']:.0f} % | {r['cpu_system_pct']:.0f} % | {bagtxt} |")
    if ratios:
        w = agg["with"]
        L += ["", f"With / without in this run: period median x{fmt(ratios['period_median'], '.3f')}, "
              f"p99 x{fmt(ratios['period_p99'], '.2f')}, max x{fmt(ratios['period_max'], '.2f')}, missed periods "
              f"x{fmt(ratios['missed_fraction'], '.2f')}, controller CPU x{fmt(ratios['cpu_controller'], '.2f')}, "
              f"control-system CPU x{fmt(ratios['cpu_control_system'], '.2f')}, whole-system CPU "
              f"x{fmt(ratios['cpu_system'], '.2f')}; the recorder itself used {fmt(w['cpu_recorder_pct'], '.0f')} % "
              f"of a core.  Runs are sequential: the load column shows what else the machine did; the "
              f"recorder's CPU is taken from the same 2 cores the control loop runs on, so on a loaded machine "
              f"it is what the loop competes with."]
    s.lines = L
    return s


def _latency_figures(c: Dict[str, Any], p: Dict[str, Any]) -> Dict[str, Any]:
    """Match every command the probe received with the controller tick that published it (exact
    torque pair) and that tick's state (its stamp = the probe's publication time)."""
    cb = {}
    for st, w in zip(c["cb_stamp_ns"], c["cb_wall_ns"]):
        cb.setdefault(st, w)
    ticks: Dict[Tuple[float, float], List[int]] = {}
    for i, tau in enumerate(c["pub_tau"]):
        if tau is not None:
            ticks.setdefault((tau[0], tau[1]), []).append(i)
    total, s_tr, wait, comp, c_tr = [], [], [], [], []
    used = set()
    matched_pairs: List[Tuple[int, int]] = []
    unmatched = 0
    for t_recv, tau in zip(p["recv_wall_ns"], p["recv_tau"]):
        lst = ticks.get((tau[0], tau[1]))
        if not lst:
            unmatched += 1
            continue
        i = lst.pop(0)
        stamp = c["tick_stamp_ns"][i]
        if stamp < 0 or stamp not in cb:
            unmatched += 1
            continue
        used.add(stamp)
        matched_pairs.append((stamp, t_recv))
        total.append(t_recv - stamp)
        s_tr.append(cb[stamp] - stamp)
        wait.append(max(0, c["tick_wall_ns"][i] - cb[stamp]))
        comp.append(c["pub_wall_ns"][i] - max(c["tick_wall_ns"][i], cb[stamp]))
        c_tr.append(t_recv - c["pub_wall_ns"][i])
    sent = [x for x in p["sent_stamp_ns"] if c["tick_wall_ns"] and c["tick_wall_ns"][0] <= x <= c["tick_wall_ns"][-1]]
    # Per state (not per command): a state overwritten by a newer one before the next tick is never
    # used, and those are the ones that would have waited longest, so the per-command wait is biased
    # low.  For every state the controller received: time to the next tick start (what sampling costs
    # that state), and time until the first command computed from it *or a newer state* arrives back.
    import bisect

    tw = c["tick_wall_ns"]
    next_tick = []
    for st, w in zip(c["cb_stamp_ns"], c["cb_wall_ns"]):
        k = bisect.bisect_left(tw, w)
        if k < len(tw):
            next_tick.append(tw[k] - w)
    got = sorted((st, t) for st, t in matched_pairs)
    stamps = [g[0] for g in got]
    suffix_min = [0] * len(got)
    m = None
    for i in range(len(got) - 1, -1, -1):
        m = got[i][1] if m is None or got[i][1] < m else m
        suffix_min[i] = m
    reaction = []
    if got:
        for st in c["cb_stamp_ns"]:
            k = bisect.bisect_left(stamps, st)
            if k < len(got):
                reaction.append(suffix_min[k] - st)
    return {"matched": len(total), "unmatched": unmatched, "states_sent_in_window": len(sent),
            "states_used": len(used), "total": stats_ms(total), "state_transport": stats_ms(s_tr),
            "wait_for_tick": stats_ms(wait), "compute": stats_ms(comp), "command_transport": stats_ms(c_tr),
            "per_state_wait_to_next_tick": stats_ms(next_tick), "per_state_reaction": stats_ms(reaction)}


def bench_latency(quick: bool) -> Section:
    """Section 4: joint state published -> command built from it received back, timer vs state-triggered."""
    duration = 2.0 if quick else 10.0
    warmup = 0.5
    # phase sweep: the probe's period is a little longer than the controller's 1 ms, so the instant of
    # publication moves through one whole controller period over the run (see the text)
    period = 1e-3 * (1.0 + 1e-3 / (duration + warmup))
    configs = ([("timer", "events"), ("state", "events")] if quick else
               [("timer", "events"), ("state", "events"), ("timer", "single"), ("state", "single")])
    rows: Dict[str, Dict[str, Any]] = {}
    for trigger, kind in configs:
        key = f"{trigger}, {kind}"
        ready = os.path.join("/tmp", f"csmc_lat_ready_{os.getpid()}_{trigger}_{kind}")
        if os.path.exists(ready):
            os.remove(ready)
        spec = [("controller", ["controller", "--executor", kind, "--trigger", trigger, "--duration", str(duration),
                                "--warmup", str(warmup), "--params-file", str(load_rosutil().CONFIG),
                                "--ready-file", ready]),
                ("probe", ["probe", "--executor", "events", "--period", repr(period), "--duration", str(duration),
                           "--warmup", str(warmup), "--tail", "0.5", "--ready-file", ready])]
        res, outs, load = run_helpers(spec, [], duration + 60.0)
        if os.path.exists(ready):
            os.remove(ready)
        c, p = res.get("controller"), res.get("probe")
        row: Dict[str, Any] = {"trigger": trigger, "executor": kind, "load_avg_1min": load}
        if not c or "tick_pc_ns" not in c or not p or "recv_wall_ns" not in p:
            row["error"] = ((c or {}).get("error") or (p or {}).get("error") or "helper wrote no result") + \
                ": " + (outs.get("controller", "") + outs.get("probe", ""))[-500:]
        else:
            row.update(_latency_figures(c, p))
            row["cpu_controller_pct"] = 100.0 * c["cpu_s"] / c["window_s"]
        rows[key] = row
    s = Section(4, "latency", "State-to-command latency at 1 kHz")
    timer = rows.get("timer, events", {})
    bound = None
    if "total" in timer and timer["total"]["n"]:
        rest = (timer["state_transport"]["median_ms"] + timer["compute"]["median_ms"] +
                timer["command_transport"]["median_ms"])
        bound = {"half_period_ms": 0.5 * NOMINAL_PERIOD_MS, "median_rest_ms": rest,
                 "expected_median_ms": 0.5 * NOMINAL_PERIOD_MS + rest}
    state = rows.get("state, events", {})
    target_ms = 0.5
    s.data = {"duration_s": duration, "probe_period_s": period, "rows": rows, "timer_bound": bound,
              "target_median_ms": target_ms,
              "target_met_timer": bool(timer.get("total", {}).get("median_ms") is not None
                                       and timer["total"]["median_ms"] <= target_ms),
              "target_met_state_triggered": bool(state.get("total", {}).get("median_ms") is not None
                                                 and state["total"]["median_ms"] <= target_ms)}
    L = [
        "A probe node (`benchmarks/node_timing.py probe`, EventsExecutor) publishes `joint_states` with distinct "
        "positions and the wall-clock time (`time.time_ns()`, taken right before `publish`) as header stamp, and a "
        "latched `joint_reference`; the controller runs in its own process as in section 3 and records, per tick, "
        "the start time, the stamp of the state it used, the time just before `publish` and the torque pair; per "
        "`joint_states` callback the entry time.  Each command the probe receives is matched to its tick by the "
        "exact float64 torque pair, hence to the state it was computed from.  **total** = probe receives the "
        "command - that state's publication; **state transport** = controller callback entry - publication "
        "(DDS + executor dispatch); **wait** = tick start - callback entry (the timer design samples the newest "
        "state on its own clock); **compute** = `publish` call - tick start (arbiter, Algorithm 1, computed torque, "
        "message); **command transport** = probe callback - `publish` call.  Same clock (CLOCK_REALTIME) in both "
        f"processes.  The probe's period is {period * 1e3:.6f} ms, a little longer than the controller's 1 ms, so "
        f"the publication instant sweeps one full controller period over the {duration + warmup:g} s run: with "
        "exactly 1 ms on both sides the phase, hence the wait, would be a constant set by the start-up instant.  "
        "**state** = state-triggered variant: the timer cancelled and the same `_tick` run inside the "
        "`joint_states` callback (subclass in the benchmark only).  The columns up to command transport are "
        "per command (the state it was computed from).  A state overwritten by a newer one before the next "
        "tick is never used (states used < sent), and those are the ones that would have waited longest, so "
        "the per-command wait is biased low; the two **per state** columns count every state the controller "
        "received: the time from its callback to the next tick start, and the **reaction** time from its "
        "publication to the arrival of the first command computed from it or from a newer state.",
        "",
        "| trigger, executor | commands matched | states used / sent | total median / p99 / max (ms) | "
        "state transport median / p99 | wait for tick median / p99 / max | compute median / p99 | "
        "command transport median / p99 | per state: wait to next tick median / mean / p99 | per state: reaction "
        "median / p99 | controller CPU | load avg (1 min) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, r in rows.items():
        if "error" in r:
            L.append(f"| {key} | error: {r['error'][:200]!r} | | | | | | | | | | {r['load_avg_1min']} |")
            continue
        t, a, w, k, b = r["total"], r["state_transport"], r["wait_for_tick"], r["compute"], r["command_transport"]
        nw, rx = r["per_state_wait_to_next_tick"], r["per_state_reaction"]
        L.append(f"| {key} | {r['matched']} | {r['states_used']} / {r['states_sent_in_window']} | "
                 f"{fmt(t['median_ms'])} / {fmt(t['p99_ms'])} / {fmt(t['max_ms'], '.2f')} | "
                 f"{fmt(a['median_ms'])} / {fmt(a['p99_ms'])} | {fmt(w['median_ms'])} / {fmt(w['p99_ms'])} / "
                 f"{fmt(w['max_ms'], '.2f')} | {fmt(k['median_ms'])} / {fmt(k['p99_ms'])} | "
                 f"{fmt(b['median_ms'])} / {fmt(b['p99_ms'])} | {fmt(nw['median_ms'])} / {fmt(nw['mean_ms'])} / {fmt(nw['p99_ms'])} | "
                 f"{fmt(rx['median_ms'])} / {fmt(rx['p99_ms'])} | {r['cpu_controller_pct']:.0f} % | {r['load_avg_1min']} |")
    if bound:
        nw = timer["per_state_wait_to_next_tick"]
        L += ["", f"Timer design: a state waits for the controller's next tick, uniform over one period when the "
              f"phases are unrelated, so that wait alone has a median of T/2 = {bound['half_period_ms']:.3f} ms "
              f"(measured per state over the sweep: median {fmt(nw['median_ms'])} ms, mean {fmt(nw['mean_ms'])} ms: "
              f"the sweep does not dwell equally on every phase; per command {fmt(timer['wait_for_tick']['median_ms'])} "
              f"ms, biased low as said).  In the real system the simulator publishes from its own 1 kHz timer, so "
              f"the phase, hence this wait, is a constant anywhere in [0, T) fixed at start-up: T/2 on average over "
              f"start-ups, up to T = 1 ms.  With the measured medians of the other parts "
              f"({bound['median_rest_ms']:.3f} ms: state transport + compute + command transport) the timer "
              f"design's median is about {bound['expected_median_ms']:.3f} ms (measured: "
              f"{fmt(timer['total']['median_ms'])} ms per command, {fmt(timer['per_state_reaction']['median_ms'])} ms "
              f"per state).  The issue's target median <= {target_ms} ms is out of reach of a 1 kHz timer "
              f"controller whatever the transport: T/2 = 0.5 ms is spent before any transport or compute.  "
              f"Only a higher controller rate (T/2 smaller) or computing on arrival removes that term."]
    if "total" in state and state["total"]["n"]:
        L += ["", f"State-triggered (events): median {fmt(state['total']['median_ms'])} ms, p99 "
              f"{fmt(state['total']['p99_ms'])} ms: target **{'met' if s.data['target_met_state_triggered'] else 'not met'}** "
              "in this run; what remains is the two DDS hops and the executor dispatch on both sides."]
    s.lines = L
    return s


#: The report, in order: (number, function(quick) -> Section).
SECTIONS: List[Tuple[Union[int, str], Callable[[bool], Section]]] = [
    (0, bench_host_floor),
    (1, bench_control_law),
    (2, bench_offline),
    (3, bench_node_loop),
    ("3b", bench_recorder_impact),
    (4, bench_latency),
    (5, bench_time_to_finish),
    (6, bench_baselines),
    (7, bench_robustness),
]


def main(argv: Optional[List[str]] = None) -> int:
    """Run the sections, print the report, write ``--json`` / ``--markdown`` if asked."""
    ap = argparse.ArgumentParser(description="Benchmarks of the constrained SMC (Markdown report).")
    ap.add_argument("--quick", action="store_true", help="short version for a smoke test")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    ap.add_argument("--markdown", metavar="FILE", help="write the Markdown report to FILE as well")
    ap.add_argument("--jobs", type=int, default=2, help="processes for the robustness grid (at most 2)")
    ap.add_argument("--sections", default="", help="comma-separated section numbers, e.g. 3,3b (default all)")
    args = ap.parse_args(argv)
    wanted = {x.strip() for x in args.sections.split(",") if x.strip()}
    t0 = time.perf_counter()
    meta: Dict[str, Any] = {
        "command": "benchmarks/run.py" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version(),
        "machine": platform.machine(), "cpus": os.cpu_count(), "load_avg_start": load_avg(), "quick": args.quick,
        "default_eps": dict(DEFAULT_EPS),
    }
    sections = []
    for number, fn in SECTIONS:
        if wanted and str(number) not in wanted:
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
        check_finite(doc)
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=1, sort_keys=True, allow_nan=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
