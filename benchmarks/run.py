"""Performance and behaviour benchmarks of the constrained SMC.

Prints a Markdown report; ``--json FILE`` writes the same figures, ``--markdown FILE`` the same
text, ``--quick`` a short version for smoke tests.  This file only parses the command line and
runs the sections in order; each section is a module ``benchmarks/section_*.py`` exposing
``run(opts: RunOptions) -> Section`` and its ``NUMBER``, ``KEY`` (in the JSON) and ``TITLE``
(shared helpers in ``benchmarks/common.py``).  Sections:

0. ``host_floor`` (``section_host_floor``): the timing floor of a plain 1 ms sleep loop on this host.
1. ``control_law`` (``section_control_law``): cost of Algorithm 1 (``control_law``) and of the
   controller step, two-link and 7-joint (Panda, RNEA).
2. ``offline`` (``section_offline``): wall time and real-time factor of the 1 kHz / 0.1 ms offline
   scenario.
5. ``time_to_finish`` (``section_time_to_finish``): time to reach C against ``T_min`` of the funnel
   of eq. (61).
6. ``baselines`` (``section_baselines``): tracking law alone, computed-torque PD with a
   ros2_control-style limiter, and this controller, on the same plant, scenario and payload.
7. ``robustness`` (``section_robustness``): payload x friction grid, with the true uncertainty
   against the assumed one.
8. ``arm`` (``section_arm``): the presets offline (real-time factor) and the controller node's
   1 kHz loop on the 7 Panda joints against ``mujoco_sim``.
9. ``scenario_cpu`` (``section_scenario_cpu``): CPU of each node (controller, simulator, manager,
   recorder) of ``launch/paper_scenario.sh`` during the motion, from ``/proc``, one robot and two
   namespaced robots, with and without recording, and the simulated world's paused time.
11. ``realtime`` (``section_realtime``): free-running ROS runs (``--sync realtime``), plain and with
    2 ms + 0..1 ms of fieldbus delay, with and without compensation: states over the bound per run.
11b. ``realtime_load`` (``section_realtime_load``): the fieldbus runs with a core kept busy, with the
    launch scripts' real-time scheduling (``--rt auto``) and without it (``--rt off``).
10. ``delay`` (``section_delay``): the paper's scenario offline with an actuation delay and jitter,
   with and without the controller's prediction over it (max ratio, T / T_min), and the
   predictor's cost.

3. ``node_loop`` (``section_node_loop``): the controller node's 1 kHz loop (achieved rate, periods,
   missed periods, CPU of the controller and of the whole sim + manager + controller system),
   SingleThreadedExecutor vs rclpy.experimental.EventsExecutor, while it controls the simulator.
3b. ``recorder_impact`` (``section_recorder_impact``): section 3's loop on the EventsExecutor (timer
   trigger) without and with the rosbag2 recorder node running: period p99 and CPU with /
   without, the recorder's own CPU, the window's joint states found in the bag against those the
   simulator published.
4. ``latency`` (``section_latency``): joint state published -> command built from it received back,
   decomposed into transport, wait for the controller's tick, compute; timer design vs a
   state-triggered variant.
12. ``bound_sources`` (``section_bound_sources``): the cost of the position limits' bound per
   control step and of one separation-monitor update.

Sections 3, 3b, 4 and 8 start ROS processes (``benchmarks/node_timing.py`` helpers, the simulator and the
manager), section 9 the launch script ``launch/paper_scenario.sh``, each run in its own ``ROS_DOMAIN_ID``
(``test/support/rosutil.DomainLease``); this process never imports
rclpy, so the robustness grid's process pool forks a ROS-free process.  The sections, in order, are
listed in :data:`SECTIONS`.

Usage: ``.venv/bin/python benchmarks/run.py [--quick] [--json FILE] [--markdown FILE] [--jobs 2]
[--sections 3,3b]`` (or ``python -m benchmarks.run ...`` from the repository root).
The machine is assumed shared and noisy: timings are medians of repeats within one run, and the
load average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from benchmarks import (  # noqa: E402
    section_arm,
    section_baselines,
    section_bound_sources,
    section_compare,
    section_control_law,
    section_delay,
    section_host_floor,
    section_latency,
    section_node_loop,
    section_offline,
    section_realtime,
    section_realtime_load,
    section_recorder_impact,
    section_robustness,
    section_scenario_cpu,
    section_time_to_finish,
)
from benchmarks.common import RunOptions, Section, check_finite, load_avg, render  # noqa: E402
from constrained_smc_ros.core.smc import DEFAULT_EPS  # noqa: E402

#: The report, in order: (number, run(opts) -> Section).
SECTIONS: List[Tuple[Union[int, str], Callable[[RunOptions], Section]]] = [
    (m.NUMBER, m.run) for m in (
        section_host_floor,
        section_control_law,
        section_offline,
        section_node_loop,
        section_recorder_impact,
        section_latency,
        section_time_to_finish,
        section_baselines,
        section_compare,
        section_robustness,
        section_arm,
        section_scenario_cpu,
        section_delay,
        section_realtime,
        section_realtime_load,
        section_bound_sources,
    )
]


def main(argv: Optional[List[str]] = None) -> int:
    """Run the sections, print the report, write ``--json`` / ``--markdown`` if asked."""
    ap = argparse.ArgumentParser(description="Benchmarks of the constrained SMC (Markdown report).")
    ap.add_argument("--quick", action="store_true", help="short version for a smoke test")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    ap.add_argument("--markdown", metavar="FILE", help="write the Markdown report to FILE as well")
    ap.add_argument("--jobs", type=int, default=2, help="processes for the robustness grid (at most 2)")
    ap.add_argument("--sections", default="", help="comma-separated section numbers, e.g. 3,3b (default all)")
    args = ap.parse_args(argv)
    wanted = {x.strip() for x in args.sections.split(",") if x.strip()}
    t0 = time.perf_counter()
    meta: Dict[str, Any] = {
        "command": "benchmarks/run.py" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version(),
        "machine": platform.machine(), "cpus": os.cpu_count(), "load_avg_start": load_avg(), "quick": args.quick,
        "default_eps": dict(DEFAULT_EPS),
    }
    opts = RunOptions(quick=args.quick, jobs=args.jobs)
    sections = []
    for number, run in SECTIONS:
        if wanted and str(number) not in wanted:
            continue
        sections.append(run(opts))
    meta["wall_s"] = time.perf_counter() - t0
    text = render(sections, meta)
    print(text)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text + "\n")
    if args.json:
        doc = {"meta": meta, "sections": {s.key: dict(s.data, number=s.number, title=s.title) for s in sections}}
        check_finite(doc)
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=1, sort_keys=True, allow_nan=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
