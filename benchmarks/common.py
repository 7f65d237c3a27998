"""Helpers shared by the report sections of ``benchmarks/run.py`` (imports no section module).

* :class:`Section`, :class:`RunOptions`: what a section returns, what it is given
  (every section module exposes ``run(opts: RunOptions) -> Section``);
* statistics: :func:`percentile`, :func:`stats_ms` (ns in, ms out);
* the host: :func:`load_avg` (1-minute load average), :func:`cpu_steal_ticks` (``/proc/stat``);
* the ROS helper processes of sections 3, 3b and 4: :func:`run_helpers` (``node_timing.py`` and
  node modules in a fresh ``ROS_DOMAIN_ID``), :func:`loop_figures`, :func:`pooled_periods`,
  :func:`loop_cells` (tick periods of a 1 kHz loop), :func:`reached_waypoints` (manager log);
* the child processes of ``profile_scenario.py``: :func:`run_children`;
* output: :func:`fmt` (table cells), :func:`render` (the Markdown report), :func:`check_finite`
  (the JSON holds finite numbers only).

Never imports rclpy: the ROS work happens in child processes.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

NODE_TIMING = os.path.join(os.path.dirname(os.path.abspath(__file__)), "node_timing.py")
#: the profiles' command line; its child processes are started through it (:func:`run_children`)
PROFILE_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "profile_scenario.py")
#: the controller's nominal period (ms) and the factor above which a period counts as missed
NOMINAL_PERIOD_MS = 1.0
MISSED_FACTOR = 1.5


@dataclass
class Section:
    """One report section: its number, key in the JSON, title, figures and Markdown text."""

    number: Union[int, str]
    key: str
    title: str
    data: Dict[str, Any] = field(default_factory=dict)
    lines: List[str] = field(default_factory=list)


@dataclass(frozen=True)
class RunOptions:
    """What every section's ``run`` is given: ``--quick`` (short version) and ``--jobs`` (processes, at most 2)."""

    quick: bool = False
    jobs: int = 2


# ----------------------------------------------------------------------------- statistics


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-quantile (0..1) of ``values``, nearest rank (no interpolation)."""
    s = sorted(values)
    return s[min(len(s) - 1, max(0, int(math.ceil(q * len(s))) - 1))]


def stats_ms(values_ns: Sequence[float]) -> Dict[str, Any]:
    """n, median, p99, max, min and mean (ms) of durations in ns; ``None`` figures when empty."""
    if not values_ns:
        return {"n": 0, "median_ms": None, "p99_ms": None, "max_ms": None, "min_ms": None, "mean_ms": None}
    v = [x / 1e6 for x in values_ns]
    return {"n": len(v), "median_ms": statistics.median(v), "p99_ms": percentile(v, 0.99), "max_ms": max(v),
            "min_ms": min(v), "mean_ms": statistics.fmean(v)}


# ----------------------------------------------------------------------------- the host


def load_avg() -> Optional[float]:
    """The 1-minute load average, rounded to 0.01 (``None`` where the OS has none)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def cpu_steal_ticks() -> Optional[int]:
    """Steal time of all CPUs (clock ticks, ``SC_CLK_TCK`` per s) from ``/proc/stat``, or ``None``."""
    try:
        with open("/proc/stat") as f:
            return int(f.readline().split()[8])
    except (OSError, IndexError, ValueError):
        return None


# ----------------------------------------------------------------------------- ROS helper processes


def load_rosutil() -> ModuleType:
    """test/support/rosutil.py (DomainLease, ros_env, NodeProcess), imported lazily: sections 1-2, 5-7 need no ROS."""
    tdir = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "test", "support")
    if tdir not in sys.path:
        sys.path.insert(0, tdir)
    import rosutil  # noqa: E402

    return rosutil


def read_json(path: str) -> Optional[Dict[str, Any]]:
    """The JSON document in ``path``, or ``None`` if it is missing or not JSON."""
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def run_helpers(specs: Sequence[Tuple[str, List[str]]], nodes: Sequence[Tuple[str, str, List[str]]],
                timeout_s: float, services: Sequence[Tuple[str, List[str]]] = ()
                ) -> Tuple[Dict[str, Optional[Dict[str, Any]]], Dict[str, str], float]:
    """Start ROS node modules ``nodes`` (name, module, ros args[, params file: default the paper's
    config/two_link.yaml, None for none]), node_timing.py ``services`` (name,
    argv; they run until stopped) and node_timing.py helpers ``specs`` (name, argv; ``{pid:NAME}``
    in argv is replaced by that process's pid) in one fresh domain; wait for the helpers, stop
    everything (SIGINT, newest first); return each helper's and service's JSON (a service writes
    its JSON when stopped), each process's output, the load."""
    import tempfile

    ru = load_rosutil()
    lease = ru.DomainLease()
    log_dir = tempfile.mkdtemp(prefix="csmc_bench_")
    from pathlib import Path

    env = ru.ros_env(lease.domain_id, Path(log_dir))
    procs: Dict[str, Any] = {}
    results: Dict[str, Optional[Dict[str, Any]]] = {}
    outputs: Dict[str, str] = {}
    service_out: Dict[str, str] = {}
    try:
        for name, module, ros_args, *params_file in nodes:  # a 4th item: the params file (None: none)
            kw = {"params_file": params_file[0]} if params_file else {}
            procs[name] = ru.NodeProcess.module(name, module, env, Path(log_dir), ros_args, **kw)
        def start(name: str, argv: List[str]) -> Tuple[Any, str]:
            argv = [str(procs[a[5:-1]].proc.pid) if a.startswith("{pid:") else a for a in argv]
            out = os.path.join(log_dir, name + ".json")
            procs[name] = ru.NodeProcess(name, [ru.PYTHON, NODE_TIMING] + argv + ["--out", out], env, Path(log_dir))
            return procs[name], out

        for name, argv in services:
            service_out[name] = start(name, argv)[1]
        helpers = {name: start(name, argv) for name, argv in specs}
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end and any(h.alive() for h, _ in helpers.values()):
            time.sleep(0.1)
        load = load_avg()
        for name, (h, out) in helpers.items():
            results[name] = read_json(out)
    finally:
        for p in reversed(list(procs.values())):
            try:
                p.stop(timeout=5.0)
            except Exception:
                pass
        for name, p in procs.items():
            try:
                outputs[name] = p.output()
            except Exception:
                outputs[name] = ""
            p.close()
        for name, out in service_out.items():
            results[name] = read_json(out)
        lease.release()
        import shutil

        shutil.rmtree(log_dir, ignore_errors=True)
    return results, outputs, load  # type: ignore[return-value]


def run_children(script: str, prefix: str, children: Sequence[Tuple[str, List[str]]],
                 timeout_s: float) -> Dict[str, Any]:
    """Start ``children`` (key, arguments of the Python ``script``; each gets ``--out FILE``
    appended) together in one fresh ROS domain (logs in a temporary folder named ``prefix...``),
    wait for them, and return each one's JSON by key (or ``{"error": the end of its stderr}``)."""
    import subprocess
    import tempfile
    from pathlib import Path

    ru = load_rosutil()
    lease = ru.DomainLease()
    tmp = tempfile.mkdtemp(prefix=prefix)
    env = ru.ros_env(lease.domain_id, Path(tmp))
    env.pop("COVERAGE_PROCESS_START", None)
    procs = []
    try:
        for k, (key, argv) in enumerate(children):
            path = os.path.join(tmp, f"{k}.json")
            procs.append((key, path, subprocess.Popen([sys.executable, script, *argv, "--out", path], env=env,
                                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)))
        row: Dict[str, Any] = {}
        for key, path, p in procs:
            p.wait(timeout=timeout_s)
            doc = read_json(path)
            row[key] = doc if doc is not None else {
                "error": (p.stderr.read() if p.stderr else b"").decode(errors="replace")[-300:]}
        return row
    finally:
        for _, _, p in procs:
            if p.poll() is None:
                p.kill()
        lease.release()


def loop_figures(r: Dict[str, Any]) -> Dict[str, Any]:
    """Ticks, achieved rate (Hz), period statistics (ms) and missed periods of a
    ``node_timing.py controller`` result."""
    pc = r["tick_pc_ns"]
    periods = [b - a for a, b in zip(pc, pc[1:])]
    st = stats_ms(periods)
    span = (pc[-1] - pc[0]) / 1e9 if len(pc) > 1 else 0.0
    missed = sum(1 for p in periods if p > MISSED_FACTOR * NOMINAL_PERIOD_MS * 1e6)
    return {
        "ticks": len(pc),
        "achieved_hz": (len(pc) - 1) / span if span > 0 else 0.0,
        "period": st,
        "missed_periods": missed,
        "ticks_publishing": sum(1 for t in r["pub_wall_ns"] if t >= 0),
    }


def controlled_loop_row(row: Dict[str, Any], r: Optional[Dict[str, Any]], outs: Dict[str, str]) -> Dict[str, Any]:
    """Fill ``row`` from a ``node_timing.py controller`` result ``r`` that ran with
    ``--peer-pids {pid:sim} {pid:manager}``: loop figures, raw periods (``_periods_ns``), CPU of
    the controller, simulator, manager and their sum (% of one core), the waypoints reached;
    ``error`` if the helper wrote no result."""
    if not r or "tick_pc_ns" not in r:
        row["error"] = (
            (r or {}).get("error", "controller helper wrote no result") + ": " + outs.get("controller", "")[-500:]
        )
        return row
    row.update(loop_figures(r))
    pc = r["tick_pc_ns"]
    row["_periods_ns"] = [b - a for a, b in zip(pc, pc[1:])]
    w = r["window_s"]
    peers = list(r["peer_cpu_s"].values())
    row["window_s"] = w
    row["cpu_controller_pct"] = 100.0 * r["cpu_s"] / w
    row["cpu_sim_pct"] = 100.0 * peers[0] / w if peers[0] is not None else None
    row["cpu_manager_pct"] = 100.0 * peers[1] / w if peers[1] is not None else None
    row["cpu_system_pct"] = sum(
        x for x in (row["cpu_controller_pct"], row["cpu_sim_pct"], row["cpu_manager_pct"]) if x is not None
    )
    row["reached"] = reached_waypoints(outs.get("manager", ""))
    row["q_start"], row["q_end"] = r["q_start"], r["q_end"]
    row["stale_at_end"] = r["stale"]
    row["rejected"] = r.get("rejected")
    return row


def pooled_periods(runs: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """Period statistics (ms), missed periods and their fraction over several runs taken together
    (each run's raw tick periods in ns under ``_periods_ns``)."""
    periods = [p for r in runs for p in r["_periods_ns"]]
    missed = sum(r["missed_periods"] for r in runs)
    return {"period": stats_ms(periods), "missed_periods": missed, "missed_fraction": missed / max(1, len(periods))}


def loop_cells(r: Dict[str, Any], pooled: bool = False) -> str:
    """Table cells: achieved rate (Hz) | period median / p99 / max (ms) | missed periods of
    :func:`loop_figures` figures, or of :func:`pooled_periods` ones with the missed fraction (%)."""
    p = r["period"]
    missed = f"{r['missed_periods']} of {p['n']}" + (f" ({100 * r['missed_fraction']:.2f} %)" if pooled else "")
    return f"{r['achieved_hz']:.1f} | {p['median_ms']:.3f} / {p['p99_ms']:.3f} / {p['max_ms']:.2f} | {missed}"


def reached_waypoints(manager_output: str) -> List[str]:
    """Names of the waypoints the manager logged as reached (``reached NAME ... at t = ...``), in order."""
    return [
        ln.split("reached ")[1].split()[0]
        for ln in manager_output.splitlines()
        if "reached " in ln and " at t = " in ln
    ]


# ----------------------------------------------------------------------------- output


def fmt(x: Optional[float], spec: str = ".3f") -> str:
    """A table cell: ``x`` formatted with ``spec``, ``-`` for ``None``."""
    return "-" if x is None else format(x, spec)


def render(sections: Sequence[Section], meta: Dict[str, Any]) -> str:
    """The Markdown report."""
    out = [
        "# Benchmarks of the constrained SMC",
        "",
        f"Generated by `{meta['command']}` on {meta['date']} ({meta['python']}, {meta['machine']}, "
        f"{meta['cpus']} CPUs, load average {meta['load_avg_start']} at start); total {meta['wall_s']:.1f} s.",
        "Sections 1, 2, 5-7 are offline; 3, 3b and 4 run the ROS 2 nodes (rclpy, Fast DDS) as separate processes "
        "in their own domain.  The machine is shared: each timing table carries the 1-minute load average "
        "taken with it (2 cores: above 2 means other processes competed for the CPU).",
        "",
    ]
    for s in sections:
        out += [f"## {s.number}. {s.title}", ""] + s.lines + [""]
    return "\n".join(out)


def check_finite(obj: Any, path: str = "") -> None:
    """Raise ``ValueError`` naming the first non-finite float in ``obj`` (nested dicts, lists, tuples)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"non-finite number at {path}")
    if isinstance(obj, dict):
        for k, v in obj.items():
            check_finite(v, f"{path}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            check_finite(v, f"{path}[{i}]")
