"""Section 8, ``arm``: the package on arms from their URDF.

* The offline run of each preset (``python -m sim_node.offline_arm``, Pinocchio model against the
  MuJoCo plant, mismatch on): real-time factor (simulated / wall time of the loop), median of
  repeats, with the run's result (reached, max ratio, peak torque against the effort limit).
  Target: Panda >= 10x.
* The controller node's 1 kHz loop on the 7 Panda joints while it controls ``mujoco_sim``
  (the real ``ConstrainedSmcController`` in ``node_timing.py controller``, with the simulator and
  the manager as separate processes in their own domain): period median / p99 / max (ms), missed
  periods (> 1.5 ms), CPU of each process (% of one core).

The 7-joint controller step itself (seven laws plus RNEA, us) is in section 1.
"""

from __future__ import annotations

import os
import statistics
import tempfile
from typing import Any, Dict, List

from benchmarks.common import (
    RunOptions,
    Section,
    controlled_loop_row,
    fmt,
    load_avg,
    loop_cells,
    pooled_periods,
    run_helpers,
)

NUMBER = 8
KEY = "arm"
TITLE = "Arms from their URDF: offline real-time factor and the 7-joint loop at 1 kHz"
CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config")


def _offline(robot: str, repeats: int) -> Dict[str, Any]:
    from sim_node.loops.arm import build_parser, run_arm, scenario_from_args

    runs = [run_arm(scenario_from_args(build_parser().parse_args(["--robot", robot])))[0] for _ in range(repeats)]
    m = runs[-1]
    return {"robot": robot, "repeats": repeats,
            "real_time_factor": statistics.median(r["real_time_factor"] for r in runs),
            "wall_time_s": statistics.median(r["wall_time_s"] for r in runs), "completed": m["completed"],
            "t_waypoints": m["t_waypoints"], "max_velocity_ratio": max(m["max_velocity_ratio"]),
            "peak_over_limit": max(p / lim for p, lim in zip(m["peak_torque_nm"], m["effort_limits_nm"])),
            "saturation_steps": m["saturation_steps"]}


def _paper_rtf() -> float:
    """The two-link paper scenario's offline real-time factor, in the same run: the host's speed
    now (this shared machine's speed varies by 2 to 3x from day to day)."""
    from sim_node.loops.paper import ScenarioConfig, run_scenario

    return float(run_scenario(ScenarioConfig())[0]["real_time_factor"])


def _description_file(robot: str) -> str:
    """A parameter file that gives the controller and mujoco_sim the preset's URDF."""
    import yaml

    from constrained_smc_ros.models.presets import preset_urdf

    xml = preset_urdf(robot)
    doc = {f"/**/{node}": {"ros__parameters": {"robot_description": xml}}
           for node in ("constrained_smc_controller", "mujoco_sim")}
    fd, path = tempfile.mkstemp(prefix=f"csmc_{robot}_", suffix=".yaml")
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump(doc, f)
    return path


def _loop_run(robot: str, duration: float) -> Dict[str, Any]:
    params = os.path.join(CONFIG, f"{robot}.yaml")
    waypoints = os.path.join(CONFIG, f"{robot}_waypoints.yaml")
    desc = _description_file(robot)
    try:
        nodes = [("sim", "sim_node.ros.mujoco_sim_node", ["--params-file", params, "--params-file", desc,
                                                     "--disable-external-lib-logs"], None),
                 ("manager", "constrained_smc_ros.ros.manager_node",
                  ["--params-file", params, "-p", f"waypoints_file:={waypoints}", "-p", "keep_running:=true",
                   "--disable-external-lib-logs"], None)]
        spec = [("controller", ["controller", "--executor", "events", "--trigger", "state", "--duration",
                                str(duration), "--warmup", "0.5", "--params-file", params, "--params-file", desc,
                                "--peer-pids", "{pid:sim}", "{pid:manager}"])]
        res, outs, load = run_helpers(spec, nodes, duration + 90.0)
    finally:
        os.unlink(desc)
    return controlled_loop_row({"robot": robot, "load_avg_1min": load}, res.get("controller"), outs)


def run(opts: RunOptions) -> Section:
    """Section 8: offline real-time factor of the presets and the 7-joint ROS loop."""
    repeats = 1 if opts.quick else 3
    offline = [_offline(robot, repeats) for robot in ("panda", "ur5")]
    paper_rtf = statistics.median(_paper_rtf() for _ in range(repeats))
    loops = [_loop_run("panda", 3.0 if opts.quick else 8.0) for _ in range(1 if opts.quick else 2)]
    good = [r for r in loops if "error" not in r]
    s = Section(NUMBER, KEY, TITLE)
    pooled = pooled_periods(good) if good else None
    cpu = {k: statistics.fmean(r[k] for r in good if r[k] is not None) for k in
           ("cpu_controller_pct", "cpu_sim_pct", "cpu_manager_pct")} if good else {}
    for r in loops:
        r.pop("_periods_ns", None)
    s.data = {"offline": offline, "paper_offline_rtf": paper_rtf, "loop_runs": loops, "loop_pooled": pooled,
              "loop_cpu_pct": cpu,
              "target_panda_rtf": 10.0,
              "panda_rtf_met": offline[0]["real_time_factor"] >= 10.0, "load_avg_1min": load_avg()}
    s.lines = [f"Offline (`python -m sim_node.offline_arm --robot R`, mismatch on): median of {repeats} run(s).",
               "",
               "| robot | real-time factor | loop wall (s) | reached | max ratio | max peak / effort limit | "
               "saturated steps |",
               "|---|---|---|---|---|---|---|"]
    s.lines += [f"| {o['robot']} | {fmt(o['real_time_factor'])} | {fmt(o['wall_time_s'])} | "
                f"{', '.join(f'{k} {v:.2f} s' for k, v in o['t_waypoints'].items())} | {o['max_velocity_ratio']:.3f} | "
                f"{o['peak_over_limit']:.3f} | {o['saturation_steps']} |" for o in offline]
    s.lines += ["", f"Target offline Panda >= 10x: **{'met' if s.data['panda_rtf_met'] else 'not met'}**; in the "
                f"same run the two-link paper scenario (section 2) runs at {paper_rtf:.1f}x, so the Panda "
                f"costs {paper_rtf / offline[0]['real_time_factor']:.2f} times its wall time per simulated second.",
                ""]
    if pooled is not None:
        s.lines += [
            f"The controller node on the 7 Panda joints (state-triggered, events executor) against "
            f"`mujoco_sim` and the manager, {len(good)} run(s) pooled:",
            "",
            "| achieved (Hz) | period median / p99 / max (ms) | missed | CPU controller / sim / manager (%) |",
            "|---|---|---|---|",
            f"| {loop_cells({'achieved_hz': statistics.fmean(r['achieved_hz'] for r in good), **pooled}, True)} | "
            f"{fmt(cpu.get('cpu_controller_pct'))} / {fmt(cpu.get('cpu_sim_pct'))} / "
            f"{fmt(cpu.get('cpu_manager_pct'))} |",
        ]
    bad: List[str] = [r["error"] for r in loops if "error" in r]
    if bad:
        s.lines += ["", "Loop runs that failed: " + "; ".join(bad)]
    return s
