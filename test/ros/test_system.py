"""Integration tests of the three-node system (real processes, one ROS domain per test)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from typing import Tuple

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from constrained_smc_ros.core import compiled
from rosutil import REPO, NodeProcess, Probe, wait_for
from sim_node.loops.paper import ScenarioConfig, run_scenario
from system_util import (
    all_finite,
    assert_bag_holds_every_state,
    assert_realtime_line,
    bag_joint_states,
    funnel_ratios,
    joint_state_row,
    read_summary,
    script_error_lines,
)

pytestmark = pytest.mark.ros

LAUNCH = REPO / "launch" / "paper_scenario.sh"


@pytest.fixture(scope="module")
def offline_1khz():
    metrics, _ = run_scenario(ScenarioConfig())
    assert metrics["completed"]
    return metrics


def _launch(node_env, tmp_path, *args: str, bag: bool = False) -> NodeProcess:
    tag = "_".join(a.strip("/") for a in args if a.startswith("/"))
    env = dict(node_env)
    env["CSMC_PYTHON"] = sys.executable
    env["CSMC_RUN_DIR"] = str(tmp_path / ("run" + tag))
    rec = [] if bag else ["--no-bag"]
    return NodeProcess("launch" + tag, ["bash", str(LAUNCH), *rec, "--domain-id", env["ROS_DOMAIN_ID"], *args],
                       env, tmp_path)


def _run_launch(node_env, tmp_path, *args: str, bag: bool = False, timeout: float = 90) -> Tuple[int, str]:
    """Run the launch script to its end; its exit status and output."""
    launch = _launch(node_env, tmp_path, *args, bag=bag)
    try:
        rc = launch.wait(timeout=timeout)
    finally:
        launch.stop(signal.SIGINT, timeout=10)
        launch.close()
    return rc, launch.output()


def test_launch_script_completes_the_paper_scenario(node_env, domain_id, tmp_path, offline_1khz):
    probe = Probe(domain_id, fifo_priority=5)  # it reads the 1 kHz stream beside the real-time loop
    try:
        received = probe.collect(JointState, "joint_states", 100, lambda m: (joint_state_row(m), time.monotonic()))
        bounds_wall = probe.collect(Float64MultiArray, "velocity_bounds", 100, lambda m: time.monotonic())
        rc, out = _run_launch(node_env, tmp_path, bag=True)
        assert rc == 0, out[-4000:]
        assert "C: reached at" in out and "completed without bound violation" in out
        # the node runs the compiled loop where this process has it (the same checkout)
        assert ("Algorithm 1 compiled" if compiled.ALGORITHM1 is not None else "Algorithm 1 in its Python") in out
        summary = read_summary(tmp_path / "run" / "summary.json")
        assert summary["reached"].keys() == {"B", "C"}
        with probe.lock:
            rows = [r for r, _ in received]
            walls = [w for _, w in received]
            bounds_received = list(bounds_wall)
        assert len(rows) > 5000, f"only {len(rows)} joint states received"
        _check_bound_rate(rows, walls, bounds_received, summary)
        worst, reached, _ = funnel_ratios(rows)
        assert reached == ["B", "C"]
        assert max(worst) < 1.0, f"max |qdot_j|/l_j = {worst}"
        t_c = summary["reached"]["C"]
        t_off = offline_1khz["t_waypoints"]["C"]
        assert abs(t_c - t_off) <= 0.10 * t_off, f"ROS run {t_c} s vs offline {t_off} s"
        # the lockstep world's real-time factor and time paused (issue 11): simulated time plus
        # the pauses is the wall clock, and the controller's commands never expire in lockstep
        sim = _check_simulator_summary(summary, out, "lockstep")
        assert sim["command_expiries"] == 0 and sim["real_time_factor"] <= 1.0001
        _check_bag(tmp_path / "run" / "bag", tmp_path)
    finally:
        probe.close()


def _check_bound_rate(rows, walls, bounds_received, summary) -> None:
    """velocity_bounds is sent on delta: over the motion (the probe's wall time from the first
    state to the state at C) at most one heartbeat per 20 ms of stamps or of wall time, plus 2 % of
    the states (1 kHz of stamps) for the other reasons.  A bound on every state would be 1000 per
    second of stamps."""
    t0, t_c = summary["t0_stamp_s"], summary["t0_stamp_s"] + summary["reached"]["C"]
    window = [k for k, r in enumerate(rows) if t0 <= r[0] <= t_c]
    w0, w1 = walls[window[0]], walls[window[-1]]
    n = sum(1 for w in bounds_received if w0 <= w <= w1)
    stamps_s, wall_s = t_c - t0, w1 - w0
    print(f"velocity_bounds: {n} messages over {stamps_s:.2f} s of stamps, {wall_s:.2f} s of wall time "
          f"({n / wall_s:.1f} per wall second); manager: {summary['velocity_bounds_sent']}, "
          f"{summary['velocity_bounds_per_s']} per wall second")
    assert 0 < n <= (stamps_s + wall_s) / 0.02 + 0.02 * 1000.0 * stamps_s
    assert summary["velocity_bounds_sent"]["every_state"] == 0


def _check_simulator_summary(summary, out: str, sync: str) -> dict:
    """The summary's simulator part (issue 11): the mode, the real-time factor and the time
    paused, consistent with each other, over the motion; and the script's line of them."""
    sim = summary["simulator"]
    assert sim is not None and sim["sync"] == sync and sim["since"] == "first command", sim
    assert sim["wall_s"] > summary["reached"]["C"] - 0.5  # published every 0.1 s: at most that old
    assert sim["wall_s"] == pytest.approx(sim["sim_s"] + sim["paused_s"], abs=1e-3)
    assert sim["real_time_factor"] == pytest.approx(sim["sim_s"] / sim["wall_s"], abs=1e-3)
    assert sim["paused_s"] == pytest.approx(sim["paused_for_commands_s"] + sim["paused_in_gaps_s"], abs=1e-5)
    line = next(ln for ln in out.splitlines() if ln.startswith("  simulator: "))
    assert f"sync {sync}, real-time factor {sim['real_time_factor']:.4f}, paused {sim['paused_s']:.3f} s" in line
    print(line.strip())
    return sim


def test_launch_script_realtime_with_a_fieldbus_completes_and_reports_the_real_time_factor(node_env, tmp_path):
    """``--sync realtime`` (the world never waits) through the emulated fieldbus (2 ms actuation
    delay, 1 ms jitter), exactly as the README gives it: the scenario completes with every
    recorded joint state under the funnel (eq. 61), the controller's delay compensation on (the
    script turns it on), real-time scheduling where the machine allows it, and the summary
    reports the real-time factor and the time paused."""
    rc, out = _run_launch(node_env, tmp_path, "--sync", "realtime", "--actuation-delay-ms", "2", "--jitter-ms", "1",
                          "--timeout", "140", bag=True, timeout=150)
    assert "stopped: manager finished" in out and "C: reached at" in out, out[-4000:]
    assert "sync realtime; fieldbus: actuation delay 2 ms + jitter 0..1 ms" in out
    # the controller's horizon: 2 ms + 1 ms of the bus + 0.5 ms of transport (--transport-ms)
    assert "controller actuation_delay 0.003500 s, delay compensation on" in out
    assert_realtime_line(out)
    summary = read_summary(tmp_path / "run" / "summary.json")
    assert summary["reached"].keys() == {"B", "C"}
    assert rc == 0 and summary["completed"], out[-4000:]
    # the guarantee, judged from the bag: every joint state the simulator published, replayed
    # against the funnel independently of the manager's own check
    rows = bag_joint_states(tmp_path / "run" / "bag")
    worst, reached, _ = funnel_ratios(rows)
    assert reached == ["B", "C"] and max(worst) < 1.0, f"max |qdot_j|/l_j = {worst} over {len(rows)} states"
    sim = _check_simulator_summary(summary, out, "realtime")
    assert sim["actuation_delay_s"] == 0.002 and sim["actuation_jitter_s"] == 0.001 and sim["sensor_delay_s"] == 0.0
    # realtime never waits for a command; a gap beyond the 1 s cap is the only pause
    assert sim["paused_for_commands_s"] == 0.0 and sim["real_time_factor"] > 0.9
    print(f"realtime: max |qdot_j|/l_j = {worst} ({len(rows)} states in the bag), C at {summary['reached']['C']} s, "
          f"{sim['command_expiries']} command expiries, braked {sim['braked_on_expiry_s']} s")


@pytest.mark.parametrize("args, message", [
    (["--sync", "fast"], "error: --sync must be lockstep or realtime, got 'fast'"),
    (["--actuation-delay-ms", "2ms"], "error: --actuation-delay-ms must be a number of milliseconds >= 0, got '2ms'"),
    (["--jitter-ms", "-0.5"], "error: --jitter-ms must be a number of milliseconds >= 0, got '-0.5'"),
    (["--sensor-delay-ms", "1.2.3"], "error: --sensor-delay-ms must be a number of milliseconds >= 0"),
    (["--sync"], "error: --sync needs a value"),
])
def test_launch_script_fieldbus_argument_errors_exit_2_with_one_line(tmp_path, args, message):
    lines = script_error_lines(LAUNCH, args, tmp_path)
    assert len(lines) == 1 and lines[0].startswith(message), lines


def _check_bag(bag, tmp_path):
    """Issue 5: the run's bag reopens, has the topics and ~rate x duration joint states; the
    plot command draws it and the figure data match the bag."""
    from rosbags.highlevel import AnyReader

    from constrained_smc_ros.analysis import plotting
    from constrained_smc_ros.analysis.bag_reader import read_trace, topic_counts

    counts = topic_counts(bag)
    expected = {"/joint_states", "/joint_reference", "/velocity_bounds", "/effort_controller/commands",
                "/controller_state", "/payload", "/brake", "/manager_status", "/diagnostics"}
    assert expected <= set(counts), sorted(counts)
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        stamps = []
        for c, _, raw in reader.messages(connections=conns):
            st = reader.deserialize(raw, c.msgtype).header.stamp
            stamps.append(st.sec + 1e-9 * st.nanosec)
        conns = [c for c in reader.connections if c.topic == "/effort_controller/commands"]
        commands = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages(connections=conns)]
    # every command the controller sent is two finite torques
    assert len(commands) > 5000 and all(len(c) == 2 and all_finite(c) for c in commands)
    # duration on the run's own clock (the joint-state stamps: simulated time, which pauses with
    # the simulated world when this shared machine does not schedule the nodes)
    duration = stamps[-1] - stamps[0]
    n = counts["/joint_states"]
    print(f"bag: {n} joint states over {duration:.3f} s of stamps ({n / duration:.1f} Hz)")
    # no state lost, none twice: exactly what the simulator says it published
    window = assert_bag_holds_every_state(bag)
    assert window > 0.9 * n, (window, n)
    png = tmp_path / "fig2.png"
    res = subprocess.run([sys.executable, "-m", "constrained_smc_ros.analysis.plot_run", str(bag), "--out", str(png)],
                         capture_output=True, text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 0, res.stderr[-2000:]
    assert png.stat().st_size > 10_000
    trace = read_trace(bag)
    data = plotting.fig2_data(trace)
    q1 = [q[0] for q in trace.q]
    assert len(data["q1_deg"]) == len(q1) > 5000
    assert max(abs(a - math.degrees(b)) for a, b in zip(data["q1_deg"], q1)) < 1e-9
    assert set(trace.t_waypoints) == {"B", "C"}


def test_two_namespaces_in_one_domain_complete_without_crosstalk(node_env, domain_id, tmp_path):
    probe = Probe(domain_id)
    launched = []
    try:
        a = _launch(node_env, tmp_path, "--namespace", "/robot1", bag=True)
        launched.append(a)
        b = _launch(node_env, tmp_path, "--namespace", "/robot2", bag=True)
        launched.append(b)
        node = probe.node

        def graph_complete() -> bool:  # the probe discovers endpoints one by one: wait for all of them
            return all(node.count_publishers(f"/{ns}/{topic}") >= 1 for ns in ("robot1", "robot2")
                       for topic in ("effort_controller/commands", "joint_states", "velocity_bounds")) and all(
                node.count_subscribers(f"/{ns}/effort_controller/commands") >= 2 for ns in ("robot1", "robot2"))

        wait_for(graph_complete, 30, "both systems in the graph", procs=[a, b])
        # Each topic of one robot has exactly that robot's endpoints: no crosstalk (the commands'
        # subscribers are its simulator and its recorder).
        for ns in ("robot1", "robot2"):
            assert node.count_publishers(f"/{ns}/effort_controller/commands") == 1
            assert node.count_subscribers(f"/{ns}/effort_controller/commands") == 2
            assert node.count_publishers(f"/{ns}/joint_states") == 1
            assert node.count_publishers(f"/{ns}/velocity_bounds") == 1
        for topic in ("/effort_controller/commands", "/joint_states", "/velocity_bounds"):
            assert node.count_publishers(topic) == 0 and node.count_subscribers(topic) == 0
        rcs = {"robot1": a.wait(timeout=120), "robot2": b.wait(timeout=120)}
        for ns, proc in (("robot1", a), ("robot2", b)):
            summary = read_summary(tmp_path / f"run{ns}" / "summary.json")
            assert rcs[ns] == 0 and summary["completed"], proc.output()[-3000:]
            assert summary["state"] == "done" and set(summary["reached"]) == {"B", "C"}, proc.output()[-3000:]
            assert "[manager] [INFO]" in proc.output() and f"{ns}.waypoint_manager" in proc.output()
            # the bound of each system, from every joint state its recorder wrote
            bag = tmp_path / f"run{ns}" / "bag"
            assert_bag_holds_every_state(bag, ns=f"/{ns}")  # none lost: the replay below sees the run
            rows = bag_joint_states(bag, f"/{ns}/joint_states")
            worst, reached, _ = funnel_ratios(rows)
            assert len(rows) > 5000 and reached == ["B", "C"], (len(rows), reached)
            assert max(worst) < 1.0, f"{ns}: max |qdot_j|/l_j = {worst}"
            print(f"{ns}: reached {summary['reached']}, max |qdot_j|/l_j = {worst} over {len(rows)} states")
    finally:
        for p in launched:
            p.stop(signal.SIGINT, timeout=10)
            p.close()
        probe.close()
