"""Sweep of the boundary layers (eps_r, eps_b, eps_c, eps_q) of Algorithm 1 (eqs. 32-36).

Runs the offline scenario of Section IV (``sim_node.loops.paper.run_scenario``: A -> B -> C,
friction, 80 kg payload at B, funnel bound eq. 61, eta = l - 4 deg/s eq. 66) for every point of
a grid at 1 kHz and 500 Hz, prints a Markdown table and the chosen defaults, then runs the
chosen defaults at 100 Hz.

Selection rule (also in docs/studies/eps_sweep.md):

1. feasible: completed (B and C reached, no bound violation) at 1 kHz AND at 500 Hz;
2. distance to the bound: ``worst = max over both rates and both joints of max |qdot_j|/l_j``;
   keep the feasible points with ``worst <= best_worst + RATIO_TOL``;
3. low chattering: among those, the smallest ``chattering RMS dtau`` summed over both rates
   (ties: larger eps_r, eps_c, i.e. smoother law).

Usage: ``.venv/bin/python benchmarks/eps_sweep.py [--quick] [--jobs 2]``.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from multiprocessing import Pool
from typing import Dict, List, Sequence, Tuple

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams  # noqa: E402
from sim_node.loops.paper import ScenarioConfig, run_scenario  # noqa: E402

EPS_NAMES = ("eps_r", "eps_b", "eps_c", "eps_q")
GRID: Dict[str, Sequence[float]] = {
    "eps_r": (0.01, 0.05, 0.2, 0.5),
    "eps_b": (0.0, 0.01, 0.1),
    "eps_c": (0.002, 0.005, 0.01, 0.03, 0.1),
    "eps_q": (0.0, 0.01, 0.1),
}
QUICK_GRID: Dict[str, Sequence[float]] = {
    "eps_r": (0.05, 0.2),
    "eps_b": (0.01,),
    "eps_c": (0.001, 0.01),
    "eps_q": (0.01,),
}
RATES_HZ = (1000.0, 500.0)
RATIO_TOL = 0.002  # points this close to the best worst-case ratio count as equally far from the bound

Eps = Tuple[float, float, float, float]


def run_one(job: Tuple[Eps, float]) -> Tuple[Eps, float, Dict[str, object]]:
    """One offline run for eps values ``eps`` at ``rate_hz``; returns the metrics dict."""
    eps, rate_hz = job
    smc = SmcParams(**dict(zip(EPS_NAMES, eps)))
    metrics, _ = run_scenario(ScenarioConfig(rate_hz=rate_hz, smc=smc))
    return eps, rate_hz, metrics


def worst_ratio(results: Dict[float, Dict[str, object]]) -> float:
    """Largest ``max |qdot_j| / l_j`` over the rates and joints of one eps point."""
    return max(max(m["max_velocity_ratio"]) for m in results.values())  # type: ignore[arg-type]


def choose(table: Dict[Eps, Dict[float, Dict[str, object]]]) -> Eps:
    """Apply the selection rule of the module docstring; raises if no point is feasible."""
    feasible = [e for e, res in table.items() if all(res[r]["completed"] for r in RATES_HZ)]
    if not feasible:
        raise RuntimeError("no eps point completes at both 1 kHz and 500 Hz")
    best = min(worst_ratio(table[e]) for e in feasible)
    near = [e for e in feasible if worst_ratio(table[e]) <= best + RATIO_TOL]

    def key(e: Eps) -> Tuple[float, float, float]:
        chat = sum(float(table[e][r]["chattering_rms_dtau_nm"]) for r in RATES_HZ)  # type: ignore[arg-type]
        return chat, -e[0], -e[2]

    return min(near, key=key)


def fmt_row(eps: Eps, rate: float, m: Dict[str, object], mark: str = "") -> str:
    """One Markdown table row."""
    tw = m["t_waypoints"]
    ratio = m["max_velocity_ratio"]
    tb = f"{tw['B']:.3f}" if "B" in tw else "-"  # type: ignore[operator, index]
    tc = f"{tw['C']:.3f}" if "C" in tw else "-"  # type: ignore[operator, index]
    ok = "yes" if m["completed"] else "**no**"
    return (f"| {eps[0]:g} | {eps[1]:g} | {eps[2]:g} | {eps[3]:g} | {rate:g} | {ok} | {tb} | {tc} | "
            f"{ratio[0]:.4f} | {ratio[1]:.4f} | {max(m['peak_torque_nm']):.0f} | "  # type: ignore[index, arg-type]
            f"{m['chattering_rms_dtau_nm']:.1f} |{mark}")


HEADER = ("| eps_r | eps_b | eps_c | eps_q | rate Hz | completed | t_B s | t_C s | max ratio q1 | "
          "max ratio q2 | peak torque N m | chattering RMS dtau N m |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|")


def main(argv: List[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 4-point grid (smoke test)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (1 or 2)")
    args = ap.parse_args(argv)
    if args.jobs not in (1, 2):
        print("error: --jobs must be 1 or 2", file=sys.stderr)
        return 2
    grid = QUICK_GRID if args.quick else GRID
    points: List[Eps] = list(itertools.product(*(grid[n] for n in EPS_NAMES)))  # type: ignore[arg-type]
    jobs = [(e, r) for e in points for r in RATES_HZ]
    t0 = time.perf_counter()
    table: Dict[Eps, Dict[float, Dict[str, object]]] = {e: {} for e in points}
    if args.jobs == 1:
        outs = map(run_one, jobs)
        for eps, rate, m in outs:
            table[eps][rate] = m
    else:
        with Pool(2) as pool:
            for eps, rate, m in pool.imap_unordered(run_one, jobs, chunksize=2):
                table[eps][rate] = m
    wall = time.perf_counter() - t0
    chosen = choose(table)
    print(f"{len(jobs)} runs in {wall:.1f} s ({args.jobs} process(es)); current DEFAULT_EPS = {DEFAULT_EPS}")
    print()
    print(HEADER)
    for e in points:
        for r in RATES_HZ:
            print(fmt_row(e, r, table[e][r], " <- chosen" if e == chosen else ""))
    print()
    n_feas = sum(all(table[e][r]["completed"] for r in RATES_HZ) for e in points)
    print(f"feasible at both rates: {n_feas} of {len(points)} points")
    print(f"chosen: {dict(zip(EPS_NAMES, chosen))} (worst ratio {worst_ratio(table[chosen]):.4f})")
    _, _, m100 = run_one((chosen, 100.0))
    print()
    print("chosen defaults at 100 Hz:")
    print(HEADER)
    print(fmt_row(chosen, 100.0, m100))
    print(f"violation: {m100['max_violation_deg_s']} deg/s over {m100['violation_plant_steps']} plant steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
