"""Section 4, ``latency``: joint state published -> command computed from it received back.

A probe (``node_timing.py probe``) publishes wall-clock-stamped joint states to the instrumented
controller and matches each command it gets back by its exact torque pair.  Total latency and its
parts (state transport, wait for the tick, compute, command transport), median / p99 / max (ms), per
command and per state (wait to the next tick, reaction time), for the timer design and a
state-triggered variant on each executor; controller CPU (% of one core).  Target median <= 0.5 ms.
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Tuple

from benchmarks.common import NOMINAL_PERIOD_MS, RunOptions, Section, fmt, load_rosutil, run_helpers, stats_ms

NUMBER = 4
KEY = "latency"
TITLE = "State-to-command latency at 1 kHz"


def _latency_figures(c: Dict[str, Any], p: Dict[str, Any]) -> Dict[str, Any]:
    """Match every command the probe received with the controller tick that published it (exact
    torque pair) and that tick's state (its stamp = the probe's publication time)."""
    cb = {}
    for st, w in zip(c["cb_stamp_ns"], c["cb_wall_ns"]):
        cb.setdefault(st, w)
    ticks: Dict[Tuple[float, float], List[int]] = {}
    for i, tau in enumerate(c["pub_tau"]):
        if tau is not None:
            ticks.setdefault((tau[0], tau[1]), []).append(i)
    total, s_tr, wait, comp, c_tr = [], [], [], [], []
    used = set()
    matched_pairs: List[Tuple[int, int]] = []
    unmatched = 0
    for t_recv, tau in zip(p["recv_wall_ns"], p["recv_tau"]):
        lst = ticks.get((tau[0], tau[1]))
        if not lst:
            unmatched += 1
            continue
        i = lst.pop(0)
        stamp = c["tick_stamp_ns"][i]
        if stamp < 0 or stamp not in cb:
            unmatched += 1
            continue
        used.add(stamp)
        matched_pairs.append((stamp, t_recv))
        total.append(t_recv - stamp)
        s_tr.append(cb[stamp] - stamp)
        wait.append(max(0, c["tick_wall_ns"][i] - cb[stamp]))
        comp.append(c["pub_wall_ns"][i] - max(c["tick_wall_ns"][i], cb[stamp]))
        c_tr.append(t_recv - c["pub_wall_ns"][i])
    sent = [x for x in p["sent_stamp_ns"] if c["tick_wall_ns"] and c["tick_wall_ns"][0] <= x <= c["tick_wall_ns"][-1]]
    # Per state (not per command): a state overwritten by a newer one before the next tick is never
    # used, and those are the ones that would have waited longest, so the per-command wait is biased
    # low.  For every state the controller received: time to the next tick start (what sampling costs
    # that state), and time until the first command computed from it *or a newer state* arrives back.
    import bisect

    tw = c["tick_wall_ns"]
    next_tick = []
    for st, w in zip(c["cb_stamp_ns"], c["cb_wall_ns"]):
        k = bisect.bisect_left(tw, w)
        if k < len(tw):
            next_tick.append(tw[k] - w)
    got = sorted((st, t) for st, t in matched_pairs)
    stamps = [g[0] for g in got]
    suffix_min = [0] * len(got)
    m = None
    for i in range(len(got) - 1, -1, -1):
        m = got[i][1] if m is None or got[i][1] < m else m
        suffix_min[i] = m
    reaction = []
    if got:
        for st in c["cb_stamp_ns"]:
            k = bisect.bisect_left(stamps, st)
            if k < len(got):
                reaction.append(suffix_min[k] - st)
    return {"matched": len(total), "unmatched": unmatched, "states_sent_in_window": len(sent),
            "states_used": len(used), "total": stats_ms(total), "state_transport": stats_ms(s_tr),
            "wait_for_tick": stats_ms(wait), "compute": stats_ms(comp), "command_transport": stats_ms(c_tr),
            "per_state_wait_to_next_tick": stats_ms(next_tick), "per_state_reaction": stats_ms(reaction)}


def run(opts: RunOptions) -> Section:
    """Section 4: joint state published -> command built from it received back, timer vs state-triggered."""
    duration = 2.0 if opts.quick else 10.0
    warmup = 0.5
    # phase sweep: the probe's period is a little longer than the controller's 1 ms, so the instant of
    # publication moves through one whole controller period over the run (see the text)
    period = 1e-3 * (1.0 + 1e-3 / (duration + warmup))
    configs = ([("timer", "events"), ("state", "events")] if opts.quick else
               [("timer", "events"), ("state", "events"), ("timer", "single"), ("state", "single")])
    rows: Dict[str, Dict[str, Any]] = {}
    for trigger, kind in configs:
        key = f"{trigger}, {kind}"
        ready = os.path.join("/tmp", f"csmc_lat_ready_{os.getpid()}_{trigger}_{kind}")
        if os.path.exists(ready):
            os.remove(ready)
        spec = [("controller", ["controller", "--executor", kind, "--trigger", trigger, "--duration", str(duration),
                                "--warmup", str(warmup), "--params-file", str(load_rosutil().CONFIG),
                                "--ready-file", ready]),
                ("probe", ["probe", "--executor", "events", "--period", repr(period), "--duration", str(duration),
                           "--warmup", str(warmup), "--tail", "0.5", "--ready-file", ready])]
        res, outs, load = run_helpers(spec, [], duration + 60.0)
        if os.path.exists(ready):
            os.remove(ready)
        c, p = res.get("controller"), res.get("probe")
        row: Dict[str, Any] = {"trigger": trigger, "executor": kind, "load_avg_1min": load}
        if not c or "tick_pc_ns" not in c or not p or "recv_wall_ns" not in p:
            row["error"] = ((c or {}).get("error") or (p or {}).get("error") or "helper wrote no result") + \
                ": " + (outs.get("controller", "") + outs.get("probe", ""))[-500:]
        else:
            row.update(_latency_figures(c, p))
            row["cpu_controller_pct"] = 100.0 * c["cpu_s"] / c["window_s"]
        rows[key] = row
    s = Section(NUMBER, KEY, TITLE)
    timer = rows.get("timer, events", {})
    bound = None
    if "total" in timer and timer["total"]["n"]:
        rest = (timer["state_transport"]["median_ms"] + timer["compute"]["median_ms"] +
                timer["command_transport"]["median_ms"])
        bound = {"half_period_ms": 0.5 * NOMINAL_PERIOD_MS, "median_rest_ms": rest,
                 "expected_median_ms": 0.5 * NOMINAL_PERIOD_MS + rest}
    state = rows.get("state, events", {})
    target_ms = 0.5
    s.data = {"duration_s": duration, "probe_period_s": period, "rows": rows, "timer_bound": bound,
              "target_median_ms": target_ms,
              "target_met_timer": bool(timer.get("total", {}).get("median_ms") is not None
                                       and timer["total"]["median_ms"] <= target_ms),
              "target_met_state_triggered": bool(state.get("total", {}).get("median_ms") is not None
                                                 and state["total"]["median_ms"] <= target_ms)}
    L = [
        "A probe node (`benchmarks/node_timing.py probe`, EventsExecutor) publishes `joint_states` with distinct "
        "positions and the wall-clock time (`time.time_ns()`, taken right before `publish`) as header stamp, and a "
        "latched `joint_reference`; the controller runs in its own process as in section 3 and records, per tick, "
        "the start time, the stamp of the state it used, the time just before `publish` and the torque pair; per "
        "`joint_states` callback the entry time.  Each command the probe receives is matched to its tick by the "
        "exact float64 torque pair, hence to the state it was computed from.  **total** = probe receives the "
        "command - that state's publication; **state transport** = controller callback entry - publication "
        "(DDS + executor dispatch); **wait** = tick start - callback entry (the timer design samples the newest "
        "state on its own clock); **compute** = `publish` call - tick start (arbiter, Algorithm 1, computed torque, "
        "message); **command transport** = probe callback - `publish` call.  Same clock (CLOCK_REALTIME) in both "
        f"processes.  The probe's period is {period * 1e3:.6f} ms, a little longer than the controller's 1 ms, so "
        f"the publication instant sweeps one full controller period over the {duration + warmup:g} s run: with "
        "exactly 1 ms on both sides the phase, hence the wait, would be a constant set by the start-up instant.  "
        "**state** = state-triggered variant: the timer cancelled and the same `_tick` run inside the "
        "`joint_states` callback (subclass in the benchmark only).  The columns up to command transport are "
        "per command (the state it was computed from).  A state overwritten by a newer one before the next "
        "tick is never used (states used < sent), and those are the ones that would have waited longest, so "
        "the per-command wait is biased low; the two **per state** columns count every state the controller "
        "received: the time from its callback to the next tick start, and the **reaction** time from its "
        "publication to the arrival of the first command computed from it or from a newer state.",
        "",
        "| trigger, executor | commands matched | states used / sent | total median / p99 / max (ms) | "
        "state transport median / p99 | wait for tick median / p99 / max | compute median / p99 | "
        "command transport median / p99 | per state: wait to next tick median / mean / p99 | per state: reaction "
        "median / p99 | controller CPU | load avg (1 min) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, r in rows.items():
        if "error" in r:
            L.append(f"| {key} | error: {r['error'][:200]!r} | | | | | | | | | | {r['load_avg_1min']} |")
            continue
        t, a, w, k, b = r["total"], r["state_transport"], r["wait_for_tick"], r["compute"], r["command_transport"]
        nw, rx = r["per_state_wait_to_next_tick"], r["per_state_reaction"]
        L.append(
            f"| {key} | {r['matched']} | {r['states_used']} / {r['states_sent_in_window']} | "
            f"{fmt(t['median_ms'])} / {fmt(t['p99_ms'])} / {fmt(t['max_ms'], '.2f')} | "
            f"{fmt(a['median_ms'])} / {fmt(a['p99_ms'])} | {fmt(w['median_ms'])} / {fmt(w['p99_ms'])} / "
            f"{fmt(w['max_ms'], '.2f')} | {fmt(k['median_ms'])} / {fmt(k['p99_ms'])} | "
            f"{fmt(b['median_ms'])} / {fmt(b['p99_ms'])} | "
            f"{fmt(nw['median_ms'])} / {fmt(nw['mean_ms'])} / {fmt(nw['p99_ms'])} | "
            f"{fmt(rx['median_ms'])} / {fmt(rx['p99_ms'])} | {r['cpu_controller_pct']:.0f} % | {r['load_avg_1min']} |"
        )
    if bound:
        nw = timer["per_state_wait_to_next_tick"]
        L += [
            "",
            f"Timer design: a state waits for the controller's next tick, uniform over one period when the "
            f"phases are unrelated, so that wait alone has a median of T/2 = {bound['half_period_ms']:.3f} ms "
            f"(measured per state over the sweep: median {fmt(nw['median_ms'])} ms, mean {fmt(nw['mean_ms'])} ms: "
            f"the sweep does not dwell equally on every phase; per command {fmt(timer['wait_for_tick']['median_ms'])} "
            f"ms, biased low as said).  In the real system the simulator publishes from its own 1 kHz timer, so "
            f"the phase, hence this wait, is a constant anywhere in [0, T) fixed at start-up: T/2 on average over "
            f"start-ups, up to T = 1 ms.  With the measured medians of the other parts "
            f"({bound['median_rest_ms']:.3f} ms: state transport + compute + command transport) the timer "
            f"design's median is about {bound['expected_median_ms']:.3f} ms (measured: "
            f"{fmt(timer['total']['median_ms'])} ms per command, {fmt(timer['per_state_reaction']['median_ms'])} ms "
            f"per state).  The issue's target median <= {target_ms} ms is out of reach of a 1 kHz timer "
            f"controller whatever the transport: T/2 = 0.5 ms is spent before any transport or compute.  "
            f"Only a higher controller rate (T/2 smaller) or computing on arrival removes that term.",
        ]
    if "total" in state and state["total"]["n"]:
        L += [
            "",
            f"State-triggered (events): median {fmt(state['total']['median_ms'])} ms, p99 "
            f"{fmt(state['total']['p99_ms'])} ms: target "
            f"**{'met' if s.data['target_met_state_triggered'] else 'not met'}** "
            "in this run; what remains is the two DDS hops and the executor dispatch on both sides.",
        ]
    s.lines = L
    return s
