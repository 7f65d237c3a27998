"""Section 0, ``host_floor``: what the host itself gives a 1 kHz loop (no ROS, no work).

A plain ``time.sleep(0.001)`` loop: period median / p99 / max (ms), gaps over 5 ms (count and total
s), CPU steal time over the run (s, from ``/proc/stat``) and the 1-minute load average.  The floor
below the loop timing of sections 3 and 4.
"""

from __future__ import annotations

import os
import time
from typing import List

from benchmarks.common import RunOptions, Section, cpu_steal_ticks, fmt, load_avg, percentile

NUMBER = 0
KEY = "host_floor"
TITLE = "Timing floor of the host (a 1 ms sleep loop, no ROS)"


def run(opts: RunOptions) -> Section:
    """Section 0: what the host itself gives a 1 kHz loop (no ROS, no work): the timing floor."""
    duration = 1.0 if opts.quick else 10.0
    load0 = load_avg()
    steal0 = cpu_steal_ticks()
    ts: List[int] = []
    t_end = time.perf_counter() + duration
    while time.perf_counter() < t_end:
        time.sleep(0.001)
        ts.append(time.perf_counter_ns())
    steal1 = cpu_steal_ticks()
    periods = sorted((b - a) / 1e6 for a, b in zip(ts, ts[1:]))
    gaps = [p for p in periods if p > 5.0]
    s = Section(NUMBER, KEY, TITLE)
    s.data = {"duration_s": duration, "n": len(periods), "median_ms": percentile(periods, 0.5),
              "p99_ms": percentile(periods, 0.99), "max_ms": periods[-1], "gaps_over_5ms": len(gaps),
              "time_in_gaps_over_5ms_s": sum(gaps) / 1e3,
              "steal_s": None if steal0 is None or steal1 is None else (steal1 - steal0) / os.sysconf("SC_CLK_TCK"),
              "load_avg_1min_before": load0}
    d = s.data
    s.lines = [
        f"A plain Python loop of `time.sleep(0.001)` for {duration:g} s, nothing else: the best any 1 kHz "
        "node can do on this host.",
        "",
        "| period median (ms) | p99 (ms) | max (ms) | gaps > 5 ms | time in those gaps (s) | CPU steal (s) "
        "| load avg (1 min) |",
        "|---|---|---|---|---|---|---|",
        f"| {d['median_ms']:.3f} | {d['p99_ms']:.3f} | {d['max_ms']:.1f} | {d['gaps_over_5ms']} | "
        f"{d['time_in_gaps_over_5ms_s']:.3f} | {fmt(d['steal_s'])} | {load0} |",
        "",
        "Gaps of tens of milliseconds (the host does not schedule the virtual CPU) bound the loop p99 and "
        "maximum of sections 3 and 4 from below; the 1.2 ms p99 target of issue 6 needs a host without them "
        "(an idle real machine or an RT kernel).",
    ]
    return s
