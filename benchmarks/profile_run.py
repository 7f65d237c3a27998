"""``profile_scenario.py run``: the default scenario with one node at a time under cProfile.

For each node in turn, the default scenario (one robot, recording unless ``--no-bag``) with that
one node under cProfile, the others as usual: ``$CSMC_PYTHON`` is a small shell wrapper
(:func:`wrapper_script`) that starts only that node's module through :func:`wrap`.  The profiler
is switched on at the manager's ``motion started`` line (SIGUSR1 to the node) and off at
``reached C`` (SIGUSR2, which also writes ``DIR/<node>.prof`` and ``DIR/<node>.json``: the
window's wall time and the CPU of each thread).  The window's CPU of every node
(:func:`benchmarks.scenario_launch.run_launches`) goes to ``DIR/<node>_run.json``.  Timer
``thread`` (default): ``time.thread_time``, CPU time of the node's main thread (the executor and
every Python callback run there), so time the thread waits or is not scheduled is not counted.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from typing import Any, Dict, List

from benchmarks.common import PROFILE_SCRIPT


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-bag", action="store_true")
    p.add_argument("--nodes", default="controller,sim,manager,recorder")
    p.add_argument("--timer", choices=("thread", "wall"), default="thread")


# ----------------------------------------------------------------------------- inside the node


def _thread_cpu() -> Dict[str, Any]:
    from benchmarks.proc_cpu import proc_cpu_s, thread_cpu_s  # imported by wrap() already

    pid = os.getpid()
    return {"t": time.monotonic(), "cpu_s": proc_cpu_s(pid),
            "threads": {str(k): list(v) for k, v in thread_cpu_s(pid).items()}}


def wrap(prefix: str, module: str, args: List[str], timer: str) -> int:
    """Run ``module`` as ``__main__`` (argv ``[module] + args``); SIGUSR1 starts cProfile,
    SIGUSR2 stops it and writes ``prefix.prof`` and ``prefix.json``."""
    import cProfile
    import runpy

    import benchmarks.proc_cpu  # noqa: F401  (before the window: the /proc readers)

    clock = time.thread_time if timer == "thread" else time.perf_counter
    state: Dict[str, Any] = {"prof": None, "start": None}

    def on_start(_sig, _frame) -> None:
        if state["prof"] is None:
            state["start"] = _thread_cpu()
            state["prof"] = cProfile.Profile(clock)
            state["prof"].enable()

    def on_stop(_sig, _frame) -> None:
        prof = state["prof"]
        if prof is None or state.get("stopped"):
            return
        prof.disable()
        state["stopped"] = True
        end = _thread_cpu()
        prof.dump_stats(prefix + ".prof")
        with open(prefix + ".json", "w") as f:
            json.dump({"module": module, "timer": timer, "pid": os.getpid(), "start": state["start"], "end": end},
                      f, indent=1)

    signal.signal(signal.SIGUSR1, on_start)
    signal.signal(signal.SIGUSR2, on_stop)
    sys.argv = [module] + list(args)
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=False)
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 1
    return 0


# ----------------------------------------------------------------------------- the runs


def wrapper_script(out: str, node: str, module: str, timer: str) -> str:
    """A ``$CSMC_PYTHON`` that starts ``module`` through ``wrap`` and runs anything else as is."""
    path = os.path.join(out, f"python_{node}.sh")
    py, me = sys.executable, PROFILE_SCRIPT
    prefix = os.path.join(out, node)
    with open(path, "w") as f:
        f.write("#!/bin/sh\n"
                f'if [ "$1" = "-m" ] && [ "$2" = "{module}" ]; then\n'
                "  shift 2\n"
                f'  exec "{py}" "{me}" wrap --timer {timer} "{prefix}" "{module}" "$@"\n'
                "fi\n"
                f'exec "{py}" "$@"\n')
    os.chmod(path, 0o755)
    return path


def command(args: argparse.Namespace) -> int:
    """``run``: see the module docstring."""
    from benchmarks.scenario_launch import NODES, run_launches

    os.makedirs(args.out, exist_ok=True)
    for node in args.nodes.split(","):
        module = NODES[node]
        for ext in (".prof", ".json"):
            if os.path.exists(os.path.join(args.out, node + ext)):
                os.unlink(os.path.join(args.out, node + ext))
        wrapper = wrapper_script(args.out, node, module, args.timer)

        def on_window(launch, kind: str, node: str = node) -> None:
            pid = launch.find_nodes().get(node)
            if pid is not None:
                os.kill(pid, signal.SIGUSR1 if kind == "start" else signal.SIGUSR2)

        print(f"profiling {node} ({module}) ...", flush=True)
        row = run_launches(("",), not args.no_bag, False, python=wrapper, on_window=on_window)
        with open(os.path.join(args.out, f"{node}_run.json"), "w") as f:
            json.dump(row, f, indent=1, default=str)
        cpu = row.get("cpu_pct") or {}
        print(f"  load {row.get('load_avg_1min')}, CPU (% of a core) " +
              ", ".join(f"{k} {v:.1f}" for k, v in cpu.items()) + (f"; error {row['error'][:300]}" if "error" in row
                                                                    else ""), flush=True)
    return 0
