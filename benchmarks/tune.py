"""Search for a parameter set that finishes the Section IV scenario close to the funnel's limit.

The figure of merit is ``T / T_min`` of the report's section 5 (``benchmarks/section_time_to_finish.py``):
time to reach C over the time of a motion that rides exactly on the bound ``l`` of eq. 61
(``benchmarks.scenario.funnel_t_min``).  A candidate is admissible only if, in the offline run at
1 kHz with the paper's plant, friction and 80 kg payload,

* B and C are reached with zero plant steps at or above the bound (the monitor of
  ``sim_node.loops.paper``) and ``max |qdot_j| / l_j <= RATIO_CAP`` (a safety distance to the bound);
* the theory's conditions hold along the run: ``a0 >= etadot_M / eta_m + mu_a`` (eq. 15, enforced
  by ``SmcParams``), ``eta > eta_m`` everywhere (eqs. 10, 12), ``max |eta_dot| <= etadot_M``
  (eq. 11; the arbiter's rise limit makes it an equality at waypoint switches),
  ``max |Psi_j| <= Psi_M`` and ``Gamma_m <= 1 <= Gamma_M`` (eq. 8; computed torque with the exact
  nominal model gives ``Gamma = 1``).

Free: the margin ``l - eta`` of eq. (66), the boundary layers and the reaching gains ``mu``.
Selection: among the admissible points whose ``T / T_min`` is within ``T_TOL`` of the best, the one
with the least chattering (RMS torque change per control step).
``Psi_M`` is raised to cover the measured drift (the paper's ``Psi_M = 1`` does not: see
section 7 of the report).  Usage: ``.venv/bin/python benchmarks/tune.py [--jobs 2]``.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import sys
from multiprocessing import Pool
from typing import Dict, List, Optional, Tuple

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from benchmarks.scenario import funnel_t_min  # noqa: E402
from constrained_smc_ros.core.paper import DEG  # noqa: E402
from constrained_smc_ros.core.smc import SmcParams  # noqa: E402
from sim_node.loops.paper import ScenarioConfig, run_scenario  # noqa: E402

#: The set this search selected (benchmarks/REPORT.md section 5 measures it on every run).
#: ``margin_deg_s`` is ``l - eta`` of eq. (66); the rest are :class:`SmcParams` fields.
TUNED: Dict[str, float] = {
    "margin_deg_s": 3.0,
    "psi_max": 5.0,
    "mu_r": 3.0,
    "mu_c": 5.0,
    "gamma_min": 0.2,
    "gamma_max": 2.0,
    "eta_dot_max": 6.0,
    "eta_min": 0.1,
    "mu_a": 0.01,
    "eps_r": 0.05,
    "eps_b": 0.1,
    "eps_c": 0.02,
    "eps_q": 0.1,
}

RATIO_CAP = 0.995  # keep at least 0.5 % of the bound as distance
T_TOL = 0.005  # admissible points this close to the best T / T_min count as equally fast

GRID: Dict[str, Tuple[float, ...]] = {
    "margin_deg_s": (2.0, 2.5, 3.0, 3.5),
    "eps_c": (0.008, 0.01, 0.0125, 0.015, 0.02),
    "mu_c": (2.0, 5.0),
}


def config_of(values: Dict[str, float], **overrides: object) -> ScenarioConfig:
    """The scenario of Section IV with a parameter dict like :data:`TUNED`."""
    smc_kw = {k: v for k, v in values.items() if k != "margin_deg_s"}
    smc = SmcParams(**smc_kw)
    return ScenarioConfig(smc=smc, margin_rad_s=values["margin_deg_s"] * DEG, **overrides)  # type: ignore[arg-type]


def theory_checks(cfg: ScenarioConfig, max_eta_dot: float, min_eta: float,
                  max_psi: List[float]) -> Dict[str, bool]:
    """The conditions of eqs. (8), (10)-(12), (15) evaluated on measured values of one run."""
    p = cfg.smc
    return {
        "eq15_a0": p.a0 >= (p.eta_dot_max / p.eta_min + p.mu_a) * (1.0 - 1e-12),
        "eq10_12_eta_above_eta_m": min_eta > p.eta_min,
        "eq11_eta_dot": max_eta_dot <= p.eta_dot_max * (1.0 + 1e-12),
        "eq8_psi": max(max_psi) <= p.psi_max,
        "eq8_gamma": p.gamma_min <= 1.0 <= p.gamma_max,
    }


def evaluate(values: Dict[str, float], t_min: float) -> Dict[str, object]:
    """Run one candidate; return its figures and whether it is admissible."""
    from benchmarks.baselines import InstrumentedController, capture

    cfg = config_of(values)
    factory, built = capture(InstrumentedController)
    m, _ = run_scenario(cfg, controller_factory=factory, measure_psi=True)
    ctrl = built[0]
    checks = theory_checks(cfg, ctrl.max_eta_dot, ctrl.min_eta, m["max_abs_psi"])  # type: ignore[arg-type]
    t_c = m["t_waypoints"].get("C") if m["completed"] else None  # type: ignore[union-attr]
    ratio = max(m["max_velocity_ratio"])  # type: ignore[type-var]
    ok = bool(m["completed"]) and ratio <= RATIO_CAP and all(checks.values())
    return {
        "values": values, "metrics": m, "checks": checks, "admissible": ok,
        "t_over_t_min": (t_c / t_min) if t_c is not None else None,
        "max_eta_dot": ctrl.max_eta_dot, "min_eta": ctrl.min_eta,
    }


def _job(args: Tuple[Dict[str, float], float]) -> Dict[str, object]:
    return evaluate(*args)


def search(jobs: int = 2, grid: Optional[Dict[str, Tuple[float, ...]]] = None) -> List[Dict[str, object]]:
    """Evaluate the grid around :data:`TUNED`; admissible results first, by ``T / T_min``."""
    t_min = funnel_t_min(ScenarioConfig())["t_min_switch_s"]
    grid = grid or GRID
    names = list(grid)
    cands = []
    for combo in itertools.product(*(grid[n] for n in names)):
        v = dict(TUNED)
        v.update(dict(zip(names, combo)))
        cands.append(v)
    with Pool(max(1, min(2, jobs))) as pool:
        res = pool.map(_job, [(c, t_min) for c in cands])
    res.sort(key=lambda r: (not r["admissible"], r["t_over_t_min"] or math.inf,
                            r["metrics"]["chattering_rms_dtau_nm"]))  # type: ignore[index]
    return res


def select(results: List[Dict[str, object]]) -> Dict[str, object]:
    """The chosen point: admissible, ``T / T_min`` within :data:`T_TOL` of the best, least chattering."""
    ok = [r for r in results if r["admissible"]]
    if not ok:
        raise RuntimeError("no admissible parameter set in the grid")
    best = min(r["t_over_t_min"] for r in ok)  # type: ignore[type-var]
    near = [r for r in ok if r["t_over_t_min"] <= best + T_TOL]  # type: ignore[operator]
    return min(near, key=lambda r: r["metrics"]["chattering_rms_dtau_nm"])  # type: ignore[index]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=2, help="processes (at most 2)")
    args = ap.parse_args()
    print("| " + " | ".join(GRID) + " | admissible | T/T_min | max qdot/l | violation steps | chattering (N m) |")
    print("|" + "---|" * (len(GRID) + 5))
    results = search(args.jobs)
    for r in results:
        v, m = r["values"], r["metrics"]
        tt = r["t_over_t_min"]
        cols = [f"{v[n]:g}" for n in GRID]  # type: ignore[index]
        cols += ["yes" if r["admissible"] else "no", f"{tt:.3f}" if tt else "-",
                 f"{max(m['max_velocity_ratio']):.4f}", str(m["violation_plant_steps"]),  # type: ignore[index]
                 str(m["chattering_rms_dtau_nm"])]  # type: ignore[index]
        print("| " + " | ".join(cols) + " |")
    chosen = select(results)["values"]
    print("\nselected: " + ", ".join(f"{n}={chosen[n]:g}" for n in GRID)  # type: ignore[index]
          + ("  (= TUNED)" if chosen == TUNED else "  (differs from TUNED: update it)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
