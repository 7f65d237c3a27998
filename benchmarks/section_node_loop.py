"""Section 3, ``node_loop``: the controller node's 1 kHz loop while it controls the simulator.

The real ``ConstrainedSmcController`` (``node_timing.py controller``), the simulator and the waypoint
manager as separate processes in their own ROS domain, all on the SingleThreadedExecutor or all on
the EventsExecutor.  Per run and per executor: achieved rate (Hz), tick-to-tick period median / p99
/ max (ms), missed periods (> 1.5 x the nominal 1 ms), CPU of the controller, simulator, manager and
their sum (% of one core), and the ratios events / single.
"""

from __future__ import annotations

import statistics
from typing import Any, Dict

from benchmarks.common import (
    MISSED_FACTOR,
    NOMINAL_PERIOD_MS,
    RunOptions,
    Section,
    controlled_loop_row,
    fmt,
    load_rosutil,
    loop_cells,
    pooled_periods,
    run_helpers,
)

NUMBER = 3
KEY = "node_loop"
TITLE = "Controller node loop at 1 kHz: SingleThreadedExecutor vs EventsExecutor"


def _one_loop_run(kind: str, duration: float, config: str) -> Dict[str, Any]:
    nodes = [("sim", "sim_node.ros.two_link_sim_node", ["--params-file", config, "-p", f"executor:={kind}",
                                                      "--disable-external-lib-logs"]),
             ("manager", "constrained_smc_ros.ros.manager_node",
              ["--params-file", config, "-p", f"executor:={kind}", "-p", "keep_running:=true",
               "--disable-external-lib-logs"])]
    spec = [("controller", ["controller", "--executor", kind, "--trigger", "timer", "--duration", str(duration),
                            "--warmup", "0.5", "--params-file", config,
                            "--peer-pids", "{pid:sim}", "{pid:manager}"])]
    res, outs, load = run_helpers(spec, nodes, duration + 60.0)
    return controlled_loop_row({"executor": kind, "load_avg_1min": load}, res.get("controller"), outs)


def run(opts: RunOptions) -> Section:
    """Section 3: the controller node's 1 kHz loop, SingleThreadedExecutor vs EventsExecutor, while controlling.

    Full mode runs the two executors in the order single, events, events, single (drift in the
    machine's load over the section then weighs on both alike) and pools the two runs of each."""
    duration = 2.0 if opts.quick else 10.0
    config = str(load_rosutil().CONFIG)
    order = ["single", "events"] if opts.quick else ["single", "events", "events", "single"]
    runs = [_one_loop_run(kind, duration, config) for kind in order]
    agg: Dict[str, Dict[str, Any]] = {}
    for kind in ("single", "events"):
        good = [r for r in runs if r["executor"] == kind and "error" not in r]
        if not good:
            continue
        agg[kind] = {
            "runs": len(good), "achieved_hz": statistics.fmean(r["achieved_hz"] for r in good),
            **pooled_periods(good),
            **{k: statistics.fmean(r[k] for r in good if r[k] is not None)
               for k in ("cpu_controller_pct", "cpu_sim_pct", "cpu_manager_pct", "cpu_system_pct")},
            "load_avg_1min": [r["load_avg_1min"] for r in good],
        }
    for r in runs:
        r.pop("_periods_ns", None)
    s = Section(NUMBER, KEY, TITLE)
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
        f"on the executor named, while it controls the simulator (`sim_node.ros.two_link_sim_node`) with the waypoint "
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
        L.append(f"| {i} | {r['executor']} | {loop_cells(r)} | {r['cpu_controller_pct']:.0f} % | "
                 f"{fmt(r['cpu_sim_pct'], '.0f')} % | {fmt(r['cpu_manager_pct'], '.0f')} % | "
                 f"{r['cpu_system_pct']:.0f} % | {', '.join(r['reached']) or '-'} | {r['load_avg_1min']} |")
    if agg:
        L += ["", "Per executor (runs pooled: periods together, CPU averaged):", "",
              "| executor | achieved (Hz) | period median / p99 / max (ms) | missed | CPU controller | CPU system |",
              "|---|---|---|---|---|---|"]
        for kind, r in agg.items():
            L.append(f"| {kind} | {loop_cells(r, pooled=True)} | "
                     f"{r['cpu_controller_pct']:.0f} % | {r['cpu_system_pct']:.0f} % |")
    if verdict:
        mr = verdict["missed_ratio_events_over_single"]
        L += [
            "",
            f"Events / single in this run: controller CPU x{verdict['cpu_controller_ratio_events_over_single']:.2f}, "
            f"system CPU x{verdict['cpu_system_ratio_events_over_single']:.2f}, period p99 "
            f"x{verdict['p99_ratio_events_over_single']:.2f}, missed periods x{fmt(mr, '.2f')}.  "
            f"Better here: **{verdict['better']}**.  "
            "The EventsExecutor dispatches from a C++ event queue instead of rebuilding a wait set and "
            "walking every entity in Python on each `spin_once`, so each callback costs less CPU; with "
            "three 1 kHz nodes on 2 shared cores that CPU is what decides whether ticks come late.  "
            "Runs are sequential, so a load change between them shows in the load column; compare ratios "
            "from one report, not absolute values across reports.",
        ]
    s.lines = L
    return s
