"""Section 5, ``time_to_finish``: time to reach C against the funnel's limit ``T_min`` of eq. (61).

``T / T_min`` (T in s) for the paper's parameters and for :data:`benchmarks.tune.TUNED`, with
``T_min`` per segment to ``Delta = 0`` and to the 5 mm switch distance (s), per-segment times (s),
``max |qdot_j| / l_j``, violation plant steps, chattering (N m), and the theory's conditions measured
along each run: eq. (15) for ``a0``, eqs. (10), (12) ``eta > eta_m``, eq. (11)
``|eta_dot| <= etadot_M``, eq. (8) ``|Psi_j| <= Psi_M`` and ``Gamma_m <= 1 <= Gamma_M``.
Target ``T / T_min <= 1.10`` with zero violations.
"""

from __future__ import annotations

from typing import Any, Dict

from benchmarks.baselines import InstrumentedController, capture
from benchmarks.common import RunOptions, Section
from benchmarks.scenario import funnel_t_min, paper_config
from benchmarks.tune import TUNED, config_of, theory_checks
from constrained_smc_ros.core.paper import DEG
from sim_node.loops.paper import ScenarioConfig, run_scenario

NUMBER = 5
KEY = "time_to_finish"
TITLE = "Time to finish against the funnel's physical limit"


def _instrumented_run(cfg: ScenarioConfig) -> Dict[str, Any]:
    factory, built = capture(InstrumentedController)
    m, _ = run_scenario(cfg, controller_factory=factory, measure_psi=True)
    ctrl = built[0]
    checks = theory_checks(cfg, ctrl.max_eta_dot, ctrl.min_eta, m["max_abs_psi"])  # type: ignore[arg-type]
    return {"metrics": m, "checks": checks, "max_eta_dot": ctrl.max_eta_dot, "min_eta": ctrl.min_eta}


def run(opts: RunOptions) -> Section:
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
    s = Section(NUMBER, KEY, TITLE)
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
