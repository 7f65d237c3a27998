"""Section 11b, ``realtime_load``: the free-running runs of section 11 with a core kept busy.

``launch/paper_scenario.sh --sync realtime --actuation-delay-ms 2 --jitter-ms 1`` exactly as the
README gives it, while another process keeps one core busy (a bounded busy loop at normal
priority, started before the runs and ended after them), with the launch scripts' default
real-time scheduling (``--rt auto``) and without it (``--rt off``), ``RUNS`` runs each,
interleaved.  Per run, from its summary and its bag (section 11's :func:`one_run`): joint states
over the funnel (every recorded state replayed, eq. 61), the worst ratio, C, command expiries and
time braked.  ``C`` is compared with the idle lockstep C of the offline scenario.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Dict, List

from benchmarks.common import RunOptions, Section, fmt, load_avg, load_rosutil
from benchmarks.section_realtime import _med, one_run

NUMBER = "11b"
KEY = "realtime_load"
TITLE = "Free-running runs through the fieldbus with a core kept busy: --rt auto against --rt off"

RUNS = 10
BUS = ("--actuation-delay-ms", "2", "--jitter-ms", "1")
CONFIGS = (("--rt auto (default)", BUS + ("--rt", "auto")), ("--rt off", BUS + ("--rt", "off")))
#: one core kept busy for at most this long (s); the loop ends itself
BUSY_S = 3600.0


def busy_core() -> subprocess.Popen:
    """A bounded busy loop at normal priority in its own process."""
    code = f"import time\nt = time.monotonic() + {BUSY_S}\nwhile time.monotonic() < t: pass\n"
    return subprocess.Popen([sys.executable, "-c", code])


def run(opts: RunOptions) -> Section:
    """Section 11b: ``RUNS`` runs of each configuration, interleaved (``--quick``: one each)."""
    from sim_node.loops.paper import ScenarioConfig, run_scenario

    ru = load_rosutil()
    runs = 1 if opts.quick else RUNS
    t_c_idle = run_scenario(ScenarioConfig())[0]["t_waypoints"]["C"]
    load0 = load_avg()
    out: Dict[str, List[Dict[str, Any]]] = {name: [] for name, _ in CONFIGS}
    lease = ru.DomainLease()
    busy = busy_core()
    try:
        tmp = tempfile.mkdtemp(prefix="csmc_rt_load_")
        env = ru.ros_env(lease.domain_id, Path(tmp))
        env.pop("ROS_LOG_DIR", None)
        env["CSMC_PYTHON"] = sys.executable
        for k in range(runs):
            for i, (name, options) in enumerate(CONFIGS):
                out[name].append(one_run(options, lease.domain_id, os.path.join(tmp, f"c{i}_{k}"), env))
    finally:
        busy.kill()
        busy.wait()
        lease.release()
    s = Section(NUMBER, KEY, TITLE)
    s.data = {"configs": out, "t_c_idle_s": t_c_idle, "load_avg_1min_before": load0, "load_avg_1min_after": load_avg()}
    lines = [
        f"`launch/paper_scenario.sh --sync realtime --actuation-delay-ms 2 --jitter-ms 1`, {runs} run(s) per "
        "configuration, interleaved, bag on, one core kept busy by a normal-priority loop. C of the idle "
        f"offline scenario (lockstep): {t_c_idle:.3f} s.",
        "",
        "| configuration | states over the bound, per run | runs without | max ratio | C s (median / max) "
        "| C / idle C (max) | expiries (median) | braked s (median) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, rows in out.items():
        over = ", ".join("?" if r["states_over"] is None else str(r["states_over"]) for r in rows)
        clean = sum(1 for r in rows if r["states_over"] == 0 and r["exit"] == 0)
        worst = max((max(r["max_ratio"]) for r in rows if r["max_ratio"]), default=None)
        t_c = [r["t_c_s"] for r in rows if r["t_c_s"] is not None]
        lines.append(
            f"| {name} | {over} | {clean}/{len(rows)} | {fmt(worst)} | {fmt(_med(t_c))} / "
            f"{fmt(max(t_c) if t_c else None)} | {fmt(max(t_c) / t_c_idle if t_c else None, '.2f')} | "
            f"{fmt(_med([r['command_expiries'] for r in rows]), '.0f')} | "
            f"{fmt(_med([r['braked_on_expiry_s'] for r in rows]), '.2f')} |"
        )
    s.lines = lines
    return s
