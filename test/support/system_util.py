"""Starting the three-node system and judging a run from what a probe node received."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from constrained_smc_ros.core.funnel import funnel_bound
from constrained_smc_ros.core.paper import PAPER_WAYPOINTS
from constrained_smc_ros.core.sequencers import WaypointSequencer, make_waypoints
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from rosutil import REPO, NodeProcess

MODEL = TwoLinkParams()
WAYPOINTS = make_waypoints(PAPER_WAYPOINTS, MODEL)


def start_system(env: Dict[str, str], log_dir: Path, ns: str = "", summary: Optional[Path] = None,
                 controller_args: Sequence[str] = (), sim_args: Sequence[str] = (),
                 manager_args: Sequence[str] = (), manager: bool = True,
                 before_manager: Optional[Callable[[List[NodeProcess]], None]] = None) -> Dict[str, NodeProcess]:
    """Simulator, controller and (optionally) manager as separate processes.  The manager, whose
    first set-point starts the motion, comes last, after ``before_manager(procs)`` returned
    (e.g. a probe waiting until it receives the joint states: discovery can take seconds)."""
    remap = ["-r", f"__ns:={ns}"] if ns else []
    tag = ns.strip("/").replace("/", "_")
    procs = {
        "sim": NodeProcess.module(f"sim{tag}", "sim_node.ros.two_link_sim_node", env, log_dir, remap + list(sim_args)),
        "controller": NodeProcess.module(f"controller{tag}", "constrained_smc_ros.ros.controller_node", env, log_dir,
                                         remap + list(controller_args)),
    }
    if before_manager is not None:
        try:
            before_manager(list(procs.values()))
        except BaseException:
            for p in procs.values():
                p.close()
            raise
    if manager:
        margs = remap + list(manager_args)
        if summary is not None:
            margs += ["-p", f"summary_path:={summary}"]
        procs["manager"] = NodeProcess.module(
            f"manager{tag}", "constrained_smc_ros.ros.manager_node", env, log_dir, margs
        )
    return procs


def joint_state_row(msg) -> Tuple[float, float, float, float, float, Tuple[float, ...]]:
    """(stamp s, q1, q2, qd1, qd2, effort) of a JointState in joint1, joint2 order."""
    i = [list(msg.name).index(j) for j in ("joint1", "joint2")]
    stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    return (stamp, msg.position[i[0]], msg.position[i[1]], msg.velocity[i[0]], msg.velocity[i[1]], tuple(msg.effort))


def funnel_ratios(rows: Sequence[Tuple]) -> Tuple[List[float], List[str], List[Tuple[float, float]]]:
    """Independent check of a run: replay the waypoint switching on the received joint states
    and return max |qdot_j| / l_j per joint (eq. 61, active waypoint), the waypoints reached, and
    per row the ratio pair."""
    seq = WaypointSequencer(WAYPOINTS, MODEL)
    worst = [0.0, 0.0]
    per_row = []
    for stamp, q1, q2, v1, v2, _ in rows:
        if seq.done:
            break
        target = seq.target.q
        r = (abs(v1) / funnel_bound(target[0], q1), abs(v2) / funnel_bound(target[1], q2))
        per_row.append(r)
        worst = [max(worst[0], r[0]), max(worst[1], r[1])]
        seq.update(stamp, (q1, q2))
    return worst, [n for n, _ in seq.reached], per_row


def bag_joint_states(bag: Path, topic: str = "/joint_states") -> List[Tuple]:
    """Every joint state of a bag as :func:`joint_state_row` rows, in recording order."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [joint_state_row(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(connections=conns)]


def assert_bag_holds_every_state(bag: Path, ns: str = "") -> int:
    """Between the simulator's first status after the bag's first joint state and its last
    status, the bag holds exactly the joint states the simulator says it published
    (``joint_states_published``, up to ``last_joint_state_stamp_ns``), and a stamp twice exactly
    as often as it says it sent a paused world's state again (``joint_states_republished``).
    Returns the number of joint states in that window."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic == f"{ns}/joint_states"]
        stamps = []
        for c, _, raw in reader.messages(connections=conns):
            st = reader.deserialize(raw, c.msgtype).header.stamp
            stamps.append(st.sec * 1_000_000_000 + st.nanosec)
        conns = [c for c in reader.connections if c.topic == f"{ns}/sim_status"]
        statuses = [json.loads(reader.deserialize(raw, c.msgtype).data)
                    for c, _, raw in reader.messages(connections=conns)]
    assert stamps, "no joint state in the bag"
    marks = [(s["joint_states_published"], s.get("joint_states_republished", 0), s["last_joint_state_stamp_ns"])
             for s in statuses
             if s.get("last_joint_state_stamp_ns") is not None and s["last_joint_state_stamp_ns"] >= stamps[0]]
    assert len(marks) >= 2, f"{len(marks)} simulator statuses after the bag's first state"
    (n_a, r_a, s_a), (n_b, r_b, s_b) = marks[0], marks[-1]
    window = [t for t in stamps if s_a < t <= s_b]
    twice = len(window) - len(set(window))
    assert len(window) == n_b - n_a, (
        f"the simulator published {n_b - n_a} states between its statuses, the bag holds {len(window)}")
    assert twice == r_b - r_a, f"{twice} duplicate stamps; the simulator sent {r_b - r_a} states again"
    return len(window)


def fifo_allowed() -> bool:
    """Whether the launch scripts' ``--rt auto`` grants SCHED_FIFO here (their own test)."""
    runtime = Path("/proc/sys/kernel/sched_rt_runtime_us")
    if not runtime.exists() or runtime.read_text().strip() == "-1":
        return False
    return subprocess.run(["chrt", "-f", "10", "true"], capture_output=True).returncode == 0


def assert_realtime_line(out: str) -> None:
    """The run's real-time line says what the machine allows."""
    if fifo_allowed():
        assert "real-time: controller, simulator and manager at SCHED_FIFO priority 10, recorder 5" in out, out[:2000]
    else:
        assert "real-time: off: " in out, out[:2000]


def read_summary(path: Path) -> Dict[str, object]:
    return json.loads(Path(path).read_text())


def all_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


def script_error_lines(script: Path, args: Sequence[str], tmp_path: Path) -> List[str]:
    """Run a launch script that must refuse ``args``: assert exit 2, nothing on stdout and no
    run folder (nothing started); return its stderr lines."""
    env = {
        "PATH": "/usr/bin:/bin",
        "CSMC_PYTHON": sys.executable,
        "PYTHONPATH": str(REPO),
        "CSMC_RUN_DIR": str(tmp_path / "run"),
        "HOME": str(tmp_path),
    }
    res = subprocess.run(["bash", str(script), *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stdout == "", (res.returncode, res.stdout, res.stderr)
    assert not (tmp_path / "run").exists()
    return res.stderr.splitlines()
