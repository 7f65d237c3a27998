"""Real-time scheduling (launch scripts' ``--rt``): the guard against a FIFO controller that
cannot keep up.  The kernel throttles real-time processes (``sched_rt_runtime_us`` of every
``sched_rt_period_us``), so a normal process on the same core still runs; the launch scripts
grant FIFO only where that throttling is on.  Real node processes, one domain per test."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from controller_harness import CONTROLLER, Robot, close_all
from rosutil import NodeProcess, wait_for

pytestmark = pytest.mark.ros

HEARTBEAT = """
import sys, time
t_end = time.monotonic() + float(sys.argv[1])
n = 0
while time.monotonic() < t_end:
    time.sleep(0.01)
    n += 1
print(n)
"""


def _why_no_fifo() -> str | None:
    runtime = Path("/proc/sys/kernel/sched_rt_runtime_us")
    if not runtime.exists() or runtime.read_text().strip() == "-1":
        return "the kernel does not throttle real-time processes"
    if subprocess.run(["chrt", "-f", "10", "true"], capture_output=True).returncode != 0:
        return "SCHED_FIFO is not permitted here (root, CAP_SYS_NICE or RLIMIT_RTPRIO)"
    return None


WHY_NOT = _why_no_fifo()


def _cpu_s(pid: int) -> float:
    """User + system CPU time of a process (s), from /proc/PID/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(WHY_NOT is not None, reason=f"real-time scheduling: {WHY_NOT}")
def test_a_fifo_controller_that_cannot_keep_up_does_not_freeze_a_process_on_its_core(
        node_env, domain_id, tmp_path):
    """The controller at SCHED_FIFO 10 on core 0 with a 20 kHz timer (it cannot keep up: it uses
    its core whole), and a normal process on core 0 that wakes every 10 ms: the normal process
    still runs.  Without the kernel's throttling it would get no time at all."""
    robot = Robot(domain_id)
    ctrl = NodeProcess.module("controller", CONTROLLER, node_env, tmp_path,
                              ["-p", "rate_hz:=20000.0", "-p", "state_timeout:=1.0", "-p", "trigger:=timer",
                               "-p", "robustness_check:=warn"],
                              prefix=["taskset", "-c", "0", "chrt", "-f", "10"])
    try:
        wait_for(lambda: len(robot.cmds()) >= 100, 30, "commands from the FIFO controller", procs=[ctrl])
        assert os.sched_getscheduler(ctrl.proc.pid) == os.SCHED_FIFO
        window_s = 3.0
        cpu0, t0 = _cpu_s(ctrl.proc.pid), time.monotonic()
        beat = subprocess.run(["taskset", "-c", "0", sys.executable, "-c", HEARTBEAT, str(window_s)],
                              capture_output=True, text=True, timeout=60)
        busy = (_cpu_s(ctrl.proc.pid) - cpu0) / (time.monotonic() - t0)
        assert beat.returncode == 0, beat.stderr
        wakeups = int(beat.stdout.strip())
        print(f"FIFO controller {busy:.2f} of its core; the normal process woke {wakeups} times in {window_s} s "
              f"({wakeups / (window_s / 0.01):.0%} of an idle core's wake-ups)")
        assert busy > 0.8, f"the controller used {busy:.2f} of its core: it kept up, the test shows nothing"
        assert wakeups >= 10, f"the normal process woke {wakeups} times in {window_s} s beside the FIFO controller"
        assert ctrl.proc.poll() is None
    finally:
        close_all(robot, ctrl)
