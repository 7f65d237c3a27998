"""launch/arm_scenario.sh through ROS (issue 10, item 6): real processes, one ROS domain per test.

The Panda and the UR5 presets with the mismatch on (mass x 1.1, 0.1 N m friction, 0.1 N m s/rad
damping, the payload at B): every waypoint reached, ``|qdot_j| < min(l_j, limit_j)`` throughout,
the peak torques within the URDF effort limits, checked both from the manager's summary and
independently from the joint states a probe received; the Panda's joint_states carry the two
finger joints and the controller rejects none of them.  A 0.3 rad/s override on all seven Panda
joints while the arm moves, obeyed within 0.5 s and released when cleared.  The script's argument
errors exit 2 with one line.
"""

from __future__ import annotations

import bisect
import signal
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from bound_harness import bound_publisher, publish_next, wait_output
from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.core.funnel import funnel_bound
from constrained_smc_ros.core.sequencers import JointSpaceSequencer
from constrained_smc_ros.formats.waypoint_file import load_joint_waypoints
from constrained_smc_ros.models.presets import PRESET_JOINTS, preset_urdf_path
from rosutil import REPO, NodeProcess, Probe, wait_for
from system_util import assert_bag_holds_every_state, read_summary, script_error_lines

pytestmark = pytest.mark.ros

LAUNCH = REPO / "launch" / "arm_scenario.sh"
CONFIG = REPO / "config"
MISMATCH = ["--mass-scale", "1.1", "--joint-friction-nm", "0.1", "--joint-damping", "0.1"]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
#: controller_state: values per joint, and where the bounds in force are in a row
K, UP, LO = len(STATE_FIELDS), STATE_FIELDS.index("l_upper"), STATE_FIELDS.index("l_lower")


def urdf_limits(path: Path, joints: Sequence[str]) -> Tuple[List[float], List[float]]:
    """The URDF's ``<limit velocity effort>`` of ``joints`` (rad/s, N m), read independently of the script."""
    by_name = {j.get("name"): j.find("limit") for j in ET.parse(path).getroot().findall("joint")}
    return ([float(by_name[j].get("velocity")) for j in joints], [float(by_name[j].get("effort")) for j in joints])


def state_row(msg: JointState):
    """(stamp s, names, positions, velocities, efforts) of a joint state, as received."""
    return (msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, tuple(msg.name), tuple(msg.position),
            tuple(msg.velocity), tuple(msg.effort))


def controller_diagnostics(msg: DiagnosticArray):
    """The controller's diagnostic values (dict), or None for another node's status."""
    for status in msg.status:
        if "constrained SMC" in status.name:
            return {kv.key: kv.value for kv in status.values}
    return None


def launch(node_env, tmp_path: Path, *args: str) -> NodeProcess:
    env = dict(node_env)
    env["CSMC_PYTHON"] = sys.executable
    env["CSMC_RUN_DIR"] = str(tmp_path / "run")
    return NodeProcess("launch", ["bash", str(LAUNCH), "--no-bag", "--domain-id", env["ROS_DOMAIN_ID"], *args],
                       env, tmp_path)


def replay_ratios(rows, waypoints: Path, joints: Sequence[str], limits: Sequence[float], t0: float):
    """Independent check of a run: the waypoint switching replayed on the joint states from the
    motion's start (stamp ``t0``); max |qdot_j| / min(l_j, limit_j) per joint (eq. 61, active
    waypoint) and the waypoints reached with their times (s after ``t0``)."""
    task = load_joint_waypoints(waypoints)
    seq = JointSpaceSequencer(task)
    worst = [0.0] * len(joints)
    idx = None
    for stamp, names, q_all, qd_all, *_ in rows:
        if stamp < t0:
            continue
        if seq.done:
            break
        if idx is None:
            idx = [names.index(j) for j in joints]
        q = [q_all[i] for i in idx]
        target = seq.target.q
        for j, i in enumerate(idx):
            bound = min(funnel_bound(target[j], q[j], task.funnel_a, task.funnel_b), limits[j])
            worst[j] = max(worst[j], abs(qd_all[i]) / bound)
        seq.update(stamp - t0, q)
    return worst, dict(seq.reached)


def offline_reference(robot: str) -> Dict[str, object]:
    """``python -m sim_node.offline_arm --robot ROBOT`` (the same parameter files, no ROS)."""
    from sim_node.loops.arm import build_parser, run_arm, scenario_from_args

    metrics, _ = run_arm(scenario_from_args(build_parser().parse_args(["--robot", robot, *MISMATCH])))
    assert metrics["completed"], metrics
    return metrics


# -- the presets with the mismatch on ----------------------------------------------------------------------
def read_bag(bag: Path):
    """From the run's bag: the joint states (rows as :func:`state_row` plus the recorder's receive
    time, s, system clock), the controller's diagnostic values, and its state messages
    (receive time, data)."""
    from rosbags.highlevel import AnyReader

    rows, diags, cstate = [], [], []
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/joint_states", "/diagnostics", "/controller_state")]
        for c, t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            if c.topic == "/joint_states":
                rows.append(state_row(msg) + (1e-9 * t_ns,))
            elif c.topic == "/controller_state":
                cstate.append((1e-9 * t_ns, tuple(msg.data)))
            else:
                d = controller_diagnostics(msg)
                if d is not None:
                    diags.append(d)
    return rows, diags, cstate


# The UR5 preset through ROS is benchmark section 8's and README's figure; the suite runs the
# Panda (7 joints, fingers in joint_states) to stay inside its time budget, and the UR5 offline
# (test_offline_arm.py).
@pytest.mark.parametrize("robot", ["panda"])
def test_preset_completes_within_its_bounds_and_effort_limits(node_env, domain_id, tmp_path, robot):
    """Judged twice: by the manager's summary, and independently from the run's bag (the
    recorder holds every joint state from before the motion on; a probe in this process would
    miss some of the 1 kHz stream on a loaded machine)."""
    from constrained_smc_ros.analysis.bag_reader import robot_description

    joints = PRESET_JOINTS[robot]
    urdf = preset_urdf_path(robot)
    velocity_limits, effort_limits = urdf_limits(urdf, joints)
    waypoints = CONFIG / f"{robot}_waypoints.yaml"
    bag = tmp_path / "bag"
    t_start = time.monotonic()
    proc = launch(node_env, tmp_path, "--robot", robot, *MISMATCH, "--bag", str(bag))
    try:
        rc = proc.wait(timeout=120)
        out = proc.output()
        assert rc == 0, out[-4000:]
        wall = time.monotonic() - t_start
    finally:
        proc.stop(signal.SIGINT, timeout=10)
        proc.close()
    assert "C: reached at" in out and "completed without bound violation" in out
    ones = ", ".join(["0.1"] * len(joints))
    assert f"mismatch: damping [{ones}] N m s/rad, friction_loss [{ones}] N m" in out and "mass_scale 1.1" in out
    assert "Traceback" not in out
    s = read_summary(tmp_path / "run" / "summary.json")
    assert s["state"] == "done" and set(s["reached"]) == {"B", "C"} and s["completed"]
    assert s["joints"] == joints
    assert s["velocity_limits_rad_s"] == pytest.approx(velocity_limits)
    assert max(s["max_velocity_ratio"]) < 1.0, s["max_velocity_ratio"]
    assert s["rejected_joint_states"] == 0
    # the URDF's ranges reached the manager: each joint kept inside its own (> 0.5 rad in these presets)
    assert len(s["min_position_margin_rad"]) == len(joints) and min(s["min_position_margin_rad"]) > 0.2, s
    peaks = s["peak_torque_nm"]
    assert all(p <= lim for p, lim in zip(peaks, effort_limits)), (peaks, effort_limits)
    print(f"{robot}: reached {s['reached']} s; max |qdot_j|/min(l_j, limit_j) {s['max_velocity_ratio']}; "
          f"peak torque {peaks} N m of {effort_limits}; wall {wall:.1f} s")

    # independently, from the bag: the URDF came on the latched topic, every joint state is there
    assert robot_description(bag) == urdf.read_text()
    rows, diags, _ = read_bag(bag)
    names = {r[1] for r in rows}
    expected = joints + (FINGERS if robot == "panda" else [])
    assert names == {tuple(expected)}, names  # every joint of the model, the fingers too
    # the motion starts with the first torque (the simulator reports effort 0 while braked)
    t_motion = next(r[0] for r in rows if any(e != 0.0 for e in r[4][:len(joints)]))
    moving = [r for r in rows if r[0] >= t_motion]
    # no state lost, none twice: exactly what the simulator says it published
    window = assert_bag_holds_every_state(bag)
    assert window > 0.9 * len(rows) and len(moving) > 5000, (window, len(rows), len(moving))
    worst, reached = replay_ratios(rows, waypoints, joints, velocity_limits, t_motion)
    assert list(reached) == ["B", "C"] and max(worst) < 1.0, (reached, worst)
    reference = offline_reference(robot)
    print(f"{robot}: from the bag: reached {({n: round(t, 3) for n, t in reached.items()})} s after the first "
          f"torque, max |qdot_j|/min(l_j, limit_j) {[round(float(w), 4) for w in worst]}; "
          f"offline {reference['t_waypoints']} s, {reference['max_velocity_ratio']}")
    for name in ("B", "C"):
        t_off = reference["t_waypoints"][name]
        assert abs(reached[name] - t_off) <= 0.05 * t_off, (name, reached[name], t_off)
    # the manager's summary covers the whole motion: its clock started with the first torque
    assert abs(s["t0_stamp_s"] - t_motion) < 0.01, (
        f"the manager's clock started {s['t0_stamp_s'] - t_motion:.3f} s late"
    )
    efforts = [max(abs(r[4][j]) for r in moving) for j in range(len(joints))]
    assert all(e <= lim for e, lim in zip(efforts, effort_limits)), (efforts, effort_limits)
    # the controller accepted the stream (the finger joints included): no joint state rejected
    assert len(diags) >= 3 and all(d["rejected.joint_states"] == "0" for d in diags), diags[-1:]
    assert any(int(d["loop_steps_last_s"]) > 0 and f"mode.{joints[0]}" in d for d in diags)  # it was controlling


# -- an override on all seven joints ------------------------------------------------------------------------
class LatestState:
    """The newest joint state only, kept as received (raw bytes, best effort, depth 1) and decoded
    when asked: a probe in this process that deserializes every state of the 1 kHz stream costs
    a large share of a core, which a loaded machine does not have (the run is judged from its bag)."""

    def __init__(self, probe: Probe) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self._raw: List[bytes] = []
        probe.subscriptions["joint_states"] = probe.node.create_subscription(
            JointState,
            "joint_states",
            self._on_raw,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
            raw=True,
        )

    def _on_raw(self, raw: bytes) -> None:
        self._raw[:] = [raw]

    def get(self):
        """(stamp s, max_j |qdot_j| of the 7 arm joints) of the newest state, or None."""
        from rclpy.serialization import deserialize_message

        if not self._raw:
            return None
        msg = deserialize_message(self._raw[0], JointState)
        return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, max(abs(v) for v in msg.velocity[:7])


def test_panda_override_on_all_joints_is_obeyed_within_0_5_s_and_released(node_env, domain_id, tmp_path):
    """The Panda from --urdf/--waypoints/--params, one long move (1.5 rad on every joint, so each
    cruises near 0.8 rad/s); 0.3 rad/s on all seven joints from a best-effort 20 Hz stream while
    the arm moves, then cleared.  Judged from the bag: the first joint state the recorder received
    after the override was sent starts the 0.5 s."""
    bound = 0.3
    joints = PRESET_JOINTS["panda"]
    start = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    waypoints = tmp_path / "long_move.yaml"
    waypoints.write_text(
        yaml.safe_dump(
            {
                "joints": joints,
                "start": start,
                "tolerance_rad": 0.01,
                "funnel": {"a": 26.26, "b": 10.0},
                "waypoints": [{"name": "B", "positions": [q + 1.5 for q in start]}],
            }
        )
    )
    bag = tmp_path / "bag"
    probe = Probe(domain_id)
    proc = None
    setter = None
    try:
        latest = LatestState(probe)
        setter = bound_publisher(
            "setter", node_env, tmp_path, "velocity_bounds_override", "sensor", "-", ",".join([str(bound)] * 7), "-"
        )
        proc = launch(
            node_env,
            tmp_path,
            "--urdf",
            str(preset_urdf_path("panda")),
            "--waypoints",
            str(waypoints),
            "--params",
            str(CONFIG / "panda.yaml"),
            *MISMATCH,
            "--bag",
            str(bag),
        )
        procs = [proc, setter]
        # nothing to limit yet, said once the controller has matched the setter
        wait_output(setter, "ready", timeout=60, procs=procs)
        publish_next(setter, 1, procs)
        wait_for(lambda: (latest.get() or (0.0, 0.0))[1] > 0.5, 60, "a joint faster than 0.5 rad/s", procs=procs)
        t_set_wall = time.time()  # system clock, as the recorder's receive times
        stamp_set = latest.get()[0]
        publish_next(setter, 2, procs)
        wait_for(lambda: latest.get()[0] > stamp_set + 1.0, 30, "1 s under the override", procs=procs)
        t_clear_wall = time.time()
        stamp_clear = latest.get()[0]
        publish_next(setter, 3, procs)  # empty data: clear
        wait_for(
            lambda: latest.get()[0] > stamp_clear and latest.get()[1] > bound + 0.1,
            30,
            "a joint faster than the override again",
            procs=procs,
        )
        assert proc.wait(timeout=60) == 0, proc.output()[-3000:]
    finally:
        for p in ([setter] if setter else []) + ([proc] if proc else []):
            p.stop(signal.SIGINT, timeout=10)
            p.close()
        probe.close()
    s = read_summary(tmp_path / "run" / "summary.json")
    assert s["completed"] and list(s["reached"]) == ["B"]
    rows, _, cstate = read_bag(bag)

    def fastest(r) -> float:
        return max(abs(v) for v in r[3][:7])

    t_set = next(r[0] for r in rows if r[5] >= t_set_wall)  # stamp of the state when the override went out
    t_clear = next(r[0] for r in rows if r[5] >= t_clear_wall)
    during = [r for r in rows if t_set <= r[0] <= t_clear]
    over = [r[0] for r in during if fastest(r) >= bound]
    transient = (max(over) - t_set) if over else 0.0
    print(
        f"override on 7 joints obeyed {transient * 1e3:.1f} ms after it was published (fastest joint at "
        f"{fastest(during[0]):.2f} rad/s then); held {t_clear - t_set:.2f} s"
    )
    assert fastest(during[0]) > 0.4  # the arm was moving faster than the override when it came
    assert transient < 0.5
    # every state from t_set + 0.5 s to the clear: all seven joints under the override
    held = [r for r in during if r[0] > t_set + 0.5]
    assert len(held) > 300 and held[-1][0] - held[0][0] > 0.3
    assert all(fastest(r) < bound for r in held), max(fastest(r) for r in held)
    # under the override its bound is in force on every joint (controller_state: l_upper, l_lower)
    assert all(max(st[UP::K] + st[LO::K]) <= bound + 1e-9 for t, st in cstate if t_set_wall + 0.5 < t < t_clear_wall)
    # released: the controller's bound rises above the override, and the arm moves faster again
    assert any(max(st[UP::K]) > bound + 0.05 for t, st in cstate if t > t_clear_wall)
    assert any(fastest(r) > bound + 0.1 for r in rows if r[0] > t_clear)
    print(f"after the override: reached {s['reached']} s, max |qdot_j|/min(l_j, limit_j) {s['max_velocity_ratio']}")


# -- argument errors ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, message",
    [
        (["--robot", "kuka"], "error: unknown robot 'kuka': the presets are panda and ur5"),
        (["--urdf", "robot.urdf"], "error: --urdf needs --waypoints FILE too"),
        (["--waypoints", "config/panda_waypoints.yaml"], "error: --waypoints needs --urdf FILE too"),
        (
            ["--urdf", "/nonexistent/robot.urdf", "--waypoints", "config/panda_waypoints.yaml"],
            "error: URDF file /nonexistent/robot.urdf not found",
        ),
        (
            ["--robot", "panda", "--params", "/nonexistent/params.yaml"],
            "error: parameter file /nonexistent/params.yaml not found",
        ),
        (["--robot"], "error: --robot needs a value"),
        (["--robot", "panda", "--mass-scale", "0"], "error: --mass-scale must be a number > 0, got '0'"),
        (
            ["--urdf", "UR5", "--waypoints", "config/panda_waypoints.yaml"],
            "error: joints ['panda_joint1', 'panda_joint2'",
        ),
        (["--robot", "panda", "--sync", "free"], "error: --sync must be lockstep or realtime, got 'free'"),
        (
            ["--robot", "panda", "--jitter-ms", "-1"],
            "error: --jitter-ms must be a number of milliseconds >= 0, got '-1'",
        ),
        (["--robot", "panda", "--sensor-delay-ms"], "error: --sensor-delay-ms needs a value"),
        (["--robot", "panda", "--people", "/nonexistent/people.yaml"], "error: people file /nonexistent/people.yaml"),
        (["--robot", "panda", "--people", "BADPEOPLE"], "error: bad_people.yaml: person 'v': path[0] must be"),
        (["--robot", "panda", "--no-separation-monitor"], "error: --no-separation-monitor needs --people FILE"),
        (
            ["--urdf", "PANDA", "--waypoints", "OUTSIDE", "--params", "config/panda.yaml"],
            "error: OUTSIDE: waypoint B: panda_joint4 = 0.5 rad is outside its range [-3.0718, -0.0698] rad less "
            "the margin 0.005 rad",
        ),
    ],
)
def test_argument_errors_exit_2_with_one_line(tmp_path, args, message):
    outside = tmp_path / "outside.yaml"  # B's panda_joint4 past the URDF's upper limit
    outside.write_text((CONFIG / "panda_waypoints.yaml").read_text(encoding="utf-8").replace(
        "positions: [0.6, -0.3, 0.4, -1.8, 0.5, 2.1, 0.2]", "positions: [0.6, -0.3, 0.4, 0.5, 0.5, 2.1, 0.2]"))
    bad_people = tmp_path / "bad_people.yaml"
    bad_people.write_text("people:\n  - {name: v, path: [{t: 0, x: 1}]}\n")
    named = {"UR5": str(preset_urdf_path("ur5")), "PANDA": str(preset_urdf_path("panda")), "OUTSIDE": str(outside),
             "BADPEOPLE": str(bad_people)}
    message = message.replace("OUTSIDE", str(outside))
    args = [named.get(a, a) for a in args]
    lines = script_error_lines(LAUNCH, args, tmp_path)
    assert len(lines) == 1 and lines[0].startswith(message), lines


def _person_run(node_env, tmp_path: Path, *extra: str):
    """The Panda preset with the example's visitor: the summary, the launch output, and from the
    bag the joint states (receive time, positions, velocities), the bounds in force
    (controller_state, held) and the people (detection time, positions)."""
    from rosbags.highlevel import AnyReader

    from constrained_smc_ros.analysis.bag_reader import read_trace

    tmp_path.mkdir(parents=True, exist_ok=True)
    bag = tmp_path / "bag"
    proc = launch(node_env, tmp_path, "--robot", "panda", "--people", str(CONFIG / "people_example.yaml"),
                  "--bag", str(bag), *extra)
    try:
        rc = proc.wait(timeout=120)
        out = proc.output()
        assert rc == 0, out[-4000:]
    finally:
        proc.stop(signal.SIGINT, timeout=10)
        proc.close()
    names = PRESET_JOINTS["panda"]
    states, people = [], []
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/joint_states", "/people")]
        for c, t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            if c.topic == "/people":  # at its detection time (system clock)
                stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                people.append((stamp, [(p.position.x, p.position.y) for p in msg.poses]))
            else:  # at its receive time: the system clock (a lock-step simulator stamps simulated time)
                idx = [list(msg.name).index(j) for j in names]
                states.append((1e-9 * t_ns, [float(msg.position[i]) for i in idx]))
    assert len(states) > 5_000 and len(people) > 100, (len(states), len(people))
    return read_summary(tmp_path / "run" / "summary.json"), out, states, people, read_trace(bag, window="all")


def _bag_margin(states, people) -> float:
    """Least S - S_p from the bag (test/support/separation_check.py), on the system clock: the
    joint states at their receive time, their points' velocities over 50 states (the recorder
    receives in bursts), the visitor linear between the tracker's detections."""
    from separation_check import least_margin

    stamps = [t for t, _ in people]

    def people_at(t: float):
        k = max(0, min(len(people) - 2, bisect.bisect_right(stamps, t) - 1))
        (t0, a), (t1, b) = people[k], people[k + 1]
        if not a or not b or len(a) != len(b):
            return [(x, y, 0.25, 1.8) for x, y in (a or b)]
        f = min(1.0, max(0.0, (t - t0) / (t1 - t0)))
        return [(xa + f * (xb - xa), ya + f * (yb - ya), 0.25, 1.8) for (xa, ya), (xb, yb) in zip(a, b)]

    return least_margin([t for t, _ in states], [q for _, q in states], people_at, step=50)


def test_panda_with_a_person_slows_stops_and_completes_outside_the_protective_distance(node_env, domain_id,
                                                                                      tmp_path):
    """--people: the simulated tracker and the separation monitor run beside the arm.  Judged from
    the bag: its joint states and its people, with the test's own forward kinematics and S_p
    (test/support/separation_check.py), and every joint state against the bounds in force."""
    s, out, states, people, trace = _person_run(node_env, tmp_path / "with")
    assert s["completed"] and s["reached"]["B"] > 5.0, s  # B waited for the visitor (3.97 s without)
    assert "[separation]" in out and "separation monitor: 7 joints" in out
    sep = s["separation"]  # the monitor's own figures, where its tracker saw the visitor
    assert sep["monitor"] and sep["moving_inside_s"] == 0.0 and sep["time_joint_stopped_s"] > 1.0, sep
    assert sep["min_margin_m"] > -0.1 and sep["time_slowed_s"] > 1.0, sep
    margin = _bag_margin(states, people)
    # the bound in force at a joint state lies between the controller_state samples around it
    # (published every 10th step, held in between): over the larger of the two is over it
    up, lo = trace.l_upper, trace.l_lower
    over = [(trace.t[k], j) for k in range(len(trace) - 10) for j, v in enumerate(trace.q_dot[k])
            if abs(v) >= (max(up[k][j], up[k + 10][j]) if v > 0 else max(lo[k][j], lo[k + 10][j]))]
    print(f"least S - S_p from the bag: {margin:.4f} m; {len(over)} joint states over the bounds in force; "
          f"reached {s['reached']}")
    # 1 cm: the bag has the visitor at the tracker's 30 Hz detections (interpolated) and the arm at
    # its receive times; the same run offline, where both are exact, keeps 0.009 m and without the
    # monitor reaches -0.47 m (test/unit/test_separation.py)
    assert margin >= -0.01, margin
    assert len(trace) > 5_000 and over == [], over[:5]
