"""Section 6, ``baselines``: other controllers on the same plant, scenario and payload.

(a) the tracking law alone, (b) computed-torque PD with ros2_control-style velocity / effort
saturation, (c) this controller (paper and tuned sets), all through ``run_scenario`` (classes in
``benchmarks/baselines.py``).  Per controller: waypoints reached, time to C (s),
``max |qdot_j| / l_j`` (eq. 61), time at or above the bound (s), peak torque (N m) and chattering
(RMS torque change per control step, N m).
"""

from __future__ import annotations

from typing import Any, Dict

from benchmarks.baselines import TrackingOnlyController, capture, pd_factory
from benchmarks.common import RunOptions, Section
from benchmarks.scenario import paper_config
from benchmarks.tune import TUNED, config_of
from sim_node.loops.paper import run_scenario

NUMBER = 6
KEY = "baselines"
TITLE = "Baselines on the same plant, scenario and payload"


#: PD baseline (b): kp (1/s^2), kd (1/s) critically damped, effort clamp per joint (N m).
PD_KP = 400.0
PD_KD = 40.0
PD_EFFORT_NM = (3000.0, 1500.0)


def _row(m: Dict[str, Any], h: float) -> Dict[str, Any]:
    tw = m["t_waypoints"]
    last = m["waypoints"][-1]
    return {"reached": m["reached"], "all_reached": last in tw, "time_s": tw.get(last),
            "max_velocity_ratio": m["max_velocity_ratio"],
            "time_above_bound_s": m["violation_plant_steps"] * h,
            "max_violation_deg_s": m["max_violation_deg_s"], "peak_torque_nm": m["peak_torque_nm"],
            "chattering_rms_dtau_nm": m["chattering_rms_dtau_nm"]}


def run(opts: RunOptions) -> Section:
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
    s = Section(NUMBER, KEY, TITLE)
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
