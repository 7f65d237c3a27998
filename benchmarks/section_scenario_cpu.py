"""Section 9, ``scenario_cpu``: CPU of each node of ``launch/paper_scenario.sh`` during the motion (issue 12).

The scenario exactly as a user starts it (the launch script, ``config/two_link.yaml``, 1 kHz), in
four configurations: one robot with recording (the default) and with ``--no-bag``, and two
namespaced robots (``--namespace robot1`` and ``robot2``) started together in one domain, with and
without recording; each twice, with the manager's ``velocity_bounds`` sent on delta (the default)
and on every joint state (``bounds_send_on_delta: false`` in a copy of the parameter file: the
behaviour before send-on-delta), so that before and after come from one run.  Each script runs in its own session; its node processes (controller,
two_link_sim, manager, recorder) are found by their command line (``python -m <module>``) among the
processes of that session.  The window is the motion: from the manager's ``motion started`` line
(the brake is released: the first state with a torque) to its ``reached C`` line; with two robots
one common window, from the later robot's start to the first ``reached C`` (``--quick``: a fixed
3 s from 0.5 s after the (last) motion started, then the scripts are interrupted).
``/proc/<pid>/stat`` utime + stime of each node at both ends (and of each of its threads,
``/proc/<pid>/task``) give % of one core (2 cores = 200 %).

Paused simulated world: the simulator stamps its joint states ``start + simulated time``, so the
wall time that passed between two manager log lines (their ROS log stamps) minus the simulated time
between them (``t = ...`` of the lines) is the time the simulated world was paused in between (lock
step waiting for a late controller, or scheduling gaps longer than ``max_catch_up``), from the
robot's ``motion started`` line to its last such line within the window.  Reported in ms and as %
of that wall time, with the simulator's own running total from its last
``paused the simulated world ... (N ms in all)`` warning (a lower bound: the warning is throttled and
only a single pause longer than ``max_catch_up`` triggers it; the total it prints counts every pause
up to then).

Per second of simulated motion: % of a core divided by the share of the window the world was not
paused (a loaded machine pauses the world, and the nodes idle meanwhile); B, C and the
``velocity_bounds`` messages per wall second from each manager's summary.

Offline (:func:`offline_bound_stream`): the paper scenario of ``sim_node.loops.paper`` with the
controller obeying the manager's bound stream as its ``BoundArbiter`` takes it, each message taken
0, 1 or 2 periods late: the worst excess of the controller's bound over the true funnel.

Full mode: two repeats of every configuration (interleaved), medians; ``--quick``: one each.
The load average is taken at the end of every run.  Never imports rclpy.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Deque, Dict, List, Optional, Sequence, Tuple

from benchmarks.common import RunOptions, Section, fmt, load_avg, load_rosutil

if TYPE_CHECKING:  # the offline bound stream imports these when it runs (the profiled nodes import this module)
    from constrained_smc_ros.core.bound_sender import SendOnDeltaParams
    from constrained_smc_ros.models.two_link_equations import TwoLinkParams
    from sim_node.loops.paper import ScenarioConfig

NUMBER = 9
KEY = "scenario_cpu"
TITLE = "Scenario CPU per node"

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH = os.path.join(REPO, "launch", "paper_scenario.sh")
CLK_TCK = os.sysconf("SC_CLK_TCK")
#: node name in the report -> the module the launch script starts (``python -m MODULE``)
NODES: Dict[str, str] = {
    "controller": "constrained_smc_ros.ros.controller_node",
    "sim": "sim_node.ros.two_link_sim_node",
    "manager": "constrained_smc_ros.ros.manager_node",
    "recorder": "constrained_smc_ros.ros.recorder_node",
}
#: the last waypoint of config/two_link.yaml
LAST_WAYPOINT = "C"
#: suffix of a configuration's key whose manager publishes velocity_bounds on every joint state
#: (``bounds_send_on_delta: false``: the behaviour before send-on-delta, for the before/after)
EVERY_STATE = ", bounds every state"
#: the configurations: (key, namespaces, recording, velocity_bounds sent on delta); each with
#: send-on-delta (the default) and with bounds on every state, run interleaved
CONFIGS: List[Tuple[str, Tuple[str, ...], bool, bool]] = [
    (key + suffix, namespaces, record, on)
    for key, namespaces, record in (("one robot, recording", ("",), True),
                                    ("one robot, --no-bag", ("",), False),
                                    ("two robots, recording", ("robot1", "robot2"), True),
                                    ("two robots, --no-bag", ("robot1", "robot2"), False))
    for suffix, on in (("", True), (EVERY_STATE, False))
]
QUICK_DELAY_S = 0.5
QUICK_WINDOW_S = 3.0

_STAMP = re.compile(r"\[(\d+\.\d+)\]")
_SIM_T = re.compile(r"\bt = +(-?\d+\.\d+) s\b")
_REACHED = re.compile(r"reached (\S+) at t = +(\d+\.\d+) s")
_IN_ALL = re.compile(r"paused the simulated world for ([\d.]+) ms .*?; (\d+) ms in all\)")


# ----------------------------------------------------------------------------- /proc


def _stat_cpu(path: str) -> Optional[Tuple[str, float]]:
    """(name, utime + stime in s) from a ``/proc/.../stat`` file, ``None`` if it is gone."""
    try:
        with open(path) as f:
            text = f.read()
    except OSError:
        return None
    head, tail = text.rsplit(")", 1)
    fields = tail.split()
    return head.split("(", 1)[1], (int(fields[11]) + int(fields[12])) / CLK_TCK


def proc_cpu_s(pid: int) -> Optional[float]:
    """utime + stime (s) of a process (all its threads), ``None`` if it is gone."""
    got = _stat_cpu(f"/proc/{pid}/stat")
    return None if got is None else got[1]


def thread_cpu_s(pid: int) -> Dict[int, Tuple[str, float]]:
    """Per thread of ``pid``: (name, utime + stime in s); the main thread has tid == pid."""
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return {}
    out = {int(tid): _stat_cpu(f"/proc/{pid}/task/{tid}/stat") for tid in tids}
    return {tid: v for tid, v in out.items() if v is not None}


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


def snapshot(pids: Dict[str, int]) -> Dict[str, Dict[str, Any]]:
    """CPU (s) of each node process and of each of its threads, now."""
    return {name: {"pid": pid, "cpu_s": proc_cpu_s(pid), "threads": thread_cpu_s(pid)} for name, pid in pids.items()}


def window_cpu(s0: Dict[str, Dict[str, Any]], s1: Dict[str, Dict[str, Any]], wall_s: float) -> Dict[str, Any]:
    """% of one core per node between two snapshots, with its main thread, its other threads
    together, and the other threads by name (threads of the same name summed)."""
    out: Dict[str, Any] = {}
    for name, a in s0.items():
        b = s1.get(name, {})
        if a.get("cpu_s") is None or b.get("cpu_s") is None:
            out[name] = None
            continue
        pid_threads0, pid_threads1 = a["threads"], b["threads"]
        main = other = 0.0
        by_name: Dict[str, float] = {}
        main_tid = a["pid"]  # the main thread's tid is the pid
        for tid, (tname, c1) in pid_threads1.items():
            d = c1 - pid_threads0.get(tid, (tname, 0.0))[1]
            if tid == main_tid:
                main += d
            else:
                other += d
                key = re.sub(r"\d+", "#", tname)
                by_name[key] = by_name.get(key, 0.0) + d
        out[name] = {"cpu_pct": 100.0 * (b["cpu_s"] - a["cpu_s"]) / wall_s,
                     "main_thread_pct": 100.0 * main / wall_s, "other_threads_pct": 100.0 * other / wall_s,
                     "threads_pct": {k: round(100.0 * v / wall_s, 2) for k, v in
                                     sorted(by_name.items(), key=lambda kv: -kv[1]) if v > 0.0}}
    return out


# ----------------------------------------------------------------------------- one launch script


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


# ----------------------------------------------------------------------------- one configuration run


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


# ----------------------------------------------------------------------------- offline: the bound stream


#: the controller's side of the offline bound stream: config/two_link.yaml's values
OFFLINE_MAX_VELOCITY = math.pi
OFFLINE_BOUNDS_TIMEOUT_S = 0.1
OFFLINE_FALLBACK = 0.2
#: the start of the motion, left out of ``worst_excess_after_start_rad_s``: the first message is
#: computed at rest, where no acceleration is known yet (docs/cpu_profile.md)
OFFLINE_START_S = 0.01


class _StreamedBoundsController:
    """The paper's controller obeying what a :class:`BoundArbiter` makes of the manager's
    ``velocity_bounds`` stream (:class:`FunnelStream`), delivered ``lag`` periods late, with the
    controller's bound at every step compared with the true funnel at the same state."""

    def __init__(self, cfg: "ScenarioConfig", model: "TwoLinkParams", params: "SendOnDeltaParams",
                 send_on_delta: bool, lag: int) -> None:
        from constrained_smc_ros.core.bound_sender import FunnelStream
        from constrained_smc_ros.core.bounds import BoundArbiter
        from constrained_smc_ros.core.controller import ConstrainedController
        from constrained_smc_ros.models.two_link import TwoLinkModel
        from constrained_smc_ros.core.sequencers import WaypointSequencer, make_waypoints

        self.inner = ConstrainedController(cfg.smc, TwoLinkModel(model), cfg.margin_rad_s)
        # the manager's sequencer, fed the same states as the run's own, switches with it
        self.seq = WaypointSequencer(make_waypoints(cfg.waypoints, model), model, cfg.switch_distance_m,
                                     cfg.payload_at)
        self.stream = FunnelStream(self.seq, params, send_on_delta)
        self.arbiter = BoundArbiter(2, [OFFLINE_MAX_VELOCITY] * 2, cfg.smc.eta_dot_max,
                                    {"velocity_bounds": OFFLINE_BOUNDS_TIMEOUT_S}, fallback=OFFLINE_FALLBACK)
        self.arbiter.expect("velocity_bounds", True)  # required_bound_sources
        self.period = 1.0 / cfg.rate_hz
        self.lag = lag
        self.k = 0
        #: (step before which it is taken, data, stamp the controller has when it takes it)
        self.in_flight: Deque[Tuple[int, List[float], float]] = deque()
        self.worst = -math.inf
        self.worst_t = math.nan
        self.worst_after_start = -math.inf
        self.worst_after_start_t = math.nan

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float], lower_dot: Sequence[float]) -> Tuple[float, ...]:
        k = self.k
        self.k += 1
        t = k * self.period  # the state's stamp; also the wall clock (no pauses offline)
        self.seq.update(t, q)
        data = self.stream.on_state(t, t, q, q_dot)
        if data is not None:
            # taken by the controller once it has the state ``lag`` periods newer, used from the next
            # step on; the first is sent while the arm is braked at A, so it is there before the motion
            self.in_flight.append((k + self.lag + 1, data, (k + self.lag) * self.period) if k else (0, data, 0.0))
        while self.in_flight and self.in_flight[0][0] <= k:
            _, d, t_data = self.in_flight.popleft()
            self.arbiter.update("velocity_bounds", t_data, d, t_data)
        up, lo, upd, lod = self.arbiter.effective(t, t)
        truth = self.seq.bounds(q)
        for j, l in enumerate(truth):
            x = max(up[j], lo[j]) - l
            if x > self.worst:
                self.worst, self.worst_t = x, t
            if t >= OFFLINE_START_S and x > self.worst_after_start:
                self.worst_after_start, self.worst_after_start_t = x, t
        return self.inner.step(q, q_dot, w, up, lo, upd, lod)


def offline_bound_stream(params: Optional["SendOnDeltaParams"] = None, send_on_delta: bool = True,
                         lag: int = 0, cfg: Optional["ScenarioConfig"] = None) -> Dict[str, Any]:
    """The offline paper scenario (``sim_node.loops.paper.run_scenario``: plant, friction, payload,
    monitor at every plant step) with the controller obeying the manager's ``velocity_bounds``
    stream as its :class:`BoundArbiter` takes it: each message taken when the controller's newest
    state is ``lag`` periods newer than the state it was computed from (0: before the next state).

    Returns B, C (s), max |qdot_j| / l_j, messages per simulated second and per reason, and the
    worst excess of the controller's bound over the true funnel at the same state (rad/s), over
    the whole motion and after its first ``OFFLINE_START_S``, with the time it occurred.
    ``params`` default: the manager's defaults."""
    from constrained_smc_ros.core.bound_sender import SendOnDeltaParams
    from sim_node.loops.paper import ScenarioConfig, run_scenario

    cfg = cfg or ScenarioConfig()
    p = params or SendOnDeltaParams()
    made: List[_StreamedBoundsController] = []

    def factory(c: "ScenarioConfig", model: "TwoLinkParams") -> _StreamedBoundsController:
        made.append(_StreamedBoundsController(c, model, p, send_on_delta, lag))
        return made[-1]

    metrics, _ = run_scenario(cfg, controller_factory=factory)
    ctl = made[0]
    sim_s = float(metrics["sim_time_s"])  # type: ignore[arg-type]
    reached = metrics["t_waypoints"]
    return {"send_on_delta": send_on_delta, "lag_periods": lag, "completed": metrics["completed"],
            "t_b_s": reached.get("B"), "t_c_s": reached.get("C"),  # type: ignore[union-attr]
            "max_velocity_ratio": metrics["max_velocity_ratio"],
            "messages": ctl.stream.sender.total, "messages_per_s": ctl.stream.sender.total / sim_s,
            "sent": dict(ctl.stream.sent), "worst_excess_rad_s": ctl.worst, "worst_excess_t_s": ctl.worst_t,
            "worst_excess_after_start_rad_s": ctl.worst_after_start,
            "worst_excess_after_start_t_s": ctl.worst_after_start_t}


# ----------------------------------------------------------------------------- the section


def _median(values: Sequence[Optional[float]]) -> Optional[float]:
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def _aggregate(rows: List[Dict[str, Any]]) -> Dict[str, Any]:
    good = [r for r in rows if "error" not in r]
    if not good:
        return {"runs": 0}
    nodes = list(good[0]["cpu_pct"])
    n_robots = len(good[0]["robots"])
    agg: Dict[str, Any] = {
        "runs": len(good),
        "cpu_pct": {n: _median([r["cpu_pct"][n] for r in good]) for n in nodes},
        "cpu_total_pct": _median([r["cpu_total_pct"] for r in good]),
        "cpu_per_sim_pct": {n: _median([r.get("cpu_per_sim_pct", {}).get(n) for r in good]) for n in nodes},
        "cpu_per_sim_total_pct": _median([r.get("cpu_per_sim_total_pct") for r in good]),
        "main_thread_pct": {n: _median([r["main_thread_pct"][n] for r in good]) for n in nodes},
        "other_threads_pct": {n: _median([r["other_threads_pct"][n] for r in good]) for n in nodes},
        "paused_pct": [_median([r["robots"][k]["paused_pct"] for r in good]) for k in range(n_robots)],
        "paused_ms": [_median([r["robots"][k]["paused_ms"] for r in good]) for k in range(n_robots)],
        "sim_log_paused_ms": [_median([r["robots"][k]["sim_log_paused_ms"] or 0.0 for r in good])
                              for k in range(n_robots)],
        "window_s": _median([r["window_s"] for r in good]),
        "t_last_s": [_median([r["robots"][k]["reached"].get(LAST_WAYPOINT) for r in good]) for k in range(n_robots)],
        # from the managers' summaries (None in --quick: the scripts are interrupted before C)
        "t_b_s": [_median([(r["robots"][k]["summary"].get("reached") or {}).get("B") for r in good])
                  for k in range(n_robots)],
        "t_c_s": [_median([(r["robots"][k]["summary"].get("reached") or {}).get(LAST_WAYPOINT) for r in good])
                  for k in range(n_robots)],
        "bounds_per_s": [_median([r["robots"][k]["summary"].get("velocity_bounds_per_s") for r in good])
                         for k in range(n_robots)],
        "completed": [sum(1 for r in good if r["robots"][k]["completed"]) for k in range(n_robots)],
        "load_avg_1min": [r["load_avg_1min"] for r in rows],
    }
    # the busiest threads other than the main one, per node (median of their % over the runs)
    threads: Dict[str, Dict[str, float]] = {}
    for n in nodes:
        names = {t for r in good for rb in r["robots"] for t in rb["nodes"][n]["threads_pct"]}
        threads[n] = {t: _median([sum(rb["nodes"][n]["threads_pct"].get(t, 0.0) for rb in r["robots"])
                                  for r in good]) or 0.0 for t in names}
    agg["threads_pct"] = {n: dict(sorted(v.items(), key=lambda kv: -kv[1])[:6]) for n, v in threads.items()}
    return agg


def _pct(x: Optional[float], spec: str = ".1f") -> str:
    return "-" if x is None else f"{x:{spec}} %"


def measure(configs: Sequence[Tuple[str, Tuple[str, ...], bool, bool]], repeats: int, quick: bool
            ) -> Tuple[List[Dict[str, Any]], Dict[str, Dict[str, Any]]]:
    """Every configuration ``repeats`` times (interleaved): the runs and the medians per configuration."""
    rows: List[Dict[str, Any]] = []
    for rep_ in range(repeats):
        for key, namespaces, record, on in configs:
            row = run_launches(namespaces, record, quick, send_on_delta=on)
            row["config"], row["repeat"] = key, rep_
            rows.append(row)
    for r in rows:
        for rb in r.get("robots", []):
            rb.pop("pids", None)
    return rows, {key: _aggregate([r for r in rows if r["config"] == key]) for key, _, _, _ in configs}


def _ratio(a: Optional[float], b: Optional[float]) -> str:
    return "-" if a is None or b is None or b == 0.0 else f"{a / b:.2f}"


def before_after_lines(per_config: Dict[str, Dict[str, Any]]) -> List[str]:
    """Send-on-delta against bounds on every state, per configuration pair of one run: % of a core
    per node and in total, velocity_bounds messages per wall second, B and C; the ratios after /
    before of % of a core per wall second and per second of simulated motion (the paused share of
    the window taken out: a loaded machine pauses the world, and the nodes idle meanwhile)."""
    L = ["| configuration | | controller | sim | manager | recorder | total | paused | velocity_bounds / s | "
         "B (s) | C (s) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, _, _, on in CONFIGS:
        if not on or key + EVERY_STATE not in per_config:
            continue
        after, before = per_config[key], per_config[key + EVERY_STATE]
        if not (after.get("runs") and before.get("runs")):
            continue
        for label, a in (("every state (before)", before), ("on delta (after)", after)):
            c = a["cpu_pct"]
            L.append(f"| {key} | {label} | {_pct(c['controller'])} | {_pct(c['sim'])} | {_pct(c['manager'])} | "
                     f"{_pct(c.get('recorder'))} | **{_pct(a['cpu_total_pct'])}** | "
                     f"{' / '.join(_pct(x, '.1f') for x in a['paused_pct'])} | "
                     f"{' / '.join(fmt(x, '.0f') for x in a['bounds_per_s'])} | "
                     f"{' / '.join(fmt(x, '.3f') for x in a['t_b_s'])} | {' / '.join(fmt(x, '.3f') for x in a['t_c_s'])} |")
        for what, node_key, total_key in (("after / before", "cpu_pct", "cpu_total_pct"),
                                          ("after / before, per simulated s", "cpu_per_sim_pct",
                                           "cpu_per_sim_total_pct")):
            ca, cb = after[node_key], before[node_key]
            L.append(f"| {key} | {what} | {_ratio(ca['controller'], cb['controller'])} | "
                     f"{_ratio(ca['sim'], cb['sim'])} | {_ratio(ca['manager'], cb['manager'])} | "
                     f"{_ratio(ca.get('recorder'), cb.get('recorder'))} | "
                     f"**{_ratio(after[total_key], before[total_key])}** | | | | |")
    return L


def offline_lines(quick: bool) -> Tuple[List[str], List[Dict[str, Any]]]:
    """The offline paper scenario with the controller obeying the bound stream through its
    arbiter (:func:`offline_bound_stream`): bounds on every state and on delta, each message taken
    0, 1 (the default allowance ``bounds_latency_s``) and 2 periods late."""
    lags = (0, 1) if quick else (0, 1, 2)
    runs = [offline_bound_stream(send_on_delta=on, lag=lag) for lag in lags for on in (False, True)]
    L = ["| velocity_bounds | taken late by | messages / s | worst (controller bound - funnel), whole run | "
         f"after the first {OFFLINE_START_S * 1e3:g} ms | B (s) | C (s) | max qdot / l |",
         "|---|---|---|---|---|---|---|---|"]
    for r in runs:
        L.append(f"| {'on delta' if r['send_on_delta'] else 'every state'} | {r['lag_periods']} period(s) | "
                 f"{r['messages_per_s']:.1f} | {r['worst_excess_rad_s']:+.2e} rad/s at {r['worst_excess_t_s']:.3f} s | "
                 f"{r['worst_excess_after_start_rad_s']:+.2e} rad/s | {fmt(r['t_b_s'], '.3f')} | "
                 f"{fmt(r['t_c_s'], '.3f')} | {max(r['max_velocity_ratio']):.4f} |")
    return L, runs


def run(opts: RunOptions) -> Section:
    """Section 9: CPU of the scenario's nodes during the motion, eight configurations (four, each
    with velocity_bounds on delta and on every state); the offline check of the bound stream."""
    repeats = 1 if opts.quick else 2
    t0 = time.monotonic()
    rows, per_config = measure(CONFIGS, repeats, opts.quick)
    offline, offline_runs = offline_lines(opts.quick)
    s = Section(NUMBER, KEY, TITLE)
    window = (f"a fixed {QUICK_WINDOW_S:g} s from {QUICK_DELAY_S:g} s after the (last) motion started "
              "(`--quick`; the scripts are then interrupted)" if opts.quick else
              f"from the manager's `motion started` (brake released) to its `reached {LAST_WAYPOINT}` line; with "
              f"two robots one common window, from the later robot's start to the first `reached {LAST_WAYPOINT}`")
    s.data = {"repeats": repeats, "window": window, "quick_window_s": QUICK_WINDOW_S if opts.quick else None,
              "clk_tck": CLK_TCK, "runs": rows, "per_config": per_config, "offline_bound_stream": offline_runs,
              "wall_s": time.monotonic() - t0,
              "issue_12_table_pct": {"controller": 41.8, "sim": 33.6, "manager": 22.8, "recorder": 20.5,
                                     "total": 118.7}}
    L = [
        "`launch/paper_scenario.sh` as a user starts it (`config/two_link.yaml`, 1 kHz, every node on the "
        "EventsExecutor, controller `trigger: state`): one robot, and two robots started together in one domain "
        "(`--namespace robot1`, `--namespace robot2`), each with recording (the default: the rosbag2 recorder "
        "node) and with `--no-bag`, each with `velocity_bounds` sent on delta (the default) and on every joint "
        f"state (`{EVERY_STATE[2:]}`: `bounds_send_on_delta: false`, the behaviour before).  Node processes "
        "found by their command line in each script's session; "
        f"window: {window}.  CPU = `/proc/<pid>/stat` utime + stime over the window, % of one core "
        "(2 cores = 200 %); with two robots each cell is the sum of both robots' nodes of that kind.  "
        f"{'Median of ' + str(repeats) + ' runs' if repeats > 1 else 'One run'} per configuration "
        "(configurations interleaved).  **paused**: wall time minus simulated time between the robot's "
        "manager's `motion started` line and its last line of the window (joint states are stamped start + "
        "simulated time), % of that wall time, per robot; **sim log**: the simulator's running total from its last `paused the "
        "simulated world ... in all` warning (throttled, a lower bound).",
        "",
        "| configuration | runs | controller | sim | manager | recorder | total | paused (% of window) | "
        "paused ms (sim log ms) | window wall (s) / C reached at (s) | completed | load avg (1 min) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, _, _, _ in CONFIGS:
        a = per_config[key]
        if not a.get("runs"):
            errs = [r.get("error", "") for r in rows if r["config"] == key]
            L.append(f"| {key} | 0 | error: {errs[0][:300]!r} | | | | | | | | | "
                     f"{[r.get('load_avg_1min') for r in rows if r['config'] == key]} |")
            continue
        c, runs = a["cpu_pct"], a["runs"]
        paused = " / ".join(f"{fmt(p, '.0f')} (log {fmt(q, '.0f')})"
                            for p, q in zip(a["paused_ms"], a["sim_log_paused_ms"]))
        windows = fmt(a["window_s"], ".2f")
        t_last = " / ".join(fmt(t, ".2f") for t in a["t_last_s"])
        done = "- (window only)" if opts.quick else " / ".join(f"{n} of {runs}" for n in a["completed"])
        L.append(
            f"| {key} | {runs} | {_pct(c['controller'])} | {_pct(c['sim'])} | {_pct(c['manager'])} | "
            f"{_pct(c.get('recorder'))} | **{_pct(a['cpu_total_pct'])}** | "
            f"{' / '.join(_pct(x, '.2f') for x in a['paused_pct'])} | {paused} | {windows} / {t_last} | {done} | "
            f"{', '.join(str(x) for x in a['load_avg_1min'])} |")
    one = per_config[CONFIGS[0][0]]
    if one.get("runs"):
        L += ["", f"Where each node's CPU goes by thread ({CONFIGS[0][0]}, medians): the main thread runs the "
              "executor and every Python callback; the others are Fast DDS's (`dds.*`: receive, events, shared "
              "memory) and the executor's own.", "",
              "| node | main thread | other threads | busiest other threads |", "|---|---|---|---|"]
        for n in one["cpu_pct"]:
            busiest = ", ".join(f"{t} {v:.1f} %" for t, v in one["threads_pct"][n].items() if v >= 0.1) or "-"
            L.append(f"| {n} | {_pct(one['main_thread_pct'][n])} | {_pct(one['other_threads_pct'][n])} | "
                     f"{busiest} |")
    L += ["", "Issue 12 measured (default scenario, 6 s window): controller 41.8 %, sim 33.6 %, manager 22.8 %, "
          "recorder 20.5 %, total 118.7 %; the simulated world paused for 14 % of the run."]
    L += ["", "Before and after `velocity_bounds` on delta, from the table above (medians; velocity_bounds per "
          "wall second since the motion started and B, C from the managers' summaries, per robot):", ""]
    L += before_after_lines(per_config)
    L += ["", "The offline paper scenario with the controller obeying the bound stream as its `BoundArbiter` "
          "takes it (`offline_bound_stream`; each message taken when the controller's newest state is 0, 1 or 2 "
          "periods newer than the state it was computed from; the manager's allowance `bounds_latency_s` is 1 "
          "period): the worst excess of the controller's bound over the true funnel at the same state.", ""]
    L += offline
    bad = [f"{r['config']} #{r['repeat'] + 1}: {r['error'][:300]}" for r in rows if "error" in r]
    if bad:
        L += ["", "Runs without a result: " + "; ".join(bad)]
    s.lines = L
    return s
