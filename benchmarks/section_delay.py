"""Section 10, ``delay``: the actuation delay of a real drive and its compensation.

The paper's scenario offline (``run_scenario`` with :class:`sim_node.loops.delay.DelaySettings`):
every torque takes effect ``D`` ms plus a seeded uniform ``0..J`` ms after the state it was built
from was sampled, on the 0.1 ms plant grid; without compensation, and with the controller running on
the state predicted ``H = D + J`` ahead (:class:`constrained_smc_ros.core.delay_compensation.StatePredictor`);
with jitter also ``H = D + J/2`` (aimed at the middle of the delay's range).  Figures per cell:
``max_j max_t |qdot_j| / l_j`` (worst over the seeds), violation plant steps, the time to reach C
``T`` (s) and ``T / T_min`` (``T_min`` of the funnel to the 5 mm switch, section 5's
:func:`benchmarks.scenario.funnel_t_min`).  Target: with compensation the ratio is below 1 wherever
``D + J <= 4`` ms.  Also the predictor's cost (us per ``predict``, two-link and Panda, horizons 1, 3,
5 ms, the commands in flight switching every 1 ms) and, full mode only, the Panda preset with 3 ms.
Runs in a process pool (``--jobs``, at most 2).
"""

from __future__ import annotations

import statistics
import time
from multiprocessing import Pool
from typing import Any, Dict, List, Optional, Sequence, Tuple

from benchmarks.common import RunOptions, Section, fmt, load_avg
from benchmarks.scenario import funnel_t_min, panda_model, paper_config
from sim_node.loops.delay import DelaySettings

NUMBER = 10
KEY = "delay"
TITLE = "Actuation delay and its compensation by prediction"

DELAYS_MS = (0.0, 1.0, 2.0, 3.0, 5.0)
JITTERS_MS = (0.0, 2.0)
SEEDS = (0, 1, 2)
QUICK_CELLS = ((3.0, 0.0),)  # the smoke test checks structure; test_offline checks behaviour
HORIZONS_MS = (1.0, 3.0, 5.0)
TARGET_D_PLUS_J_MS = 4.0

#: a run: (D ms, J ms, compensation "off" | "upper" (H = D + J) | "middle" (H = D + J/2), seed)
Job = Tuple[float, float, str, int]


def _run(job: Job) -> Dict[str, Any]:
    from sim_node.loops.paper import run_scenario

    d, j, comp, seed = job
    h = None if comp == "upper" else (d + 0.5 * j) * 1e-3
    cfg = paper_config(delay=DelaySettings(delay_s=d * 1e-3, jitter_s=j * 1e-3, seed=seed, compensation=comp != "off",
                                           compensation_s=h))
    m, _ = run_scenario(cfg)
    return {"delay_ms": d, "jitter_ms": j, "compensation": comp, "seed": seed, "completed": bool(m["completed"]),
            "t_c_s": m["t_waypoints"].get(m["waypoints"][-1]), "max_velocity_ratio": max(m["max_velocity_ratio"]),
            "violation_plant_steps": m["violation_plant_steps"], "horizon_ms": m["delay"]["horizon_ms"],
            "real_time_factor": m["real_time_factor"]}


def _cell(runs: Sequence[Dict[str, Any]], t_min: float) -> Dict[str, Any]:
    """Worst ratio and violations over the seeds, median T."""
    ts = [r["t_c_s"] for r in runs if r["t_c_s"] is not None]
    t = statistics.median(ts) if len(ts) == len(runs) else None
    return {"seeds": [r["seed"] for r in runs], "max_velocity_ratio": max(r["max_velocity_ratio"] for r in runs),
            "violation_plant_steps": max(r["violation_plant_steps"] for r in runs),
            "completed": all(r["completed"] for r in runs), "t_c_s": t,
            "t_over_t_min": t / t_min if t is not None else None, "horizon_ms": runs[0]["horizon_ms"],
            "real_time_factor": statistics.median(r["real_time_factor"] for r in runs)}


def predict_cost_us(model: Any, horizon_s: float, calls: int) -> float:
    """Median over 5 batches of the wall time of one ``predict`` (us), with commands every 1 ms in flight."""
    from constrained_smc_ros.core.delay_compensation import StatePredictor

    n = model.nv
    p = StatePredictor(model, horizon_s, step_s=1e-3)
    q, v = [0.1] * n, [0.2] * n
    tau = model.gravity(q)
    k_now = int(round(horizon_s / 1e-3)) + 2
    for k in range(k_now):
        p.record(k * 1e-3, tau)
    t = (k_now - 1) * 1e-3
    batches = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            p.predict(q, v, t, t)
        batches.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(batches)


def _panda_run(flags: List[str]) -> Dict[str, Any]:
    from sim_node.loops.arm import build_parser, run_arm, scenario_from_args

    m, _ = run_arm(scenario_from_args(build_parser().parse_args(["--robot", "panda"] + flags)))
    return {"flags": " ".join(flags), "completed": bool(m["completed"]), "t_waypoints": m["t_waypoints"],
            "max_velocity_ratio": max(m["max_velocity_ratio"]), "real_time_factor": m["real_time_factor"]}


def run(opts: RunOptions) -> Section:
    """Section 10: the delay table, the predictor's cost, the Panda with 3 ms."""
    from constrained_smc_ros.models.two_link import TwoLinkModel

    load0 = load_avg()
    t_min = funnel_t_min(paper_config())["t_min_switch_s"]
    grid = QUICK_CELLS if opts.quick else tuple((d, j) for j in JITTERS_MS for d in DELAYS_MS)
    jobs: List[Job] = []
    for d, j in grid:
        seeds = SEEDS if j > 0.0 and not opts.quick else (0,)
        modes = ("off", "upper") + (("middle",) if j > 0.0 and not opts.quick else ())
        if d == 0.0 and j == 0.0:
            modes = ("off",)  # nothing to compensate: the undelayed loop
        jobs += [(d, j, mode, s) for mode in modes for s in seeds]
    with Pool(max(1, min(2, opts.jobs))) as pool:
        res = pool.map(_run, jobs)
    cells: Dict[str, Dict[str, Any]] = {}
    for d, j in grid:
        for mode in ("off", "upper", "middle"):
            runs = [r for r in res if (r["delay_ms"], r["jitter_ms"], r["compensation"]) == (d, j, mode)]
            if runs:
                cells[f"D={d:g} J={j:g} {mode}"] = dict(_cell(runs, t_min), delay_ms=d, jitter_ms=j, compensation=mode)
    target = [
        c for c in cells.values() if c["compensation"] != "off" and c["delay_ms"] + c["jitter_ms"] <= TARGET_D_PLUS_J_MS
    ]
    undelayed = cells.get("D=0 J=0 off")
    met = all(c["max_velocity_ratio"] < 1.0 for c in target) and (
        undelayed is None or undelayed["max_velocity_ratio"] < 1.0
    )
    calls = 200 if opts.quick else 1000
    cost = {"two_link": {f"{h:g}": predict_cost_us(TwoLinkModel(), h * 1e-3, calls) for h in HORIZONS_MS}}
    cost["panda"] = {f"{h:g}": predict_cost_us(panda_model(), h * 1e-3, calls // 4) for h in HORIZONS_MS}
    panda = (
        []
        if opts.quick
        else [_panda_run(f) for f in (["--delay-ms", "3", "--no-delay-compensation"], ["--delay-ms", "3"])]
    )
    s = Section(NUMBER, KEY, TITLE)
    s.data = {
        "t_min_switch_s": t_min,
        "cells": cells,
        "target_d_plus_j_ms": TARGET_D_PLUS_J_MS,
        "target_met": met,
        "predict_cost_us": cost,
        "panda": panda,
        "load_avg_1min_before": load0,
        "load_avg_1min_after": load_avg(),
    }
    s.lines = _lines(grid, cells, cost, panda, t_min, met, opts.quick)
    return s


def _row(c: Optional[Dict[str, Any]]) -> str:
    if c is None:
        return "- | - | -"
    bad = c["violation_plant_steps"] > 0
    ratio = f"**{c['max_velocity_ratio']:.3f}**" if bad else f"{c['max_velocity_ratio']:.3f}"
    return f"{ratio} | {fmt(c['t_c_s'])} | {fmt(c['t_over_t_min'])}"


def _lines(
    grid: Sequence[Tuple[float, float]],
    cells: Dict[str, Dict[str, Any]],
    cost: Dict[str, Dict[str, float]],
    panda: List[Dict[str, Any]],
    t_min: float,
    met: bool,
    quick: bool,
) -> List[str]:
    seeds = "seed 0" if quick else f"seeds {', '.join(map(str, SEEDS))} where J > 0 (worst ratio, median T)"
    L = [
        f"The paper's scenario offline (1 kHz, 0.1 ms RK4 plant, friction, 80 kg at B), every torque acting D ms "
        f"plus a uniform 0..J ms after its state was sampled ({seeds}).  Cell: max |qdot_j|/l_j (bold: the bound "
        f"was crossed) | T to C (s) | T / T_min (T_min = {t_min:.3f} s, section 5).  Compensation: the controller "
        "runs on the state predicted H ahead by the nominal model over the torques in flight.",
        "",
        "| D (ms) | J (ms) | without: ratio | T | T/T_min | H = D + J: ratio | T | T/T_min | H = D + J/2: ratio | T "
        "| T/T_min |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for d, j in grid:
        off = cells.get(f"D={d:g} J={j:g} off")
        upper = cells.get(f"D={d:g} J={j:g} upper", off if d == 0.0 and j == 0.0 else None)
        L.append(f"| {d:g} | {j:g} | {_row(off)} | {_row(upper)} | {_row(cells.get(f'D={d:g} J={j:g} middle'))} |")
    L += [
        "",
        f"Target (issue 11): with compensation max |qdot|/l < 1 wherever D + J <= {TARGET_D_PLUS_J_MS:g} ms: "
        f"**{'met' if met else 'not met'}**.  (D = J = 0 needs no compensation: the same run in both columns.)",
        "",
        "Cost of one `StatePredictor.predict` (us, median of 5 batches; RK4 steps of 1 ms, four forward-dynamics "
        "calls each; a zero horizon returns the state itself):",
        "",
        "| model | " + " | ".join(f"H = {h:g} ms" for h in HORIZONS_MS) + " |",
        "|---|" + "---|" * len(HORIZONS_MS),
    ]
    for name, row in cost.items():
        L.append(f"| {name} | " + " | ".join(f"{row[f'{h:g}']:.1f}" for h in HORIZONS_MS) + " |")
    if panda:
        L += [
            "",
            "The Panda preset (`python -m sim_node.offline_arm --robot panda`, mismatch on, 1 ms MuJoCo grid):",
            "",
            "| flags | reached | max qdot/l | real-time factor |",
            "|---|---|---|---|",
        ]
        for p in panda:
            reached = ", ".join(f"{k} {v:.3f} s" for k, v in p["t_waypoints"].items())
            L.append(f"| `{p['flags']}` | {reached} | {p['max_velocity_ratio']:.3f} | {p['real_time_factor']:.1f}x |")
    return L
