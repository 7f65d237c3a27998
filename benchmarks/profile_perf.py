"""``profile_scenario.py perf``: ``perf record`` of every node over the motion window.

One unprofiled default run with ``perf record -F 997 -p ...`` sampling every node process over the
motion window (if ``perf`` works here), then ``perf script`` samples grouped per node by shared
object and symbol (``DIR/perf_report.json``, Markdown on stdout): where the native time of each
process goes (libpython, i.e. all Python code; rclpy's C++ executor; the message type support;
Fast DDS; libc; the kernel).  ``--reuse``: analyse ``DIR/perf.data`` again.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
from typing import Any, Dict, List, Tuple


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-bag", action="store_true")
    p.add_argument("--reuse", action="store_true", help="analyse DIR/perf.data again, no new run")


#: shared object -> what runs there (first match)
_DSO_GROUPS: List[Tuple[str, str]] = [
    ("libpython", "Python interpreter (every Python function: callbacks, message classes, rclpy's Python)"),
    ("_rclpy_pybind11", "rclpy C++ (EventsExecutor, pybind11 glue, take / publish wrappers)"),
    ("rosidl", "message type support (C <-> Python conversion, CDR)"),
    ("__rosidl", "message type support (C <-> Python conversion, CDR)"),
    ("_s.cpython", "message type support (C <-> Python conversion, CDR)"),
    ("libfastrtps", "Fast DDS"), ("libfastcdr", "Fast DDS"), ("libfastdds", "Fast DDS"),
    ("librmw", "rcl / rmw"), ("librcl", "rcl / rmw"), ("librcutils", "rcl / rmw"), ("librcpputils", "rcl / rmw"),
    ("libc.so", "libc (malloc / free, memcpy, locks, semaphores)"), ("libstdc++", "C++ runtime (libstdc++)"),
    ("kernel", "kernel (system calls: futex, shared memory, scheduling)"), ("libm.so", "libm (sin, cos)"),
    ("vdso", "vdso (clock reads)"), ("cpython-311", "Python C modules (math, array, _struct, ...)"),
]


def _perf_samples(data: str) -> List[Tuple[int, int, str, str]]:
    """(pid, tid, dso, symbol) of every sample in a ``perf.data``."""
    res = subprocess.run(["perf", "script", "-i", data, "-F", "pid,tid,ip,sym,dso"], capture_output=True, text=True)
    out = []
    pat = re.compile(r"^\s*(\d+)/(\d+)\s+[0-9a-f]+\s+(.*?)\s+\((.*)\)\s*$")
    for line in res.stdout.splitlines():
        m = pat.match(line)
        if m:
            out.append((int(m.group(1)), int(m.group(2)), os.path.basename(m.group(4)), m.group(3)))
    return out


def perf_breakdown(data: str, pids: Dict[str, int], window_s: float) -> Dict[str, Any]:
    """Per node: samples by shared-object group and the top symbols, % of the node's samples and
    (scaled by the samples' count, 997 Hz) % of a core; main thread and others apart."""
    samples = _perf_samples(data)
    out: Dict[str, Any] = {}
    for node, pid in pids.items():
        mine = [x for x in samples if x[0] == pid]
        n = len(mine) or 1
        groups: Dict[str, int] = {}
        groups_main: Dict[str, int] = {}
        syms: Dict[str, int] = {}
        for _, tid, dso, sym in mine:
            g = next((name for key, name in _DSO_GROUPS if key in dso), dso)
            groups[g] = groups.get(g, 0) + 1
            if tid == pid:
                groups_main[g] = groups_main.get(g, 0) + 1
            k = f"{sym} [{dso}]"
            syms[k] = syms.get(k, 0) + 1
        out[node] = {
            "samples": len(mine), "cpu_pct_from_samples": 100.0 * len(mine) / 997.0 / window_s,
            "main_thread_share_pct": 100.0 * sum(1 for x in mine if x[1] == pid) / n,
            "groups_pct": {g: 100.0 * c / n for g, c in sorted(groups.items(), key=lambda kv: -kv[1])},
            "groups_main_thread_pct": {g: 100.0 * c / n for g, c in sorted(groups_main.items(), key=lambda kv: -kv[1])},
            "top_symbols_pct": {k: 100.0 * c / n for k, c in sorted(syms.items(), key=lambda kv: -kv[1])[:25]},
        }
    return out


def command(args: argparse.Namespace) -> int:
    """``perf``: see the module docstring."""
    from benchmarks.scenario_launch import run_launches

    os.makedirs(args.out, exist_ok=True)
    data = os.path.join(args.out, "perf.data")
    state: Dict[str, Any] = {}

    def on_window(launch, kind: str) -> None:
        if kind == "start":
            pids = launch.find_nodes()
            state["proc"] = subprocess.Popen(["perf", "record", "-F", "997", "-o", data, "-p",
                                              ",".join(str(p) for p in pids.values())],
                                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        elif "proc" in state:
            state["proc"].send_signal(signal.SIGINT)
            state["proc"].wait(timeout=30)

    if not args.reuse:
        row = run_launches(("",), not args.no_bag, False, on_window=on_window)
        with open(os.path.join(args.out, "perf_run.json"), "w") as f:
            json.dump(row, f, indent=1, default=str)
        if "proc" not in state:
            print("no motion window: " + row.get("error", "")[:500])
            return 1
    row = json.load(open(os.path.join(args.out, "perf_run.json")))
    robot = row["robots"][0]
    res = perf_breakdown(data, robot["pids"], robot["window_s"])
    res["_run"] = {"cpu_pct": row.get("cpu_pct"), "load_avg_1min": row.get("load_avg_1min"),
                   "window_s": robot["window_s"], "paused_pct": robot.get("paused_pct")}
    with open(os.path.join(args.out, "perf_report.json"), "w") as f:
        json.dump(res, f, indent=1)
    print(f"run: load {row.get('load_avg_1min')}, CPU (% of a core) " +
          ", ".join(f"{k} {v:.1f}" for k, v in (row.get("cpu_pct") or {}).items()))
    for node, r in res.items():
        if node.startswith("_"):
            continue
        print(f"\n### {node}: {r['samples']} samples ({r['cpu_pct_from_samples']:.1f} % of a core), main thread "
              f"{r['main_thread_share_pct']:.0f} % of them\n")
        print("| shared object | share (all threads) | main thread |\n|---|---|---|")
        for g, v in r["groups_pct"].items():
            if v >= 0.3:
                print(f"| {g} | {v:.1f} % | {r['groups_main_thread_pct'].get(g, 0.0):.1f} % |")
        print("\n| symbol | share |\n|---|---|")
        for k, v in list(r["top_symbols_pct"].items())[:15]:
            print(f"| `{k}` | {v:.1f} % |")
    return 0
