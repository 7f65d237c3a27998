"""Section 3b, ``recorder_impact``: section 3's loop without and with the rosbag2 recorder.

On the EventsExecutor (controller forced to the timer trigger): period median / p99 / max (ms),
missed periods, CPU of each process, of the control system and of the whole system (% of one core),
the recorder's own CPU, the ratios with / without, and the joint states the simulator published
within the window against those of them found in the bag (messages, matched by header stamp).
"""

from __future__ import annotations

import os
import statistics
from typing import Any, Dict, List, Optional

from benchmarks.common import (
    MISSED_FACTOR,
    NOMINAL_PERIOD_MS,
    RunOptions,
    Section,
    fmt,
    load_rosutil,
    loop_cells,
    loop_figures,
    pooled_periods,
    reached_waypoints,
    run_helpers,
)

NUMBER = "3b"
KEY = "recorder_impact"
TITLE = "Recorder impact on the 1 kHz controller loop"


RECORDER_MODULE = "constrained_smc_ros.ros.recorder_node"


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

    from constrained_smc_ros.analysis.bag_reader import topic_counts

    tmp = tempfile.mkdtemp(prefix="csmc_bench_bag_")
    bag = os.path.join(tmp, "bag")
    nodes = [("manager", "constrained_smc_ros.ros.manager_node",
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
        row["reached"] = reached_waypoints(outs.get("manager", ""))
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


def run(opts: RunOptions) -> Section:
    """Section 3b: the controller loop with and without the rosbag2 recorder running.

    Full mode: without, with, with, without (10 s each); quick: without, with (2 s each)."""
    duration = 2.0 if opts.quick else 10.0
    config = str(load_rosutil().CONFIG)
    order = [False, True] if opts.quick else [False, True, True, False]
    runs = [_one_recorder_run(w, duration, config) for w in order]
    agg: Dict[str, Dict[str, Any]] = {}
    for arm, flag in (("without", False), ("with", True)):
        good = [r for r in runs if r["recorder"] is flag and "error" not in r]
        if not good:
            continue

        def mean(k: str) -> Optional[float]:
            v = [r[k] for r in good if r.get(k) is not None]
            return statistics.fmean(v) if v else None

        agg[arm] = {
            "runs": len(good), "achieved_hz": mean("achieved_hz"), **pooled_periods(good),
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
    s = Section(NUMBER, KEY, TITLE)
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
        "bag's total joint_states (`bag_reader.topic_counts`, the whole recording) beside it.",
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
        if not r["recorder"]:
            bagtxt, tot = f"- / {r['joint_states_published_in_window']}", "-"
        elif "bag_error" in r:
            bagtxt, tot = f"bag error: {r['bag_error'][:120]!r}", "-"
        else:
            bagtxt = (f"{r['joint_states_in_bag_of_window']} / {r['joint_states_published_in_window']} "
                      f"({r['joint_states_lost_in_window']})")
            tot = f"{r['bag_joint_states_total']} / {r['bag_messages_total']}"
        L.append(f"| {i} | {arm} | {loop_cells(r)} | {r['cpu_controller_pct']:.0f} % | "
                 f"{fmt(r['cpu_sim_pct'], '.0f')} % | {fmt(r['cpu_manager_pct'], '.0f')} % | "
                 f"{_pc(r['cpu_recorder_pct'])} | {r['cpu_control_system_pct']:.0f} % | "
                 f"{r['cpu_system_pct']:.0f} % | {bagtxt} | {tot} | {r['load_avg_1min']} |")
    if agg:
        L += ["", "Per arm (runs pooled: periods together, CPU averaged):", "",
              "| recorder | achieved (Hz) | period median / p99 / max (ms) | missed | CPU controller | CPU recorder | "
              "CPU control | CPU system | joint_states bag / published in window (lost) |",
              "|---|---|---|---|---|---|---|---|---|"]
        for arm, r in agg.items():
            bagtxt = (f"{r['joint_states_in_bag_of_window']} / {r['joint_states_published_in_window']} "
                      f"({r['joint_states_lost_in_window']})" if "joint_states_in_bag_of_window" in r
                      else f"- / {r['joint_states_published_in_window']}")
            L.append(f"| {arm} | {loop_cells(r, pooled=True)} | "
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
