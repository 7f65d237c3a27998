"""``profile_scenario.py report``: the per-node breakdown of the cProfile runs of ``run``.

Per profiled node: own time by category (executor, message objects, publish, core computation,
node callbacks, logging, graph queries, bag writing, ...; C builtins such as ``math.fsum`` are
counted in their callers' category), the top functions by own time with their share, and
per-callback cost (cumulative us per call); every own time is corrected for cProfile's own cost
per call (:func:`calibrate`, :func:`corrected_own_times`).  Prints Markdown, writes
``DIR/report.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import time
from typing import Any, Dict, List, Optional, Tuple


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``report`` takes ``--out`` only."""


#: (category, test on (filename, funcname)), first match wins; C builtins not named here are
#: counted in the category of their callers
_RULES: List[Tuple[str, Any]] = [
    ("profiler", lambda f, n: "_lsprof" in n),
    ("executor: spin_once (C++)", lambda f, n: f == "~" and "spin_once" in n),
    ("publish (C: Python->C, CDR, DDS write)", lambda f, n: (f == "~" and "Publisher" in n and "publish" in n)
     or f.endswith("rclpy/publisher.py")),
    ("serialize_message", lambda f, n: f.endswith("rclpy/serialization.py")
     or (f == "~" and "serialize" in n)),
    ("message objects (Python __init__, properties, __eq__)",
     lambda f, n: re.search(r"/(\w+_msgs|builtin_interfaces|rcl_interfaces)/msg/_\w+\.py$", f) is not None),
    ("logging", lambda f, n: "rcutils_logger" in f or f.endswith("rclpy/logging.py") or (f == "~" and "logging" in n)),
    ("graph queries", lambda f, n: f.endswith("rclpy/topic_endpoint_info.py")
     or (f == "~" and ("get_publishers_info" in n or "get_subscriptions_info" in n or "count_" in n
                       or "get_node_names" in n))
     or (f.endswith("rclpy/node.py")
         and ("info_by_topic" in n or n.startswith("count_") or n.startswith("_get_info")))),
    ("spin loop (Python: run_node, rclpy.ok)", lambda f, n: (f.endswith("ros/spin.py") and n == "run_node")
     or f.endswith("rclpy/utilities.py") or f.endswith("rclpy/context.py")),
    ("rclpy other (Python)", lambda f, n: "/rclpy/" in f),
    ("bag writing (rosbags, Python)", lambda f, n: "/rosbags/" in f or "/mcap" in f or "zstandard" in f),
    ("core computation", lambda f, n: re.search(
        r"constrained_smc_ros/(core|models)/|sim_node/(plants|drive)/", f) is not None),
    ("node callbacks (glue)", lambda f, n: re.search(r"constrained_smc_ros/ros/|sim_node/ros/", f) is not None),
]
BUILTIN_OTHER = "C builtins (callers unknown)"


def calibrate(timer: str, n: int = 200_000) -> Dict[str, float]:
    """cProfile's own cost per profiled call (s), measured here with the profile's timer: the part
    booked on the callee (``callee_*``) and on its caller (``caller_*``), for a Python function
    and for a C builtin."""
    import cProfile
    import math
    import pstats

    clock = time.thread_time if timer == "thread" else time.perf_counter

    def f() -> None:
        pass

    def g(n: int) -> None:
        for _ in range(n):
            f()

    def h(n: int) -> None:
        x = 0.5
        for _ in range(n):
            math.cos(x)

    def base(n: int) -> None:
        for _ in range(n):
            pass

    def plain(fn) -> float:
        t0 = time.thread_time()
        fn(n)
        return time.thread_time() - t0

    def profiled(fn) -> Dict[str, float]:
        p = cProfile.Profile(clock)
        p.enable()
        fn(n)
        p.disable()
        return {k[2]: v[2] for k, v in pstats.Stats(p).stats.items()}  # type: ignore[attr-defined]

    t_base = plain(base)
    pg, ph = profiled(g), profiled(h)
    t_f = max(0.0, plain(g) - t_base)  # the calls themselves, unprofiled
    t_cos = max(0.0, plain(h) - t_base)
    cos = next(v for k, v in ph.items() if "math.cos" in k)
    return {"callee_py": max(0.0, (pg["f"] - 0.5 * t_f) / n), "caller_py": max(0.0, (pg["g"] - t_base - 0.5 * t_f) / n),
            "callee_c": max(0.0, (cos - 0.5 * t_cos) / n), "caller_c": max(0.0, (ph["h"] - t_base - 0.5 * t_cos) / n)}


def corrected_own_times(stats: Dict[Any, Any], cal: Dict[str, float]) -> Dict[Any, float]:
    """Own time of every function minus cProfile's cost of its calls (``calibrate``): ncalls x the
    callee part, and for every call it made, the caller part."""
    out: Dict[Any, float] = {}
    made: Dict[Any, float] = {}
    for callee, v in stats.items():
        part = cal["caller_c"] if callee[0] == "~" else cal["caller_py"]
        for caller, cv in v[4].items():
            made[caller] = made.get(caller, 0.0) + cv[1] * part
    for key, v in stats.items():
        callee = cal["callee_c"] if key[0] == "~" else cal["callee_py"]
        out[key] = max(0.0, v[2] - v[1] * callee - made.get(key, 0.0))
    return out


def _category(key: Tuple[str, int, str], stats: Dict[Any, Any], depth: int = 0,
              own: Optional[Dict[Any, float]] = None) -> Dict[str, float]:
    """Own time of ``key`` (``own[key]`` if given, else the profile's) split over categories
    (a builtin's by its callers, in proportion to the time each caller's calls took)."""
    f, _, n = key
    tt = stats[key][2] if own is None else own[key]
    for cat, test in _RULES:
        if test(f, n):
            return {cat: tt}
    if f != "~":
        return {"other (Python)": tt}
    callers = stats[key][4]
    if depth > 3 or not callers:
        return {BUILTIN_OTHER: tt}
    out: Dict[str, float] = {}
    raw = sum(c[2] for c in callers.values()) or 1.0
    for caller, (_, _, ctt, _) in callers.items():
        share = tt * ctt / raw
        if caller not in stats:
            out[BUILTIN_OTHER] = out.get(BUILTIN_OTHER, 0.0) + share
            continue
        for cat in _category(caller, stats, depth + 1):
            out[cat] = out.get(cat, 0.0) + share  # the caller's first category takes it
            break
    return out


def _short(key: Tuple[str, int, str]) -> str:
    f, line, n = key
    if f == "~":
        return n
    parts = f.split("/")
    tail = "/".join(parts[-2:]) if "site-packages" in f or len(parts) > 2 else f
    return f"{tail}:{line}({n})"


#: the callbacks whose per-call cost the report shows: (file suffix, function)
CALLBACKS = [
    ("controller_node.py", "_on_state"),
    ("controller_node.py", "_tick"),
    ("controller_node.py", "_control"),
    ("controller_node.py", "_on_bounds"),
    ("controller_node.py", "_poll_graph"),
    ("controller_node.py", "_publish_diagnostics"),
    ("ros/inputs.py", "on_message"),
    ("drive_ros.py", "_tick"),
    ("drive_ros.py", "_on_command"),
    ("lockstep.py", "tick"),
    ("realtime.py", "tick"),
    ("plants/two_link.py", "advance_steps"),
    ("manager_node.py", "_on_state"),
    ("manager_node.py", "_select"),
    ("manager_node.py", "_monitor"),
    ("waypoints.py", "funnel"),
    ("waypoints.py", "update"),
    ("recorder_node.py", "on_message"),
    ("controller.py", "step"),
]


def _cumulative_ratios(stats: Dict[Any, Any], own: Dict[Any, float]) -> Dict[Any, float]:
    """Per function: corrected / raw cumulative time (its own time and, by the time each call
    took, its callees', recursively; a recursion cycle counts as uncorrected)."""
    callees: Dict[Any, List[Tuple[Any, float]]] = {}
    for callee, v in stats.items():
        for caller, c in v[4].items():
            if caller != callee:
                callees.setdefault(caller, []).append((callee, c[3]))
    memo: Dict[Any, float] = {}
    busy: set = set()

    def ratio(key: Any) -> float:
        if key in memo:
            return memo[key]
        if key in busy:
            return 1.0
        busy.add(key)
        raw, corr = stats[key][2], own[key]
        for callee, t in callees.get(key, ()):
            raw += t
            corr += t * ratio(callee)
        busy.discard(key)
        memo[key] = corr / raw if raw > 0 else 1.0
        return memo[key]

    for key in stats:
        ratio(key)
    return memo


def analyse(prefix: str) -> Dict[str, Any]:
    import pstats

    st = pstats.Stats(prefix + ".prof")
    stats = st.stats  # type: ignore[attr-defined]
    meta = json.load(open(prefix + ".json"))
    wall = meta["end"]["t"] - meta["start"]["t"]
    main = str(meta["pid"])
    main_cpu = meta["end"]["threads"][main][1] - meta["start"]["threads"].get(main, [None, 0.0])[1]
    proc_cpu = meta["end"]["cpu_s"] - meta["start"]["cpu_s"]
    raw_total = sum(v[2] for k, v in stats.items() if "_lsprof" not in k[2])
    cal = calibrate(meta["timer"])
    own = corrected_own_times(stats, cal)
    total = sum(t for k, t in own.items() if "_lsprof" not in k[2])
    cats: Dict[str, float] = {}
    raw_cats: Dict[str, float] = {}
    for key in stats:
        for cat, t in _category(key, stats, own=own).items():
            cats[cat] = cats.get(cat, 0.0) + t
        for cat, t in _category(key, stats).items():
            raw_cats[cat] = raw_cats.get(cat, 0.0) + t
    cats.pop("profiler", None)
    raw_cats.pop("profiler", None)
    top = sorted(((t, k) for k, t in own.items() if "_lsprof" not in k[2]), reverse=True)[:25]
    callbacks = []
    ratios = _cumulative_ratios(stats, own)
    for suffix, name in CALLBACKS:
        for k, v in stats.items():
            if k[0].endswith(suffix) and k[2] == name and v[1] > 0:
                cum = v[3] * ratios[k]
                callbacks.append(
                    {
                        "function": _short(k),
                        "calls": v[1],
                        "calls_per_s": v[1] / wall,
                        "cum_us_per_call": 1e6 * cum / v[1],
                        "own_us_per_call": 1e6 * own[k] / v[1],
                        "raw_cum_us_per_call": 1e6 * v[3] / v[1],
                        "cum_pct_of_core": 100.0 * cum / wall,
                    }
                )
    return {
        "window_s": wall,
        "timer": meta["timer"],
        "calibration_us": {k: 1e6 * v for k, v in cal.items()},
        "calls": sum(v[1] for v in stats.values()),
        "profiled_raw_s": raw_total,
        "profiled_s": total,
        "main_thread_cpu_pct": 100.0 * main_cpu / wall,
        "process_cpu_pct": 100.0 * proc_cpu / wall,
        "corrected_main_thread_pct": 100.0 * total / wall,
        "categories_pct_of_profile": {c: 100.0 * t / total for c, t in sorted(cats.items(), key=lambda kv: -kv[1])},
        "categories_pct_of_core": {c: 100.0 * t / wall for c, t in sorted(cats.items(), key=lambda kv: -kv[1])},
        "categories_raw_pct_of_profile": {
            c: 100.0 * t / raw_total for c, t in sorted(raw_cats.items(), key=lambda kv: -kv[1])
        },
        "top": [
            {
                "function": _short(k),
                "own_pct": 100.0 * tt / total,
                "own_pct_of_core": 100.0 * tt / wall,
                "raw_own_pct": 100.0 * stats[k][2] / raw_total,
                "calls": stats[k][1],
                "own_us_per_call": 1e6 * tt / max(1, stats[k][1]),
            }
            for tt, k in top
        ],
        "callbacks": callbacks,
        "threads_pct": {
            f"{v[0]} ({tid})": 100.0 * (v[1] - meta["start"]["threads"].get(tid, [None, 0.0])[1]) / wall
            for tid, v in meta["end"]["threads"].items()
        },
    }


def command(args: argparse.Namespace) -> int:
    """``report``: see the module docstring."""
    from benchmarks.scenario_launch import NODES

    out: Dict[str, Any] = {}
    for node in NODES:
        prefix = os.path.join(args.out, node)
        if not os.path.exists(prefix + ".prof"):
            continue
        a = analyse(prefix)
        try:
            row = json.load(open(os.path.join(args.out, f"{node}_run.json")))
        except (OSError, ValueError):
            row = {}
        a["run_cpu_pct"] = row.get("cpu_pct")
        a["run_load_avg_1min"] = row.get("load_avg_1min")
        a["run_paused_pct"] = [r.get("paused_pct") for r in row.get("robots", [])]
        out[node] = a
        print(
            f"\n### {node}: window {a['window_s']:.2f} s, process {a['process_cpu_pct']:.1f} % of a core "
            f"(main thread {a['main_thread_cpu_pct']:.1f} %) under the profiler, profiled "
            f"{100 * a['profiled_raw_s'] / a['window_s']:.1f} % raw, {a['corrected_main_thread_pct']:.1f} % "
            f"corrected ({a['calls']} calls, cost per call {a['calibration_us']}); load "
            f"{a['run_load_avg_1min']}, run CPU {row.get('cpu_pct')}\n"
        )
        print("| category | share (corrected) | % of a core (corrected) | share (raw) |\n|---|---|---|---|")
        for c, p in a["categories_pct_of_profile"].items():
            print(
                f"| {c} | {p:.1f} % | {a['categories_pct_of_core'][c]:.1f} % | "
                f"{a['categories_raw_pct_of_profile'].get(c, 0.0):.1f} % |"
            )
        print(
            "\n| function (own time) | share (corrected) | share (raw) | calls | us per call (corrected) |\n"
            "|---|---|---|---|---|"
        )
        for t in a["top"][:15]:
            print(
                f"| `{t['function']}` | {t['own_pct']:.1f} % | {t['raw_own_pct']:.1f} % | {t['calls']} | "
                f"{t['own_us_per_call']:.2f} |"
            )
        print(
            "\n| callback | calls/s | cum us/call (corrected) | own us/call | cum % of a core | cum us/call raw |\n"
            "|---|---|---|---|---|---|"
        )
        for c in a["callbacks"]:
            print(
                f"| `{c['function']}` | {c['calls_per_s']:.0f} | {c['cum_us_per_call']:.1f} | "
                f"{c['own_us_per_call']:.1f} | {c['cum_pct_of_core']:.1f} | {c['raw_cum_us_per_call']:.1f} |"
            )
        print(
            "\nthreads: "
            + ", ".join(
                f"{k} {v:.1f} %" for k, v in sorted(a["threads_pct"].items(), key=lambda kv: -kv[1]) if v > 0.05
            )
        )
    with open(os.path.join(args.out, "report.json"), "w") as f:
        json.dump(out, f, indent=1)
    return 0
