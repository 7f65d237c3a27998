"""A controller process against a probe node that plays the robot: the tests' common harness."""

from __future__ import annotations

import math
import re
import signal
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from rosutil import NodeProcess, Probe, wait_for

CONTROLLER = "constrained_smc_ros.ros.controller_node"
SIM = "sim_node.ros.two_link_sim_node"
MODEL = TwoLinkParams()
PI = math.pi
#: a probe publisher that keeps 10 samples for a late or slow reader (compatible with latched readers)
QOS_LATCHED_10 = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
Q = (0.3, -0.5)
QD = (0.05, 0.05)
W = (0.31, -0.49)
OK, WARN, ERROR = 0, 1, 2


# -- helpers -------------------------------------------------------------------------------------
def expected_tau(q=Q, qd=QD, w=W, bound: float = PI, smc: Optional[SmcParams] = None,
                 effort_limits=None) -> Tuple[float, float]:
    """What the controller must command for a constant state under a constant symmetric bound."""
    ctrl = ConstrainedController(smc or SmcParams(**DEFAULT_EPS), TwoLinkModel(MODEL), PAPER_MARGIN_RAD_S,
                                 effort_limits_nm=effort_limits)
    return tuple(ctrl.step(q, qd, w, [bound, bound], [bound, bound], [0.0, 0.0], [0.0, 0.0]))


def start_controller(node_env, tmp_path: Path, *params: str, name: str = "controller",
                     rate_hz: float = 250.0, state_timeout: float = 1.0) -> NodeProcess:
    """The controller from the config file, slower than 1 kHz to spare the 2 cores, with a
    state timeout long enough that a scheduling hiccup of the probe is not a lost robot, and
    stepping on its own timer (these tests feed states from the probe at 100 Hz).  At 250 Hz the
    paper's k_r T exceeds the margin, so the start-up check only warns (these tests check I/O)."""
    args: List[str] = ["-p", f"rate_hz:={rate_hz}", "-p", f"state_timeout:={state_timeout}",
                       "-p", "trigger:=timer", "-p", "robustness_check:=warn"]
    for p in params:
        args += ["-p", p]
    return NodeProcess.module(name, CONTROLLER, node_env, tmp_path, args)


def stamp_now(msg, offset_s: float = 0.0) -> None:
    ns = time.time_ns() + int(offset_s * 1e9)
    msg.header.stamp.sec = ns // 1_000_000_000
    msg.header.stamp.nanosec = ns % 1_000_000_000


def joint_state(q, qd, names=("joint1", "joint2"), offset_s: float = 0.0) -> JointState:
    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in q]
    msg.velocity = [float(v) for v in qd]
    stamp_now(msg, offset_s)
    return msg


class Robot:
    """The probe as the robot: joint states at ``rate_hz`` from a timer, the reference latched,
    and collectors (receive time, value) for commands, controller_state and diagnostics."""

    def __init__(self, domain_id: int, q=Q, qd=QD, w=W, rate_hz: float = 100.0, feed: bool = True,
                 clear_bounds: bool = True, names: Sequence[str] = ("joint1", "joint2")) -> None:
        self.probe = Probe(domain_id)
        node = self.probe.node
        self.q, self.qd, self.feeding, self.names = q, qd, feed, tuple(names)
        self.offset_s = 0.0  # stamp of each state: now + offset_s (s)
        self.state_pub = node.create_publisher(JointState, "joint_states", 10)
        self.bad_state_pub = node.create_publisher(JointState, "joint_states", 10)
        self.ref_pub = node.create_publisher(JointState, "joint_reference", QOS_LATCHED_10)
        self.override_pub = node.create_publisher(Float64MultiArray, "velocity_bounds_override", QOS_LATCHED_10)
        self.bounds_pub = node.create_publisher(Float64MultiArray, "velocity_bounds", QOS_LATCHED_10)
        if clear_bounds:
            # a bound topic with a publisher is waited for (its fallback) until it speaks: this
            # robot says "no bound" on both, latched, so the law runs on the ceiling max_velocity
            self.override_pub.publish(Float64MultiArray(data=[]))
            self.bounds_pub.publish(Float64MultiArray(data=[]))
        stamped = lambda m: (time.monotonic(), m)  # noqa: E731
        self.commands = self.probe.collect(Float64MultiArray, "effort_controller/commands", 100,
                                           lambda m: (time.monotonic(), tuple(m.data)))
        self.states = self.probe.collect(Float64MultiArray, "controller_state", 100,
                                         lambda m: (time.monotonic(), tuple(m.data)))
        self.diags = self.probe.collect(DiagnosticArray, "/diagnostics", 10, stamped)
        if w is not None:
            self.publish_reference(w, self.names[:len(w)])
        node.create_timer(1.0 / rate_hz, self._feed)

    def _feed(self) -> None:
        if self.feeding:
            self.state_pub.publish(joint_state(self.q, self.qd, self.names, self.offset_s))

    def publish_reference(self, w, names=("joint1", "joint2"), offset_s: float = 0.0) -> None:
        msg = JointState()
        msg.name = list(names)
        msg.position = [float(v) for v in w]
        stamp_now(msg, offset_s)
        self.ref_pub.publish(msg)

    def cmds(self, since: float = -math.inf) -> List[Tuple[float, ...]]:
        with self.probe.lock:
            return [c for t, c in self.commands if t >= since]

    def ctrl_states(self, since: float = -math.inf) -> List[Tuple[float, ...]]:
        with self.probe.lock:
            return [s for t, s in self.states if t >= since]

    def diag(self, since: float = -math.inf) -> List[Tuple[int, str, Dict[str, str]]]:
        """(level, message, key -> value) of the controller's statuses received since ``since``."""
        with self.probe.lock:
            arrays = [(t, m) for t, m in self.diags if t >= since]
        out = []
        for _, m in arrays:
            for s in m.status:
                if "constrained SMC" in s.name:
                    out.append((s.level[0] if isinstance(s.level, bytes) else int(s.level), s.message,
                                {kv.key: kv.value for kv in s.values}))
        return out

    def close(self) -> None:
        self.probe.close()


def close_all(robot: Optional[Robot], *procs: NodeProcess) -> None:
    for p in procs:
        if p is not None:
            p.stop(signal.SIGINT)
            p.close()
    if robot is not None:
        robot.close()


def assert_close(a: Sequence[float], b: Sequence[float], tol: float = 1e-9) -> None:
    assert len(a) == len(b) and all(abs(x - y) <= tol * max(1.0, abs(y)) for x, y in zip(a, b)), (a, b)


def all_finite_commands(cmds: Sequence[Tuple[float, ...]]) -> bool:
    return all(len(c) == 2 and all(math.isfinite(v) for v in c) for c in cmds)


def wait_diag(robot: Robot, pred, timeout: float, what: str, procs=(), since: float = -math.inf):
    """Wait for a controller status satisfying ``pred(level, message, values)``; return it."""
    found = []

    def check() -> bool:
        for d in robot.diag(since):
            if pred(*d):
                found.append(d)
                return True
        return False

    wait_for(check, timeout, what, poll_s=0.05, procs=procs)
    return found[0]


def send_until_counted(robot: Robot, publish, key: str, count: int, procs=()) -> None:
    """Publish one bad message and wait until the controller counted it as rejected number
    ``count``; the controller's inputs keep only the newest message, so a message overwritten
    before it was read is sent again."""
    for _ in range(20):
        publish()
        try:
            wait_diag(robot, lambda lv, m, v: v.get(key) == str(count), 2.5, f"{key} = {count}", procs=procs)
            return
        except AssertionError:
            continue
    raise AssertionError(f"{key} never reached {count}")


def burst_until_counted(robot: Robot, publish, key: str, count: int, rate_hz: float = 200.0, procs=()) -> int:
    """Publish a bad message every ``1 / rate_hz`` s from a probe timer until the controller's
    ``key`` count has grown by at least ``count``; return the count's growth.  Each counted
    message is a rejection an unthrottled node would log."""
    start = int(wait_diag(robot, lambda lv, m, v: key in v, 10, f"{key} reported", procs=procs)[2][key])
    timer = robot.probe.node.create_timer(1.0 / rate_hz, publish)
    try:
        _, _, v = wait_diag(robot, lambda lv, m, v: int(v.get(key, 0)) >= start + count, 30,
                            f"{key} grown by {count}", procs=procs)
    finally:
        robot.probe.node.destroy_timer(timer)
    return int(v[key]) - start


_LOG_TIME = re.compile(r"\[(\d+\.\d+)\]")


def log_times(output: str, text: str) -> List[float]:
    """The console timestamps (s) of the output lines containing ``text``, in order."""
    times = []
    for line in output.splitlines():
        if text in line:
            m = _LOG_TIME.search(line)
            assert m, f"no timestamp in {line!r}"
            times.append(float(m.group(1)))
    return times


def assert_throttled(output: str, text: str, rejected: int, period_s: float = 1.0) -> None:
    """The lines containing ``text`` come at most one per ``period_s`` (the node's throttle), and
    fewer lines than ``rejected`` rejections were counted (so some were held back)."""
    times = log_times(output, text)
    assert times, f"no line with {text!r}"
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert all(g >= 0.9 * period_s for g in gaps), f"{text!r} lines {gaps} s apart, throttle {period_s} s"
    assert len(times) < rejected, f"{len(times)} lines for {rejected} rejections: nothing was held back"


def assert_no_commands(robot: Robot, ctrl: NodeProcess, statuses: int = 2) -> None:
    """The controller commands nothing: the probe's command subscription is matched to its
    publisher, and ``statuses`` controller statuses arrive after that with no command between
    (each status is a diagnostics period of a live, ticking node)."""
    robot.probe.wait_matched("effort_controller/commands", procs=[ctrl])
    t0 = time.monotonic()
    wait_for(lambda: len(robot.diag(t0)) >= statuses, 30, f"{statuses} statuses", procs=[ctrl])
    assert robot.cmds() == [], robot.cmds()[:3]


def running(robot: Robot, ctrl: NodeProcess, timeout: float = 30.0) -> None:
    wait_for(lambda: len(robot.cmds()) >= 5, timeout, "commands from the controller", procs=[ctrl])


#: the controller's node name (its lifecycle and parameter services)
NODE = "/constrained_smc_controller"


def call(robot: Robot, srv_type, name: str, request, timeout: float = 10.0):
    client = robot.probe.node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
    future = client.call_async(request)
    wait_for(future.done, timeout, f"response of {name}")
    return future.result()


def change_state(robot: Robot, transition: int) -> bool:
    return call(robot, ChangeState, NODE + "/change_state",
                ChangeState.Request(transition=Transition(id=transition))).success


def state_label(robot: Robot) -> str:
    return call(robot, GetState, NODE + "/get_state", GetState.Request()).current_state.label
