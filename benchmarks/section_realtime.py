"""Section 11, ``realtime``: free-running ROS runs of the paper's scenario.

``launch/paper_scenario.sh --sync realtime`` (the simulated world runs on the wall clock and never
waits for the controller), plain and through an emulated fieldbus of 2 ms + 0..1 ms actuation
delay, each with and without the controller's delay compensation; ``RUNS`` runs per
configuration (``--quick``: one run of one configuration).  Per run, from its summary and its bag:
the joint states over the bound (``|qdot_j| >= l_j`` of the active waypoint, eq. 61, replayed on
every recorded joint state), max ``|qdot_j|/l_j``, the times of B and C, the simulator's
real-time factor, its command expiries and time braked on them (the fail-safe of a command
that carries its validity, docs/topics.md), and the state age by stamp the controller measured
(its 1 s medians and maxima in /diagnostics).  Target: no state over the bound in 10
of 10 runs with compensation.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from benchmarks.common import RunOptions, Section, fmt, load_avg, load_rosutil

NUMBER = 11
KEY = "realtime"
TITLE = "Free-running ROS runs: realtime sync, fieldbus delay, compensation"

RUNS = 10
#: (name, launch options)
CONFIGS: Tuple[Tuple[str, Tuple[str, ...]], ...] = (
    ("realtime, compensated", ()),
    ("realtime, uncompensated", ("--delay-compensation", "off")),
    ("2 ms + 0..1 ms, compensated", ("--actuation-delay-ms", "2", "--jitter-ms", "1")),
    ("2 ms + 0..1 ms, uncompensated", ("--actuation-delay-ms", "2", "--jitter-ms", "1", "--delay-compensation", "off")),
)
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH = os.path.join(REPO, "launch", "paper_scenario.sh")


def states_over_bound(bag: Path) -> Tuple[int, int, List[float]]:
    """(joint states over the funnel, joint states checked, max ratio per joint) of a recorded run:
    the manager's waypoint switching replayed on every joint state of the bag."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from constrained_smc_ros.core.funnel import funnel_bound
    from constrained_smc_ros.core.paper import PAPER_WAYPOINTS
    from constrained_smc_ros.core.sequencers import WaypointSequencer, make_waypoints
    from constrained_smc_ros.models.two_link_equations import TwoLinkParams

    model = TwoLinkParams()
    seq = WaypointSequencer(make_waypoints(PAPER_WAYPOINTS, model), model)
    ts = get_typestore(Stores.ROS2_JAZZY)
    over = checked = 0
    worst = [0.0, 0.0]
    with Reader(os.fspath(bag)) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        for c, _t, raw in reader.messages(connections=conns):
            if seq.done:
                break
            m = ts.deserialize_cdr(raw, c.msgtype)
            i = [list(m.name).index(j) for j in ("joint1", "joint2")]
            q = (m.position[i[0]], m.position[i[1]])
            v = (m.velocity[i[0]], m.velocity[i[1]])
            target = seq.target.q
            r = [float(abs(v[k]) / funnel_bound(target[k], q[k])) for k in range(2)]
            worst = [max(worst[k], r[k]) for k in range(2)]
            checked += 1
            over += 1 if max(r) >= 1.0 else 0
            seq.update(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, q)
    return over, checked, worst


def one_run(options: Sequence[str], domain: int, run_dir: str, env: Dict[str, str]) -> Dict[str, Any]:
    """One launch run; its figures (see the module docstring)."""
    from constrained_smc_ros.analysis.bag_reader import diagnostic_values

    argv = ["bash", LAUNCH, "--sync", "realtime", "--domain-id", str(domain), "--timeout", "150", *options]
    p = subprocess.run(argv, env=dict(env, CSMC_RUN_DIR=run_dir), cwd=REPO, capture_output=True, text=True,
                       errors="replace", timeout=240)
    summary = json.loads(Path(run_dir, "summary.json").read_text()) if Path(run_dir, "summary.json").exists() else {}
    bag = Path(run_dir, "bag")
    over, checked, worst = states_over_bound(bag) if bag.exists() else (None, None, None)
    diags = diagnostic_values(bag) if bag.exists() else []
    medians = [
        float(v["state_stamp_age_median_ms"]) for _, v in diags if v.get("state_stamp_age_median_ms", "nan") != "nan"
    ]
    maxima = [float(v["state_stamp_age_max_ms"]) for _, v in diags if v.get("state_stamp_age_max_ms", "nan") != "nan"]
    sim = summary.get("simulator") or {}
    reached = summary.get("reached") or {}
    return {
        "exit": p.returncode,
        "states_over": over,
        "states_checked": checked,
        "max_ratio": worst,
        "t_b_s": reached.get("B"),
        "t_c_s": reached.get("C"),
        "real_time_factor": sim.get("real_time_factor"),
        "command_expiries": sim.get("command_expiries"),
        "braked_on_expiry_s": sim.get("braked_on_expiry_s"),
        "age_median_ms": statistics.median(medians) if medians else None,
        "age_max_ms": max(maxima) if maxima else None,
    }


def run(opts: RunOptions) -> Section:
    """Section 11: ``RUNS`` free-running launch runs per configuration (``--quick``: one run)."""
    ru = load_rosutil()
    configs = CONFIGS[:1] if opts.quick else CONFIGS
    runs = 1 if opts.quick else RUNS
    load0 = load_avg()
    out: Dict[str, Dict[str, Any]] = {}
    lease = ru.DomainLease()
    try:
        tmp = tempfile.mkdtemp(prefix="csmc_rt_")
        env = ru.ros_env(lease.domain_id, Path(tmp))
        env.pop("ROS_LOG_DIR", None)
        env["CSMC_PYTHON"] = sys.executable
        for name, options in configs:
            rows = [
                one_run(
                    options,
                    lease.domain_id,
                    os.path.join(
                        tmp, f"{name.split(',')[0]}_{k}".replace(" ", "_") + ("_off" if "off" in options else "")
                    ),
                    env,
                )
                for k in range(runs)
            ]
            out[name] = {
                "options": list(options),
                "runs": rows,
                "runs_without_violation": sum(1 for r in rows if r["states_over"] == 0),
                "n_runs": len(rows),
            }
    finally:
        lease.release()
    s = Section(NUMBER, KEY, TITLE)
    target = out.get(CONFIGS[0][0], {}), out.get(CONFIGS[2][0], {})
    met = all(c and c["runs_without_violation"] == c["n_runs"] for c in target) if not opts.quick else None
    s.data = {"configs": out, "target_met": met, "load_avg_1min_before": load0, "load_avg_1min_after": load_avg()}
    s.lines = _lines(out, met, runs)
    return s


def _med(values: Sequence[Optional[float]]) -> Optional[float]:
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def _lines(out: Dict[str, Dict[str, Any]], met: Optional[bool], runs: int) -> List[str]:
    lines = [
        f"`launch/paper_scenario.sh --sync realtime` ({runs} run(s) per configuration, one after the other, "
        "bag on): joint states over the funnel per run (replayed on every recorded state), worst ratio, "
        "medians of C, real-time factor, command expiries, time braked on them, and the controller's state "
        "age by stamp (median of its 1 s medians; max of its maxima).",
        "",
        "| configuration | states over the bound, per run | runs without | max ratio (worst) | C s (median) "
        "| RTF | expiries (median) | braked s (median) | age median ms | age max ms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, c in out.items():
        rows = c["runs"]
        over = ", ".join("?" if r["states_over"] is None else str(r["states_over"]) for r in rows)
        worst = max((max(r["max_ratio"]) for r in rows if r["max_ratio"]), default=None)
        lines.append(
            f"| {name} | {over} | {c['runs_without_violation']}/{c['n_runs']} | {fmt(worst)} | "
            f"{fmt(_med([r['t_c_s'] for r in rows]))} | {fmt(_med([r['real_time_factor'] for r in rows]), '.4f')} | "
            f"{fmt(_med([r['command_expiries'] for r in rows]), '.0f')} | "
            f"{fmt(_med([r['braked_on_expiry_s'] for r in rows]), '.2f')} | "
            f"{fmt(_med([r['age_median_ms'] for r in rows]), '.2f')} | "
            f"{fmt(max((r['age_max_ms'] for r in rows if r['age_max_ms'] is not None), default=None), '.1f')} |"
        )
    if met is not None:
        lines += [
            "",
            f"Target (no state over the bound in {runs} of {runs} runs with compensation): "
            f"**{'met' if met else 'not met'}**.",
        ]
    return lines
