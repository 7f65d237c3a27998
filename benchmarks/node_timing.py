"""Helper processes of benchmarks/run.py sections 3, 3b and 4 (ROS node loop timing, latency).

Not imported by run.py or its section modules (which stay free of rclpy so that the process pool
can fork safely): ``benchmarks.common.run_helpers`` starts this file as separate processes, in
their own ROS domain, and reads the JSON each one writes.

``controller``: the real :class:`constrained_smc_ros.ros.controller_node.ConstrainedSmcController`,
subclassed only to timestamp (no change to what a tick computes or publishes):

* ``_tick`` is wrapped: start time of each tick (``perf_counter_ns`` for the loop periods,
  ``time_ns`` for the cross-process latency), the stamp of the joint state the tick used.
* the command publisher is wrapped: ``time_ns`` just before ``publish`` and the torque pair
  (exact float64 values, matched against what the probe receives).
* ``_on_state`` is wrapped: ``time_ns`` at callback entry and the message's stamp.
* ``--trigger state``: the state-triggered variant. The 1 kHz timer is cancelled and every
  accepted joint state runs the same ``_tick`` right away in its callback.

It spins with the executor asked for (``single``: SingleThreadedExecutor, ``events``:
rclpy.experimental.EventsExecutor, both ``spin_once(timeout_sec=0.1)`` loops as
``spin.run_node``), waits until it is actually controlling (state and reference received,
commands going out), warms up, then records for ``--duration`` seconds. CPU: its own
``time.process_time`` over the window (all threads) and ``/proc/<pid>/stat`` utime + stime of
the ``--peer-pids`` (simulator, manager) over the same window.

``--wait-subscribers TOPIC=N ...`` (section 3b): the controller also waits until each TOPIC has at
least N subscriptions in the graph (e.g. a recorder's) before it warms up and records; the JSON
carries ``window_wall_ns`` = ``time_ns`` at the start and end of the recording window.

``sim`` (section 3b): the real :class:`sim_node.ros.two_link_sim_node.TwoLinkSimNode` under
``spin.run_node``, subclassed only to log ``time_ns`` and the header stamp of every
``joint_states`` it publishes; runs until SIGINT/SIGTERM, then writes that log.

``probe``: a node publishing ``joint_states`` with wall-clock stamps (``time.time_ns()`` taken
right before ``publish``) and distinct positions, a latched ``joint_reference``, and recording
the arrival time of every ``effort_controller/commands`` message.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from array import array
from typing import Any, Dict, List, Optional

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from benchmarks.proc_cpu import proc_cpu_s  # noqa: E402


def _executor(kind: str):
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def _spin_until(executor, predicate, timeout_s: float) -> bool:
    import rclpy

    t_end = time.monotonic() + timeout_s
    while rclpy.ok() and time.monotonic() < t_end:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.1)
    return predicate()


# ----------------------------------------------------------------------------- controller


def run_controller(args: argparse.Namespace) -> Dict[str, Any]:
    import rclpy

    from constrained_smc_ros.formats.cdr import header_stamp
    from constrained_smc_ros.ros.controller_node import ConstrainedSmcController

    cap = int(args.duration * 1000 * 1.5) + 20000

    class TimedPublisher:
        """Wraps the command publisher: time just before ``publish``, torque pair."""

        def __init__(self, pub, rec) -> None:
            self._pub = pub
            self._rec = rec

        def publish(self, msg) -> None:
            self._rec.on_publish(msg)
            self._pub.publish(msg)

        def __getattr__(self, name: str) -> Any:
            return getattr(self._pub, name)

    class Instrumented(ConstrainedSmcController):
        def __init__(self) -> None:
            self.recording = False
            self.n_pub = 0
            self.tick_pc = array("q")      # perf_counter_ns at tick start (loop periods)
            self.tick_wall = array("q")    # time_ns at tick start
            self.tick_stamp = array("q")   # stamp (ns) of the state the tick used, -1 none
            self.pub_wall = array("q")     # time_ns before publish, -1 if the tick published nothing
            self.pub_tau: List[Any] = []
            self.cb_stamp = array("q")     # stamp (ns) of each joint_states callback
            self.cb_wall = array("q")      # time_ns at its entry
            self._pub_pending = -1
            self._tau_pending = None
            self.state_ns = -1             # exact stamp (ns) of the newest accepted state
            super().__init__()

        def on_configure(self, state):
            ret = super().on_configure(state)
            if getattr(self, "_cmd_pub", None) is not None and not isinstance(self._cmd_pub, TimedPublisher):
                self._cmd_pub = TimedPublisher(self._cmd_pub, self)
            return ret

        def on_activate(self, state):
            ret = super().on_activate(state)
            if args.trigger == "state":
                self._timer.cancel()
            return ret

        def on_publish(self, msg) -> None:
            self.n_pub += 1
            self._pub_pending = time.time_ns()
            self._tau_pending = tuple(msg.data)

        def _on_state(self, msg) -> None:  # msg: the serialized JointState (a raw subscription)
            sec, nanosec = header_stamp(msg)
            stamp_ns = sec * 1_000_000_000 + nanosec
            if self.recording:
                self.cb_wall.append(time.time_ns())
                self.cb_stamp.append(stamp_ns)
            t_before = self._t_state
            super()._on_state(msg)
            if self._t_state != t_before:  # accepted: the state the next tick will use
                self.state_ns = stamp_ns
                if args.trigger == "state":
                    self._tick()

        def _tick(self) -> None:
            if not self.recording:
                super()._tick()
                return
            pc = time.perf_counter_ns()
            wall = time.time_ns()
            self._pub_pending = -1
            super()._tick()
            if len(self.tick_pc) < cap:
                self.tick_pc.append(pc)
                self.tick_wall.append(wall)
                self.tick_stamp.append(self.state_ns)
                self.pub_wall.append(self._pub_pending)
                self.pub_tau.append(self._tau_pending if self._pub_pending >= 0 else None)

    rclpy.init(args=["--ros-args"] + [a for f in args.params_file for a in ("--params-file", f)]
               # the node's own trigger is forced to 'timer': the state-triggered variant is made
               # here (timer cancelled, the same _tick run from the joint_states callback)
               + ["-p", f"executor:={args.executor}", "-p", "trigger:=timer", "--disable-external-lib-logs"],
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = Instrumented()
    ex = _executor(args.executor)
    ex.add_node(node)
    out: Dict[str, Any] = {"executor": args.executor, "trigger": args.trigger}
    try:
        waits = []
        for spec in args.wait_subscribers:
            topic, n = spec.rsplit("=", 1)
            waits.append((node.resolve_topic_name(topic), int(n)))

        def subscribed() -> bool:
            return all(node.count_subscribers(t) >= n for t, n in waits)

        ok = _spin_until(ex, lambda: node._inp.q is not None and node._inp.w is not None and node.n_pub > 10
                         and subscribed(), args.wait_timeout)
        out["controlling"] = ok
        if not ok:
            out["error"] = (f"no state/reference/commands within {args.wait_timeout} s" if subscribed() else
                            f"subscribers {[(t, node.count_subscribers(t)) for t, _ in waits]} < {waits} "
                            f"after {args.wait_timeout} s")
            return out
        if args.ready_file:
            open(args.ready_file, "w").close()
        t_end = time.monotonic() + args.warmup
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        q0 = node._inp.q
        peers0 = {p: proc_cpu_s(p) for p in args.peer_pids}
        n_pub0 = node.n_pub
        c0 = time.process_time()
        w0 = time.perf_counter()
        wall0_ns = time.time_ns()
        node.recording = True
        t_end = time.monotonic() + args.duration
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        node.recording = False
        wall1_ns = time.time_ns()
        wall = time.perf_counter() - w0
        cpu = time.process_time() - c0
        peers1 = {p: proc_cpu_s(p) for p in args.peer_pids}
        out.update(
            {
                "window_s": wall,
                "cpu_s": cpu,
                "window_wall_ns": [wall0_ns, wall1_ns],
                "q_start": list(q0),
                "q_end": list(node._inp.q),
                "commands_published": node.n_pub - n_pub0,
                "peer_cpu_s": {
                    str(p): (peers1[p] - peers0[p]) if peers0[p] is not None and peers1[p] is not None else None
                    for p in args.peer_pids
                },
                "tick_pc_ns": list(node.tick_pc),
                "tick_wall_ns": list(node.tick_wall),
                "tick_stamp_ns": list(node.tick_stamp),
                "pub_wall_ns": list(node.pub_wall),
                "pub_tau": node.pub_tau,
                "cb_wall_ns": list(node.cb_wall),
                "cb_stamp_ns": list(node.cb_stamp),
                "stale": bool(node._watchdog.stale),
                "rejected": dict(node.rejected),
            }
        )
        return out
    finally:
        try:
            ex.shutdown(timeout_sec=0.5)
        except Exception:
            pass
        node.destroy_node()
        rclpy.try_shutdown()


# ----------------------------------------------------------------------------- sim


def run_sim(args: argparse.Namespace) -> Dict[str, Any]:
    from constrained_smc_ros.ros.spin import run_node
    from sim_node.ros.two_link_sim_node import TwoLinkSimNode

    pub_wall = array("q")  # time_ns just before each joint_states publish
    pub_stamp = array("q")  # its header stamp (ns)

    class LoggedPublisher:
        def __init__(self, pub) -> None:
            self._pub = pub

        def publish(self, msg) -> None:
            pub_wall.append(time.time_ns())
            pub_stamp.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            self._pub.publish(msg)

        def __getattr__(self, name: str) -> Any:
            return getattr(self._pub, name)

    class LoggedSim(TwoLinkSimNode):
        def __init__(self) -> None:
            super().__init__()
            self._pub = LoggedPublisher(self._pub)

    ros_args = (
        ["--ros-args"]
        + [a for f in args.params_file for a in ("--params-file", f)]
        + ["-p", f"executor:={args.executor}", "--disable-external-lib-logs"]
    )
    code = run_node(LoggedSim, ["node_timing_sim"] + ros_args)
    out: Dict[str, Any] = {
        "executor": args.executor,
        "exit_code": code,
        "pub_wall_ns": list(pub_wall),
        "pub_stamp_ns": list(pub_stamp),
    }
    if code != 0:
        out["error"] = f"sim exited with {code}"
    return out


# ----------------------------------------------------------------------------- probe


def run_probe(args: argparse.Namespace) -> Dict[str, Any]:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from constrained_smc_ros.core.paper import PAPER_WAYPOINTS
    from constrained_smc_ros.core.sequencers import make_waypoints
    from constrained_smc_ros.models.two_link_equations import TwoLinkParams
    from constrained_smc_ros.ros.qos import QOS_COMMAND, QOS_LATCHED, QOS_STREAM

    wps = make_waypoints(PAPER_WAYPOINTS, TwoLinkParams())
    q_a, q_b = wps[0].q, wps[1].q
    rclpy.init(
        args=["--ros-args", "--disable-external-lib-logs"], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO
    )
    node = Node("latency_probe")
    ex = _executor(args.executor)
    ex.add_node(node)
    state_pub = node.create_publisher(JointState, "joint_states", QOS_STREAM)
    ref_pub = node.create_publisher(JointState, "joint_reference", QOS_LATCHED)
    rec = {"on": False}
    recv_wall = array("q")
    recv_tau: List[Any] = []
    sent_stamp = array("q")

    def on_cmd(msg) -> None:
        if rec["on"]:
            recv_wall.append(time.time_ns())
            recv_tau.append((msg.data[0], msg.data[1]))

    cmd_sub = node.create_subscription(Float64MultiArray, "effort_controller/commands", on_cmd, QOS_COMMAND)
    ref = JointState()
    ref.name = ["joint1", "joint2"]
    ref.header.stamp = node.get_clock().now().to_msg()
    ref.position = list(q_b)
    ref_pub.publish(ref)
    js = JointState()
    js.name = ["joint1", "joint2"]
    seq = {"k": 0}

    def publish_state() -> None:
        k = seq["k"]
        seq["k"] = k + 1
        # distinct values: a slow sweep around WP-A (rad), velocities of that sweep (rad/s)
        s = math.sin(1e-3 * k)
        js.position = [q_a[0] + 0.05 * s, q_a[1] - 0.05 * s]
        js.velocity = [0.05 * math.cos(1e-3 * k), -0.05 * math.cos(1e-3 * k)]
        js.effort = [float(k), 0.0]
        t = time.time_ns()
        js.header.stamp.sec = t // 1_000_000_000
        js.header.stamp.nanosec = t % 1_000_000_000
        state_pub.publish(js)
        if rec["on"]:
            sent_stamp.append(t)

    node.create_timer(args.period, publish_state)
    out: Dict[str, Any] = {"executor": args.executor, "period_s": args.period}
    try:
        ok = _spin_until(
            ex,
            lambda: (
                cmd_sub.get_publisher_count() > 0
                and state_pub.get_subscription_count() > 0
                and (args.ready_file is None or os.path.exists(args.ready_file))
            ),
            args.wait_timeout,
        )
        out["matched"] = ok
        if not ok:
            out["error"] = "controller not matched / not controlling"
            return out
        t_end = time.monotonic() + args.warmup
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        rec["on"] = True
        t_end = time.monotonic() + args.duration
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        rec["on"] = False
        # keep publishing a little so the controller's window ends before ours stops feeding it
        t_end = time.monotonic() + args.tail
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        out.update({"recv_wall_ns": list(recv_wall), "recv_tau": recv_tau, "sent_stamp_ns": list(sent_stamp)})
        return out
    finally:
        try:
            ex.shutdown(timeout_sec=0.5)
        except Exception:
            pass
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("role", choices=("controller", "probe", "sim"))
    ap.add_argument("--executor", choices=("single", "events"), default="events")
    ap.add_argument("--trigger", choices=("timer", "state"), default="timer")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--warmup", type=float, default=0.5)
    ap.add_argument("--tail", type=float, default=0.5)
    ap.add_argument("--wait-timeout", type=float, default=30.0)
    ap.add_argument("--period", type=float, default=1e-3, help="probe: joint_states period (s)")
    ap.add_argument("--peer-pids", type=int, nargs="*", default=[])
    ap.add_argument("--params-file", action="append", default=[], help="ROS parameter file (repeatable)")
    ap.add_argument("--ready-file", default=None)
    ap.add_argument(
        "--wait-subscribers",
        nargs="*",
        default=[],
        metavar="TOPIC=N",
        help="controller: also wait until TOPIC has >= N subscriptions",
    )
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    res = {"controller": run_controller, "probe": run_probe, "sim": run_sim}[args.role](args)
    tmp = args.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(res, f)
    os.replace(tmp, args.out)
    return 0 if "error" not in res else 1


if __name__ == "__main__":
    sys.exit(main())
