"""Section 7, ``robustness``: payload (kg) x friction scale grid, against the assumed uncertainty.

Each cell is the offline scenario with that payload and scaled friction: waypoints reached,
``max |qdot| / l``, violation plant steps and the true ``max |Psi_j|`` (rad/s^2) of computed torque
with the exact nominal model (``q_ddot_j = Psi_j + nu_j``, ``Gamma = 1``, eqs. 64-65), compared
with the assumed ``Psi_M`` of eq. (8).  Cells run in a process pool (``--jobs``, at most 2).
"""

from __future__ import annotations

from multiprocessing import Pool
from typing import Any, Dict, Tuple

from benchmarks.common import RunOptions, Section
from benchmarks.scenario import paper_config
from benchmarks.tune import TUNED, config_of
from sim_node.loops.paper import ScenarioConfig, run_scenario

NUMBER = 7
KEY = "robustness"
TITLE = "Robustness grid: payload x friction"


GRID_PAYLOAD_KG = (0.0, 30.0, 60.0, 90.0, 120.0)
GRID_FRICTION = (0.5, 1.0, 2.0, 3.0)
QUICK_GRID_PAYLOAD_KG = (0.0, 120.0)
QUICK_GRID_FRICTION = (1.0, 3.0)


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


def run(opts: RunOptions) -> Section:
    """Section 7: payload x friction grid; reached / max ratio / violation and the true uncertainty."""
    pays = QUICK_GRID_PAYLOAD_KG if opts.quick else GRID_PAYLOAD_KG
    fricts = QUICK_GRID_FRICTION if opts.quick else GRID_FRICTION
    sets = ("paper",) if opts.quick else ("paper", "tuned")
    cells = [(n, p, f) for n in sets for p in pays for f in fricts]
    with Pool(max(1, min(2, opts.jobs))) as pool:
        res = pool.map(_grid_cell, cells)
    s = Section(NUMBER, KEY, TITLE)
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
