"""Section 9, ``scenario_cpu``: CPU of each node of ``launch/paper_scenario.sh`` during the motion.

The scenario exactly as a user starts it (the launch script, ``config/two_link.yaml``, 1 kHz), in
four configurations: one robot with recording (the default) and with ``--no-bag``, and two
namespaced robots (``--namespace robot1`` and ``robot2``) started together in one domain, with and
without recording; each twice, with the manager's ``velocity_bounds`` sent on delta (the default)
and on every joint state (``bounds_send_on_delta: false`` in a copy of the parameter file), so that
both come from one run.  Each script runs in its own session; its node processes (controller,
two_link_sim, manager, recorder) are found by their command line (``python -m <module>``) among the
processes of that session (:mod:`benchmarks.scenario_launch`).  The window is the motion: from the
manager's ``motion started`` line (the brake is released: the first state with a torque) to its
``reached C`` line; with two robots one common window, from the later robot's start to the first
``reached C`` (``--quick``: a fixed 3 s from 0.5 s after the (last) motion started, then the
scripts are interrupted).  ``/proc/<pid>/stat`` utime + stime of each node at both ends (and of
each of its threads, ``/proc/<pid>/task``; :mod:`benchmarks.proc_cpu`) give % of one core
(2 cores = 200 %).  The simulated world's paused time: :meth:`benchmarks.scenario_launch.Launch.paused`.

Per second of simulated motion: % of a core divided by the share of the window the world was not
paused (a loaded machine pauses the world, and the nodes idle meanwhile); B, C and the
``velocity_bounds`` messages per wall second from each manager's summary.

Offline (:func:`benchmarks.bound_stream.offline_bound_stream`): the paper scenario with the
controller obeying the manager's bound stream as its ``BoundArbiter`` takes it, each message taken
0, 1 or 2 periods late: the worst excess of the controller's bound over the true funnel.

Full mode: two repeats of every configuration (interleaved), medians; ``--quick``: one each.
The load average is taken at the end of every run.  Never imports rclpy.
"""

from __future__ import annotations

import statistics
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from benchmarks.bound_stream import OFFLINE_START_S, offline_bound_stream
from benchmarks.common import RunOptions, Section, fmt
from benchmarks.proc_cpu import CLK_TCK
from benchmarks.scenario_launch import LAST_WAYPOINT, QUICK_DELAY_S, QUICK_WINDOW_S, run_launches

NUMBER = 9
KEY = "scenario_cpu"
TITLE = "Scenario CPU per node"

#: suffix of a configuration's key whose manager publishes velocity_bounds on every joint state
#: (``bounds_send_on_delta: false``, the "before" of the before/after table)
EVERY_STATE = ", bounds every state"
#: the configurations: (key, namespaces, recording, velocity_bounds sent on delta); each with
#: send-on-delta (the default) and with bounds on every state, run interleaved
CONFIGS: List[Tuple[str, Tuple[str, ...], bool, bool]] = [
    (key + suffix, namespaces, record, on)
    for key, namespaces, record in (("one robot, recording", ("",), True),
                                    ("one robot, --no-bag", ("",), False),
                                    ("two robots, recording", ("robot1", "robot2"), True),
                                    ("two robots, --no-bag", ("robot1", "robot2"), False))
    for suffix, on in (("", True), (EVERY_STATE, False))
]


def _median(values: Sequence[Optional[float]]) -> Optional[float]:
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def _aggregate(rows: List[Dict[str, Any]]) -> Dict[str, Any]:
    good = [r for r in rows if "error" not in r]
    if not good:
        return {"runs": 0}
    nodes = list(good[0]["cpu_pct"])
    n_robots = len(good[0]["robots"])
    agg: Dict[str, Any] = {
        "runs": len(good),
        "cpu_pct": {n: _median([r["cpu_pct"][n] for r in good]) for n in nodes},
        "cpu_total_pct": _median([r["cpu_total_pct"] for r in good]),
        "cpu_per_sim_pct": {n: _median([r.get("cpu_per_sim_pct", {}).get(n) for r in good]) for n in nodes},
        "cpu_per_sim_total_pct": _median([r.get("cpu_per_sim_total_pct") for r in good]),
        "main_thread_pct": {n: _median([r["main_thread_pct"][n] for r in good]) for n in nodes},
        "other_threads_pct": {n: _median([r["other_threads_pct"][n] for r in good]) for n in nodes},
        "paused_pct": [_median([r["robots"][k]["paused_pct"] for r in good]) for k in range(n_robots)],
        "paused_ms": [_median([r["robots"][k]["paused_ms"] for r in good]) for k in range(n_robots)],
        "sim_log_paused_ms": [_median([r["robots"][k]["sim_log_paused_ms"] or 0.0 for r in good])
                              for k in range(n_robots)],
        "window_s": _median([r["window_s"] for r in good]),
        "t_last_s": [_median([r["robots"][k]["reached"].get(LAST_WAYPOINT) for r in good]) for k in range(n_robots)],
        # from the managers' summaries (None in --quick: the scripts are interrupted before C)
        "t_b_s": [_median([(r["robots"][k]["summary"].get("reached") or {}).get("B") for r in good])
                  for k in range(n_robots)],
        "t_c_s": [_median([(r["robots"][k]["summary"].get("reached") or {}).get(LAST_WAYPOINT) for r in good])
                  for k in range(n_robots)],
        "bounds_per_s": [_median([r["robots"][k]["summary"].get("velocity_bounds_per_s") for r in good])
                         for k in range(n_robots)],
        "completed": [sum(1 for r in good if r["robots"][k]["completed"]) for k in range(n_robots)],
        "load_avg_1min": [r["load_avg_1min"] for r in rows],
    }
    # the busiest threads other than the main one, per node (median of their % over the runs)
    threads: Dict[str, Dict[str, float]] = {}
    for n in nodes:
        names = {t for r in good for rb in r["robots"] for t in rb["nodes"][n]["threads_pct"]}
        threads[n] = {t: _median([sum(rb["nodes"][n]["threads_pct"].get(t, 0.0) for rb in r["robots"])
                                  for r in good]) or 0.0 for t in names}
    agg["threads_pct"] = {n: dict(sorted(v.items(), key=lambda kv: -kv[1])[:6]) for n, v in threads.items()}
    return agg


def _pct(x: Optional[float], spec: str = ".1f") -> str:
    return "-" if x is None else f"{x:{spec}} %"


def measure(configs: Sequence[Tuple[str, Tuple[str, ...], bool, bool]], repeats: int, quick: bool
            ) -> Tuple[List[Dict[str, Any]], Dict[str, Dict[str, Any]]]:
    """Every configuration ``repeats`` times (interleaved): the runs and the medians per configuration."""
    rows: List[Dict[str, Any]] = []
    for rep_ in range(repeats):
        for key, namespaces, record, on in configs:
            row = run_launches(namespaces, record, quick, send_on_delta=on)
            row["config"], row["repeat"] = key, rep_
            rows.append(row)
    for r in rows:
        for rb in r.get("robots", []):
            rb.pop("pids", None)
    return rows, {key: _aggregate([r for r in rows if r["config"] == key]) for key, _, _, _ in configs}


def _ratio(a: Optional[float], b: Optional[float]) -> str:
    return "-" if a is None or b is None or b == 0.0 else f"{a / b:.2f}"


def before_after_lines(per_config: Dict[str, Dict[str, Any]]) -> List[str]:
    """Send-on-delta against bounds on every state, per configuration pair of one run: % of a core
    per node and in total, velocity_bounds messages per wall second, B and C; the ratios after /
    before of % of a core per wall second and per second of simulated motion (the paused share of
    the window taken out: a loaded machine pauses the world, and the nodes idle meanwhile)."""
    L = ["| configuration | | controller | sim | manager | recorder | total | paused | velocity_bounds / s | "
         "B (s) | C (s) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, _, _, on in CONFIGS:
        if not on or key + EVERY_STATE not in per_config:
            continue
        after, before = per_config[key], per_config[key + EVERY_STATE]
        if not (after.get("runs") and before.get("runs")):
            continue
        for label, a in (("every state (before)", before), ("on delta (after)", after)):
            c = a["cpu_pct"]
            L.append(f"| {key} | {label} | {_pct(c['controller'])} | {_pct(c['sim'])} | {_pct(c['manager'])} | "
                     f"{_pct(c.get('recorder'))} | **{_pct(a['cpu_total_pct'])}** | "
                     f"{' / '.join(_pct(x, '.1f') for x in a['paused_pct'])} | "
                     f"{' / '.join(fmt(x, '.0f') for x in a['bounds_per_s'])} | "
                     f"{' / '.join(fmt(x, '.3f') for x in a['t_b_s'])} | "
                     f"{' / '.join(fmt(x, '.3f') for x in a['t_c_s'])} |")
        for what, node_key, total_key in (
            ("after / before", "cpu_pct", "cpu_total_pct"),
            ("after / before, per simulated s", "cpu_per_sim_pct", "cpu_per_sim_total_pct"),
        ):
            ca, cb = after[node_key], before[node_key]
            L.append(
                f"| {key} | {what} | {_ratio(ca['controller'], cb['controller'])} | "
                f"{_ratio(ca['sim'], cb['sim'])} | {_ratio(ca['manager'], cb['manager'])} | "
                f"{_ratio(ca.get('recorder'), cb.get('recorder'))} | "
                f"**{_ratio(after[total_key], before[total_key])}** | | | | |"
            )
    return L


def offline_lines(quick: bool) -> Tuple[List[str], List[Dict[str, Any]]]:
    """The offline paper scenario with the controller obeying the bound stream through its
    arbiter (:func:`offline_bound_stream`): bounds on every state and on delta, each message taken
    0, 1 (the default allowance ``bounds_latency_s``) and 2 periods late."""
    lags = (0, 1) if quick else (0, 1, 2)
    runs = [offline_bound_stream(send_on_delta=on, lag=lag) for lag in lags for on in (False, True)]
    L = [
        "| velocity_bounds | taken late by | messages / s | worst (controller bound - funnel), whole run | "
        f"after the first {OFFLINE_START_S * 1e3:g} ms | B (s) | C (s) | max qdot / l |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        L.append(
            f"| {'on delta' if r['send_on_delta'] else 'every state'} | {r['lag_periods']} period(s) | "
            f"{r['messages_per_s']:.1f} | {r['worst_excess_rad_s']:+.2e} rad/s at {r['worst_excess_t_s']:.3f} s | "
            f"{r['worst_excess_after_start_rad_s']:+.2e} rad/s | {fmt(r['t_b_s'], '.3f')} | "
            f"{fmt(r['t_c_s'], '.3f')} | {max(r['max_velocity_ratio']):.4f} |"
        )
    return L, runs


def run(opts: RunOptions) -> Section:
    """Section 9: CPU of the scenario's nodes during the motion, eight configurations (four, each
    with velocity_bounds on delta and on every state); the offline check of the bound stream."""
    repeats = 1 if opts.quick else 2
    t0 = time.monotonic()
    rows, per_config = measure(CONFIGS, repeats, opts.quick)
    offline, offline_runs = offline_lines(opts.quick)
    s = Section(NUMBER, KEY, TITLE)
    window = (
        f"a fixed {QUICK_WINDOW_S:g} s from {QUICK_DELAY_S:g} s after the (last) motion started "
        "(`--quick`; the scripts are then interrupted)"
        if opts.quick
        else f"from the manager's `motion started` (brake released) to its `reached {LAST_WAYPOINT}` line; with "
        f"two robots one common window, from the later robot's start to the first `reached {LAST_WAYPOINT}`"
    )
    s.data = {
        "repeats": repeats,
        "window": window,
        "quick_window_s": QUICK_WINDOW_S if opts.quick else None,
        "clk_tck": CLK_TCK,
        "runs": rows,
        "per_config": per_config,
        "offline_bound_stream": offline_runs,
        "wall_s": time.monotonic() - t0,
        "issue_12_table_pct": {"controller": 41.8, "sim": 33.6, "manager": 22.8, "recorder": 20.5, "total": 118.7},
    }
    L = [
        "`launch/paper_scenario.sh` as a user starts it (`config/two_link.yaml`, 1 kHz, every node on the "
        "EventsExecutor, controller `trigger: state`): one robot, and two robots started together in one domain "
        "(`--namespace robot1`, `--namespace robot2`), each with recording (the default: the rosbag2 recorder "
        "node) and with `--no-bag`, each with `velocity_bounds` sent on delta (the default) and on every joint "
        f"state (`{EVERY_STATE[2:]}`: `bounds_send_on_delta: false`, the behaviour before).  Node processes "
        "found by their command line in each script's session; "
        f"window: {window}.  CPU = `/proc/<pid>/stat` utime + stime over the window, % of one core "
        "(2 cores = 200 %); with two robots each cell is the sum of both robots' nodes of that kind.  "
        f"{'Median of ' + str(repeats) + ' runs' if repeats > 1 else 'One run'} per configuration "
        "(configurations interleaved).  **paused**: wall time minus simulated time between the robot's "
        "manager's `motion started` line and its last line of the window (joint states are stamped start + "
        "simulated time), % of that wall time, per robot; **sim log**: the simulator's running total from its "
        "last `paused the "
        "simulated world ... in all` warning (throttled, a lower bound).",
        "",
        "| configuration | runs | controller | sim | manager | recorder | total | paused (% of window) | "
        "paused ms (sim log ms) | window wall (s) / C reached at (s) | completed | load avg (1 min) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, _, _, _ in CONFIGS:
        a = per_config[key]
        if not a.get("runs"):
            errs = [r.get("error", "") for r in rows if r["config"] == key]
            L.append(
                f"| {key} | 0 | error: {errs[0][:300]!r} | | | | | | | | | "
                f"{[r.get('load_avg_1min') for r in rows if r['config'] == key]} |"
            )
            continue
        c, runs = a["cpu_pct"], a["runs"]
        paused = " / ".join(
            f"{fmt(p, '.0f')} (log {fmt(q, '.0f')})" for p, q in zip(a["paused_ms"], a["sim_log_paused_ms"])
        )
        windows = fmt(a["window_s"], ".2f")
        t_last = " / ".join(fmt(t, ".2f") for t in a["t_last_s"])
        done = "- (window only)" if opts.quick else " / ".join(f"{n} of {runs}" for n in a["completed"])
        L.append(
            f"| {key} | {runs} | {_pct(c['controller'])} | {_pct(c['sim'])} | {_pct(c['manager'])} | "
            f"{_pct(c.get('recorder'))} | **{_pct(a['cpu_total_pct'])}** | "
            f"{' / '.join(_pct(x, '.2f') for x in a['paused_pct'])} | {paused} | {windows} / {t_last} | {done} | "
            f"{', '.join(str(x) for x in a['load_avg_1min'])} |"
        )
    one = per_config[CONFIGS[0][0]]
    if one.get("runs"):
        L += [
            "",
            f"Where each node's CPU goes by thread ({CONFIGS[0][0]}, medians): the main thread runs the "
            "executor and every Python callback; the others are Fast DDS's (`dds.*`: receive, events, shared "
            "memory) and the executor's own.",
            "",
            "| node | main thread | other threads | busiest other threads |",
            "|---|---|---|---|",
        ]
        for n in one["cpu_pct"]:
            busiest = ", ".join(f"{t} {v:.1f} %" for t, v in one["threads_pct"][n].items() if v >= 0.1) or "-"
            L.append(f"| {n} | {_pct(one['main_thread_pct'][n])} | {_pct(one['other_threads_pct'][n])} | {busiest} |")
    L += [
        "",
        "Issue 12 measured (default scenario, 6 s window): controller 41.8 %, sim 33.6 %, manager 22.8 %, "
        "recorder 20.5 %, total 118.7 %; the simulated world paused for 14 % of the run.",
    ]
    L += [
        "",
        "Before and after `velocity_bounds` on delta, from the table above (medians; velocity_bounds per "
        "wall second since the motion started and B, C from the managers' summaries, per robot):",
        "",
    ]
    L += before_after_lines(per_config)
    L += [
        "",
        "The offline paper scenario with the controller obeying the bound stream as its `BoundArbiter` "
        "takes it (`offline_bound_stream`; each message taken when the controller's newest state is 0, 1 or 2 "
        "periods newer than the state it was computed from; the manager's allowance `bounds_latency_s` is 1 "
        "period): the worst excess of the controller's bound over the true funnel at the same state.",
        "",
    ]
    L += offline
    bad = [f"{r['config']} #{r['repeat'] + 1}: {r['error'][:300]}" for r in rows if "error" in r]
    if bad:
        L += ["", "Runs without a result: " + "; ".join(bad)]
    s.lines = L
    return s
