"""``launch/paper_scenario.sh`` run and measured over the motion window (no rclpy).

:class:`Launch` is one launch script in its own session, its output read line by line, the
motion window's edges (the manager's ``motion started`` and ``reached C`` lines) as events;
:func:`run_launches` runs one configuration (one script per namespace, together in one fresh
domain) and measures every node's CPU (:mod:`benchmarks.proc_cpu`) over one common window.
Used by section 9 (:mod:`benchmarks.section_scenario_cpu`) and the profiles
(``benchmarks/profile_scenario.py``).

Paused simulated world: the simulator stamps its joint states ``start + simulated time``, so the
wall time that passed between two manager log lines (their ROS log stamps) minus the simulated time
between them (``t = ...`` of the lines) is the time the simulated world was paused in between (lock
step waiting for a late controller, or scheduling gaps longer than ``max_catch_up``), from the
robot's ``motion started`` line to its last such line within the window (:meth:`Launch.paused`).
The simulator's own running total comes from its last ``paused the simulated world ... (N ms in
all)`` warning (a lower bound: the warning is throttled and only a single pause longer than
``max_catch_up`` triggers it; the total it prints counts every pause up to then).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from benchmarks.common import load_avg, load_rosutil
from benchmarks.proc_cpu import snapshot, window_cpu

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH = os.path.join(REPO, "launch", "paper_scenario.sh")
#: node name in the report -> the module the launch script starts (``python -m MODULE``)
NODES: Dict[str, str] = {
    "controller": "constrained_smc_ros.ros.controller_node",
    "sim": "sim_node.ros.two_link_sim_node",
    "manager": "constrained_smc_ros.ros.manager_node",
    "recorder": "constrained_smc_ros.ros.recorder_node",
}
#: the last waypoint of config/two_link.yaml
LAST_WAYPOINT = "C"
#: ``--quick``: the window opens this long after the (last) motion started and lasts this long (s)
QUICK_DELAY_S = 0.5
QUICK_WINDOW_S = 3.0

_STAMP = re.compile(r"\[(\d+\.\d+)\]")
_SIM_T = re.compile(r"\bt = +(-?\d+\.\d+) s\b")
_REACHED = re.compile(r"reached (\S+) at t = +(\d+\.\d+) s")
_IN_ALL = re.compile(r"paused the simulated world for ([\d.]+) ms .*?; (\d+) ms in all\)")


def session_nodes(sid: int, nodes: Dict[str, str] = NODES) -> Dict[str, int]:
    """The node processes of session ``sid``: report name -> pid, found by a ``python`` command
    line that names the node's module (``python -m MODULE ...``, or a wrapper given the module)."""
    found: Dict[str, int] = {}
    by_module = {m: n for n, m in nodes.items()}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                if int(f.read().rsplit(")", 1)[1].split()[3]) != sid:  # field 6: session id
                    continue
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                argv = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
        except (OSError, ValueError, IndexError):
            continue
        if not argv or "python" not in os.path.basename(argv[0]):
            continue
        for arg in argv[1:]:
            if arg in by_module:
                found[by_module[arg]] = int(entry)
                break
    return found


class Launch:
    """``launch/paper_scenario.sh`` in its own session, its output read line by line.

    ``on_event(launch, kind)`` is called from the reader thread at ``"start"`` (the manager's
    ``motion started`` line) and ``"end"`` (its ``reached C`` line), right after the line arrived.
    ``python`` replaces ``$CSMC_PYTHON`` (a wrapper, for the profiles)."""

    def __init__(self, ns: str, domain: int, record: bool, env: Dict[str, str], run_dir: str,
                 on_event: Optional[Callable[["Launch", str], None]] = None, python: Optional[str] = None,
                 timeout_s: float = 90.0, params_file: Optional[str] = None) -> None:
        self.ns = ns
        self.record = record
        self.run_dir = run_dir
        self.lines: List[Tuple[float, str]] = []
        self.events: Dict[str, float] = {}  # kind -> monotonic time the line arrived
        #: (arrival, ROS log stamp, simulated t) of the manager's lines from the motion's start on
        self.marks: List[Tuple[float, float, float]] = []
        self.reached: Dict[str, float] = {}
        self.sim_in_all_ms: Optional[float] = None
        self.sim_pause_warnings = 0
        self.pids: Dict[str, int] = {}
        self._on_event = on_event
        argv = ["bash", LAUNCH, "--domain-id", str(domain), "--timeout", str(int(timeout_s))]
        if ns:
            argv += ["--namespace", ns]
        if not record:
            argv.append("--no-bag")
        if params_file is not None:
            argv += ["--params", params_file]
        env = dict(env, CSMC_PYTHON=python or sys.executable, CSMC_RUN_DIR=run_dir)
        self.proc = subprocess.Popen(argv, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     start_new_session=True, text=True, errors="replace", bufsize=1)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            t = time.monotonic()
            self.lines.append((t, line))
            if line.startswith("[manager]"):
                self._manager_line(t, line)
            elif line.startswith("[sim]"):
                m = _IN_ALL.search(line)
                if m:
                    self.sim_pause_warnings += 1
                    self.sim_in_all_ms = float(m.group(2))

    def _manager_line(self, t: float, line: str) -> None:
        stamp = _STAMP.search(line)
        if "motion started" in line and "start" not in self.events:
            self.events["start"] = t
            if stamp:
                self.marks.append((t, float(stamp.group(1)), 0.0))
            self._fire("start")
            return
        if "start" not in self.events or "end" in self.events:
            return
        m = _REACHED.search(line)
        if m:
            self.reached[m.group(1)] = float(m.group(2))
        sim_t = _SIM_T.search(line)
        if stamp and sim_t:
            self.marks.append((t, float(stamp.group(1)), float(sim_t.group(1))))
        if m and m.group(1) == LAST_WAYPOINT:
            self.events["end"] = t
            self._fire("end")

    def _fire(self, kind: str) -> None:
        if self._on_event is not None:
            self._on_event(self, kind)

    def find_nodes(self) -> Dict[str, int]:
        """The pids of the node processes (those that run now), cached once all expected are found."""
        want = {"controller", "sim", "manager"} | ({"recorder"} if self.record else set())
        if not want <= set(self.pids):
            self.pids.update(session_nodes(self.proc.pid))
        return {k: v for k, v in self.pids.items() if k in want}

    def interrupt(self) -> None:
        """Ctrl-C to the script: it stops every node with SIGINT."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)

    def finish(self, timeout_s: float = 30.0) -> int:
        """Wait for the script (it stops its nodes); kill its session if it hangs."""
        try:
            rc = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            rc = self.proc.wait(timeout=10.0)
        self._reader.join(timeout=5.0)
        return rc

    def output(self) -> str:
        return "".join(line for _, line in self.lines)

    def summary(self) -> Dict[str, Any]:
        """From the manager's summary: the times B and C were reached (s) and its
        ``velocity_bounds`` messages (per wall second since the start, and by reason); {} if none."""
        try:
            with open(os.path.join(self.run_dir, "summary.json")) as f:
                doc = json.load(f)
        except (OSError, ValueError):
            return {}
        return {k: doc.get(k) for k in ("reached", "max_velocity_ratio", "velocity_bounds_per_s",
                                        "velocity_bounds_sent")}

    def paused(self, until: float = float("inf")) -> Dict[str, Optional[float]]:
        """Wall time minus simulated time between the manager's ``motion started`` line and its
        last line with a ``t = ...`` that arrived by ``until`` (monotonic): ms and % of that wall time."""
        marks = [m for m in self.marks if m[0] <= until]
        if len(marks) < 2:
            return {"paused_ms": None, "paused_pct": None, "wall_s": None, "simulated_s": None}
        (_, w0, t0), (_, w1, t1) = marks[0], marks[-1]
        wall = w1 - w0
        paused = max(0.0, wall - (t1 - t0))
        return {"paused_ms": 1e3 * paused, "paused_pct": 100.0 * paused / wall if wall > 0 else None,
                "wall_s": wall, "simulated_s": t1 - t0}


def every_state_params(folder: str) -> str:
    """A copy of the launch script's parameter file whose manager publishes ``velocity_bounds``
    on every joint state (``bounds_send_on_delta: false``); its path."""
    import yaml  # PyYAML comes with rclpy

    with open(os.path.join(REPO, "config", "two_link.yaml")) as f:
        doc = yaml.safe_load(f)
    doc["/**/waypoint_manager"]["ros__parameters"]["bounds_send_on_delta"] = False
    path = os.path.join(folder, "two_link_bounds_every_state.yaml")
    with open(path, "w") as f:
        yaml.safe_dump(doc, f)
    return path


def run_launches(namespaces: Sequence[str], record: bool, quick: bool, *, python: Optional[str] = None,
                 extra_env: Optional[Dict[str, str]] = None,
                 on_window: Optional[Callable[[Launch, str], None]] = None,
                 motion_timeout_s: float = 60.0, send_on_delta: bool = True) -> Dict[str, Any]:
    """Start one launch script per namespace (together, one fresh domain), measure every node over
    one common window, wait for the scripts; return the run's figures.  The window opens when the
    last robot's motion started (``--quick``: ``QUICK_DELAY_S`` later) and closes when the first
    robot reaches the last waypoint (``--quick``: ``QUICK_WINDOW_S`` later, then every script is
    interrupted), so that the nodes of all robots are measured over the same interval.
    ``on_window(launch, "start" | "end")`` is called for every launch at both edges (the
    profiles use it).  ``send_on_delta`` False: the managers publish ``velocity_bounds`` on every
    joint state (:func:`every_state_params`)."""
    ru = load_rosutil()
    lease = ru.DomainLease()
    tmp = tempfile.mkdtemp(prefix="csmc_scpu_")
    env = ru.ros_env(lease.domain_id, Path(tmp))
    env.pop("ROS_LOG_DIR", None)  # the script puts the logs in its run folder
    env.pop("COVERAGE_PROCESS_START", None)
    if extra_env:
        env.update(extra_env)
    #: window edge -> (monotonic time, {(robot index, node): snapshot})
    snaps: Dict[str, Tuple[float, Dict[Tuple[int, str], Dict[str, Any]]]] = {}
    lock = threading.Lock()
    done = threading.Event()
    launches: List[Launch] = []

    def all_started() -> bool:
        return len(launches) == len(namespaces) and all("start" in x.events for x in launches)

    def on_event(launch: Launch, kind: str) -> None:
        if quick:
            return  # the quick window is timed by the main loop
        if kind == "start" and all_started():
            take("start")
        elif kind == "end" and "start" in snaps:
            take("end")

    def take(kind: str) -> None:
        with lock:
            if kind in snaps:
                return
            pids = {(k, name): pid for k, x in enumerate(launches) for name, pid in x.find_nodes().items()}
            t = time.monotonic()
            snaps[kind] = (t, {key: snapshot({key[1]: pid})[key[1]] for key, pid in pids.items()})
        for x in launches:
            if on_window is not None:
                on_window(x, kind)
            if kind == "end" and quick:
                x.interrupt()
        if kind == "end":
            done.set()

    row: Dict[str, Any] = {"namespaces": list(namespaces), "record": record, "send_on_delta": send_on_delta}
    t_begin = time.monotonic()
    try:
        params_file = None if send_on_delta else every_state_params(tmp)
        for k, ns in enumerate(namespaces):
            run_dir = os.path.join(tmp, f"run{k}")
            launches.append(Launch(ns, lease.domain_id, record, env, run_dir, on_event, python=python,
                                   params_file=params_file))
        deadline = time.monotonic() + 40.0 + motion_timeout_s
        while not done.is_set() and time.monotonic() < deadline:
            for launch in launches:
                if launch.proc.poll() is None:
                    launch.find_nodes()
            now = time.monotonic()
            if quick and "start" not in snaps and all_started() \
                    and now >= max(x.events["start"] for x in launches) + QUICK_DELAY_S:
                take("start")
            if quick and "start" in snaps and now >= snaps["start"][0] + QUICK_WINDOW_S:
                take("end")
            if all(x.proc.poll() is not None for x in launches):
                break
            done.wait(0.05)
        load = load_avg()
        if "end" not in snaps:
            for launch in launches:
                launch.interrupt()
        rcs = [launch.finish() for launch in launches]
        row["load_avg_1min"] = load
        row["wall_s"] = time.monotonic() - t_begin
        a, b = snaps.get("start"), snaps.get("end")
        if a is not None and b is not None:
            row["window_s"] = b[0] - a[0]
        robots = []
        for k, (launch, rc) in enumerate(zip(launches, rcs)):
            r: Dict[str, Any] = {"namespace": launch.ns or "/", "rc": rc,
                                 "completed": "completed without bound violation" in launch.output(),
                                 "reached": dict(launch.reached), "pids": dict(launch.pids),
                                 "sim_log_paused_ms": launch.sim_in_all_ms,
                                 "sim_pause_warnings": launch.sim_pause_warnings, "summary": launch.summary()}
            if a is None or b is None:
                r["error"] = ("no motion window (" + ("no start" if a is None else "no end") + "): "
                              + launch.output()[-1500:])
            else:
                r["window_s"] = row["window_s"]
                mine0 = {name: v for (j, name), v in a[1].items() if j == k}
                mine1 = {name: v for (j, name), v in b[1].items() if j == k}
                r["nodes"] = window_cpu(mine0, mine1, r["window_s"])
                if any(v is None for v in r["nodes"].values()) or len(r["nodes"]) < (4 if record else 3):
                    r["error"] = f"node processes missing: {sorted(launch.pids)}"
            r.update(launch.paused(b[0] if b is not None else float("inf")))
            robots.append(r)
        row["robots"] = robots
        good = [r for r in robots if "error" not in r]
        if len(good) == len(robots):
            per_node = {n: sum(r["nodes"][n]["cpu_pct"] for r in good) for n in NODES if n in good[0]["nodes"]}
            row["cpu_pct"] = per_node
            row["cpu_total_pct"] = sum(per_node.values())
            row["main_thread_pct"] = {n: sum(r["nodes"][n]["main_thread_pct"] for r in good) for n in per_node}
            row["other_threads_pct"] = {n: sum(r["nodes"][n]["other_threads_pct"] for r in good) for n in per_node}
            paused = [r["paused_pct"] for r in good if r["paused_pct"] is not None]
            row["paused_pct_max"] = max(paused) if paused else None
            if len(paused) == len(good) and all(p < 100.0 for p in paused):
                # per second of simulated (= real-time) motion: what the nodes need at real time, with
                # the paused share of the window taken out (the nodes wait while the world is paused)
                row["cpu_per_sim_pct"] = {n: sum(r["nodes"][n]["cpu_pct"] / (1.0 - 0.01 * r["paused_pct"])
                                                 for r in good) for n in per_node}
                row["cpu_per_sim_total_pct"] = sum(row["cpu_per_sim_pct"].values())
        else:
            row["error"] = "; ".join(r.get("error", "") for r in robots if "error" in r)[:3000]
        return row
    finally:
        for launch in launches:
            if launch.proc.poll() is None:
                try:
                    os.killpg(launch.proc.pid, signal.SIGKILL)
                except OSError:
                    pass
        lease.release()
        shutil.rmtree(tmp, ignore_errors=True)
