"""Bound publishers in processes of their own and readers of what the controller did with them."""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import List

from rclpy.qos import DurabilityPolicy, QoSProfile

from rosutil import REPO, NodeProcess, Probe, wait_for

CONTROLLER = "constrained_smc_ros.ros.controller_node"
SIM = "sim_node.ros.two_link_sim_node"
FALLBACK = 0.2  # fallback_velocity_bound of config/two_link.yaml (rad/s)
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def bound_publisher(name: str, env, log_dir: Path, topic: str, profile: str, *data: str,
                    now: bool = False) -> NodeProcess:
    """``test/support/bound_publisher.py`` in its own process: publishes the next ``data`` on each
    :func:`publish_next` (the first at once if ``now``).  Best effort (``sensor``) is a 20 Hz
    stream, as such data is sent: one best-effort sample can be lost for good (it is when it
    goes out before the reader has matched the writer)."""
    argv = [sys.executable, str(REPO / "test" / "support" / "bound_publisher.py"), topic, profile, *data]
    if now:
        argv.append("--now")
    if profile == "sensor":
        argv += ["--repeat-hz", "20"]
    return NodeProcess(name, argv, env, log_dir)


def wait_output(proc: NodeProcess, text: str, timeout: float = 30.0, procs=()) -> None:
    wait_for(lambda: text in proc.output(), timeout, f"{proc.name}: {text}", procs=[proc, *procs])


def publish_next(proc: NodeProcess, k: int, procs=()) -> None:
    """Make the publisher send its k-th message (1-based) and wait until it has."""
    proc.send(signal.SIGUSR1)
    wait_output(proc, f"published {k}", 10.0, procs)


def newest_stamp(probe: Probe, rows: List) -> float:
    with probe.lock:
        return rows[-1][0]


def rows_after(probe: Probe, rows: List, t0: float, t1: float = float("inf")) -> List:
    with probe.lock:
        return [r for r in rows if t0 <= r[0] <= t1]


def first_command_line(ctrl: NodeProcess) -> str:
    lines = [ln for ln in ctrl.output().splitlines() if "first command: bounds" in ln]
    assert lines, ctrl.output()[-2000:]
    return lines[0]
