"""Profiles of the nodes of ``launch/paper_scenario.sh`` during the motion (docs/studies/cpu_profile.md).

Not part of the report (``run.py`` does not import it).  The command line of five tools, one
module each (every command takes ``--out DIR``, default ``/tmp/csmc_profiles``):

``run [--nodes controller,sim,manager,recorder] [--out DIR] [--no-bag] [--timer thread|wall]``
    Each node in turn under cProfile over the motion window (:mod:`benchmarks.profile_run`).
``report [--out DIR]``
    The per-node breakdown of those profiles (:mod:`benchmarks.profile_report`).
``perf [--out DIR] [--no-bag] [--reuse]``
    ``perf record`` of every node over the window, by shared object (:mod:`benchmarks.profile_perf`).
``floor [--out DIR] [--runs N] [--duration S] [--states-only]``
    The scenario's message flow with nothing computed (:mod:`benchmarks.profile_floor`).
``micro [--out DIR] [--no-ros] [--duration S]``
    Per-message costs in isolation, and executor experiments (:mod:`benchmarks.profile_micro`).

Inside child processes: ``wrap [--timer thread|wall] OUTPREFIX MODULE ARGS...`` runs in the node
process (started by the wrapper of ``run``): the node's module as ``__main__`` with SIGUSR1 /
SIGUSR2 handlers that start / stop the profiler; ``micro-child`` and ``floor-child`` are the
processes of ``micro`` and ``floor``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import List, Optional

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

#: command -> the module that implements it (``add_arguments(parser)``, ``command(args) -> int``)
COMMANDS = {
    "run": "benchmarks.profile_run",
    "report": "benchmarks.profile_report",
    "perf": "benchmarks.profile_perf",
    "micro": "benchmarks.profile_micro",
    "floor": "benchmarks.profile_floor",
}


def main(argv: Optional[List[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "micro-child":
        from benchmarks.profile_micro import micro_child

        return micro_child(argv[1:])
    if argv and argv[0] == "floor-child":
        from benchmarks.profile_floor import floor_child

        return floor_child(argv[1:])
    if argv and argv[0] == "wrap":  # inside a node process: no argparse on the node's own arguments
        from benchmarks.profile_run import wrap

        timer = "thread"
        rest = argv[1:]
        if rest[:1] == ["--timer"]:
            timer, rest = rest[1], rest[2:]
        return wrap(rest[0], rest[1], rest[2:], timer)
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    modules = {name: importlib.import_module(module) for name, module in COMMANDS.items()}
    for name, module in modules.items():
        p = sub.add_parser(name)
        p.add_argument("--out", default="/tmp/csmc_profiles")
        module.add_arguments(p)
    args = ap.parse_args(argv)
    return modules[args.cmd].command(args)


if __name__ == "__main__":
    sys.exit(main())
