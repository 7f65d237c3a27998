"""Section 2, ``offline``: speed of the offline scenario (1 kHz controller, 0.1 ms RK4 plant).

Wall time (s, median / min / max of several runs) and real-time factor (simulated s per wall s) of
``run_scenario`` on the paper's scenario (A -> B -> C, friction, 80 kg payload), plus the CPU time
(``time.process_time``, s) and its real-time factor, with the load average before and after.
Target >= 20x.
"""

from __future__ import annotations

import statistics
import time
from typing import Any, Dict

from benchmarks.common import RunOptions, Section, load_avg
from benchmarks.scenario import paper_config
from sim_node.loops.paper import run_scenario

NUMBER = 2
KEY = "offline"
TITLE = "Offline scenario at 1 kHz, 0.1 ms RK4"


def run(opts: RunOptions) -> Section:
    """Section 2: wall time and real-time factor of the default offline scenario."""
    runs = 2 if opts.quick else 7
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
    s = Section(NUMBER, KEY, TITLE)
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
