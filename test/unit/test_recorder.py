"""run_recorder (a real process) writes what was published; bag_reader reads bags back into a Trace,
of the paper's two-link run and of any N-joint arm."""

from __future__ import annotations

import json
import math
import signal
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from constrained_smc_ros.analysis.bag_reader import read_trace, topic_counts
from constrained_smc_ros.analysis.bag_writer import write_trace_bag
from constrained_smc_ros.analysis.trace import FIELDS, Trace
from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.ros.recorder_node import RECORDED_TOPICS
from rosutil import NodeProcess, Probe, wait_for
from sim_node.loops.paper import ScenarioConfig, run_scenario
from trace_util import PANDA_JOINTS, synthetic_trace

RECORDER = "constrained_smc_ros.ros.recorder_node"
N_JS = 300  # joint_states sent
CS_EVERY = 4  # one controller_state per 4 joint_states
N_CS = N_JS // CS_EVERY
N_DIAG = 3
#: a recorder with nothing left to write must have closed its bag this soon after SIGINT (s); the
#: launch scripts (launch/common.sh, csmc_stop_all) SIGKILL it 15 s after
STOP_GRACE_S = 5.0
N_BURST = 5000  # joint states sent as fast as the publisher can: 5 s of a 1 kHz stream


# ---------------------------------------------------------------- bag_reader and bag_writer without ROS


@pytest.fixture(scope="module")
def offline_trace() -> Trace:
    _, tr = run_scenario(ScenarioConfig(record=True))
    assert tr is not None
    return tr


def test_bag_round_trip_is_exact(offline_trace: Trace, tmp_path: Path) -> None:
    bag = tmp_path / "run"
    sent = write_trace_bag(offline_trace, bag)
    assert topic_counts(bag) == sent
    assert sent["/joint_states"] == sent["/controller_state"] == len(offline_trace)
    back = read_trace(bag)
    assert len(back) == len(offline_trace)
    for name in FIELDS:
        np.testing.assert_allclose(np.asarray(getattr(back, name), dtype=float),
                                   np.asarray(getattr(offline_trace, name), dtype=float), atol=1e-9, err_msg=name)
    assert back.waypoint_names == offline_trace.waypoint_names
    np.testing.assert_allclose(back.waypoint_xy, offline_trace.waypoint_xy, atol=1e-12)
    assert back.t_payload == pytest.approx(offline_trace.t_payload, abs=1e-9)
    assert back.t_waypoints == pytest.approx(offline_trace.t_waypoints, abs=1e-9)


def test_decimated_controller_state_is_held(offline_trace: Trace, tmp_path: Path) -> None:
    bag = tmp_path / "run"
    write_trace_bag(offline_trace, bag, controller_decimation=10, namespace="robot1")
    assert "/robot1/controller_state" in topic_counts(bag)
    back = read_trace(bag, namespace="robot1")
    k = np.arange(len(offline_trace))
    held = (k // 10) * 10  # zero-order hold of the latest controller_state
    for name in ("l_upper", "eta_lower", "sigma_r", "mode"):
        np.testing.assert_array_equal(np.asarray(getattr(back, name)), np.asarray(getattr(offline_trace, name))[held])
    np.testing.assert_array_equal(np.asarray(back.q), np.asarray(offline_trace.q))  # never interpolated
    at_ctrl = read_trace(bag, grid="controller_state", namespace="robot1")
    assert len(at_ctrl) == math.ceil(len(offline_trace) / 10)
    np.testing.assert_allclose(np.asarray(at_ctrl.q), np.asarray(offline_trace.q)[::10], atol=1e-12)
    np.testing.assert_allclose(at_ctrl.t, offline_trace.t[::10], atol=1e-9)


def test_read_trace_rejects_a_bag_without_joint_states(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/brake", "std_msgs/msg/Bool", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/Bool"](data=True), "std_msgs/msg/Bool"))
    with pytest.raises(ValueError, match="joint_states"):
        read_trace(tmp_path / "b")
    with pytest.raises(ValueError, match="grid"):
        read_trace(tmp_path / "b", grid="bogus")


# ---------------------------------------------------------------- the recorder process


def start_recorder(name: str, bag: Path, env, log_dir: Path) -> NodeProcess:
    return NodeProcess.module(name, RECORDER, env, log_dir, params_file=None,
                              ros_args=["-p", f"bag_path:={bag}", "-p", "stats_period_s:=0.05"])


def latched():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reliable(depth: int):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def test_recorder_writes_what_was_published(domain_id: int, node_env, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import Wrench
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

    log_dir = tmp_path / "ros_logs"
    bag = tmp_path / "bag"
    probe = Probe(domain_id, "recorder_test_publisher")
    rec = None
    try:
        node = probe.node
        # latched topics: published before the recorder exists, must still be recorded once
        status_pub = node.create_publisher(String, "manager_status", latched())
        ref_pub = node.create_publisher(JointState, "joint_reference", latched())
        payload_pub = node.create_publisher(Wrench, "payload", latched())
        status_pub.publish(String(data=json.dumps({"state": "running", "active": "B", "reached": {}})))
        ref_pub.publish(JointState(name=["joint1", "joint2"], position=[0.5, -0.25]))
        pub_js = node.create_publisher(JointState, "joint_states", reliable(N_JS))
        pub_cs = node.create_publisher(Float64MultiArray, "controller_state", reliable(N_CS))
        pub_diag = node.create_publisher(DiagnosticArray, "/diagnostics", reliable(N_DIAG))
        stats = probe.collect(String, "run_recorder/stats", latched(), transform=lambda m: json.loads(m.data))

        rec = start_recorder("recorder", bag, node_env, log_dir)

        def ready() -> bool:
            with probe.lock:
                last = stats[-1] if stats else None
            return (last is not None and all(last["publishers"].get(t, 0) >= 1 for t in
                                             ("/joint_states", "/controller_state", "/diagnostics"))
                    and last["counts"]["/manager_status"] == 1 and last["counts"]["/joint_reference"] == 1
                    and pub_js.get_subscription_count() >= 1 and pub_cs.get_subscription_count() >= 1
                    and pub_diag.get_subscription_count() >= 1)

        wait_for(ready, 20.0, "recorder matched to every publisher", procs=[rec])

        k_fields = len(STATE_FIELDS)
        for i in range(N_JS):
            js = JointState(name=["joint1", "joint2"], position=[0.001 * i, -0.002 * i],
                            velocity=[0.1, -0.1], effort=[float(i), 2.0 * i])
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
            pub_js.publish(js)
            if i % CS_EVERY == 0:
                rows = np.zeros((2, k_fields))
                rows[:, STATE_FIELDS.index("mode")] = [1, 2]
                rows[:, STATE_FIELDS.index("sigma_r")] = i  # which joint state it belongs to
                rows[:, STATE_FIELDS.index("l_upper")] = [1.5, 2.5]
                cs = Float64MultiArray(data=rows.ravel().tolist())
                cs.layout.dim = [MultiArrayDimension(label="joint", size=2, stride=2 * k_fields),
                                 MultiArrayDimension(label=",".join(STATE_FIELDS), size=k_fields, stride=1)]
                pub_cs.publish(cs)
            if i == N_JS // 2:
                w = Wrench()
                w.force.y = -784.8
                payload_pub.publish(w)
        for _ in range(N_DIAG):
            pub_diag.publish(DiagnosticArray(status=[DiagnosticStatus(name="controller", message="ok")]))

        sent = {"/joint_states": N_JS, "/controller_state": N_CS, "/diagnostics": N_DIAG, "/payload": 1,
                "/manager_status": 1, "/joint_reference": 1}

        def all_recorded() -> bool:
            with probe.lock:
                last = stats[-1] if stats else None
            return last is not None and all(last["counts"][t] == n for t, n in sent.items())

        try:
            wait_for(all_recorded, 20.0, "the recorder to report every message", procs=[rec])
        except AssertionError as exc:
            raise AssertionError(f"{exc}; sent {sent}, last stats {stats[-1] if stats else None}") from None

        t0 = time.monotonic()
        rec.send(signal.SIGINT)
        rc = rec.wait(timeout=10.0)
        stop_s = time.monotonic() - t0
        assert rc == 0, rec.output()
        assert stop_s < STOP_GRACE_S, f"recorder took {stop_s:.2f} s to stop"
    finally:
        if rec is not None:
            rec.close()
        probe.close()

    # the bag: counts as sent, zero on the other recorded topics, payloads intact
    counts = topic_counts(bag)
    for topic in ("/velocity_bounds", "/velocity_bounds_override", "/effort_controller/commands", "/brake",
                  "/robot_description", "/sim_status", "/velocity_bounds_separation", "/people"):
        assert counts.pop(topic) == 0
    assert counts == sent
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        assert {c.topic: c.msgtype for c in reader.connections}["/joint_states"] == "sensor_msgs/msg/JointState"
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        assert qos["/manager_status"].durability.name == "TRANSIENT_LOCAL"
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        got = [ts.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    np.testing.assert_allclose([m.position[0] for m in got], 0.001 * np.arange(N_JS))
    assert [m.header.stamp.nanosec for m in got] == [i * 1_000_000 for i in range(N_JS)]

    # read_trace on the recorded bag: one sample per joint state, held controller state
    trace = read_trace(bag, window="all")
    assert len(trace) == N_JS
    np.testing.assert_allclose(trace.t, 0.001 * np.arange(N_JS), atol=1e-9)
    np.testing.assert_allclose(np.asarray(trace.tau)[:, 1], 2.0 * np.arange(N_JS))
    np.testing.assert_allclose(np.asarray(trace.w), np.tile([0.5, -0.25], (N_JS, 1)))
    assert trace.t_payload is not None and 0.0 <= trace.t_payload <= trace.t[-1] + 0.5
    held = np.asarray(trace.sigma_r)[:, 0]
    known = np.isfinite(held)
    assert known.sum() >= N_JS - 2 * CS_EVERY  # only the samples before the first controller_state lack it
    assert np.all(np.diff(held[known]) >= 0)  # causal hold, never ahead of the sample ...
    assert np.all(held[known] <= np.arange(N_JS)[known])
    assert np.all(np.arange(N_JS)[known] - held[known] < 2 * CS_EVERY)  # ... and at most one message behind
    modes = np.asarray(trace.mode)
    assert set(map(tuple, modes[known])) == {(1, 2)} and set(map(tuple, modes[~known])) <= {(-1, -1)}


def test_a_burst_stopped_at_once_is_recorded_to_its_last_message(domain_id: int, node_env, tmp_path: Path) -> None:
    """N_BURST joint states published faster than the recorder writes them, SIGINT right after the
    last one: the recorder's queue holds the backlog and it writes all of it, in order, before it
    closes the bag."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    bag = tmp_path / "bag"
    probe = Probe(domain_id, "recorder_burst_publisher")
    rec = None
    try:
        pub = probe.node.create_publisher(JointState, "joint_states", reliable(N_BURST))
        stats = probe.collect(String, "run_recorder/stats", latched(), transform=lambda m: json.loads(m.data))
        rec = start_recorder("recorder_burst", bag, node_env, tmp_path / "ros_logs")

        def matched() -> bool:
            with probe.lock:
                last = stats[-1] if stats else None
            return (last is not None and last["publishers"].get("/joint_states", 0) >= 1
                    and pub.get_subscription_count() >= 1)

        wait_for(matched, 20.0, "recorder matched to the publisher", procs=[rec])
        for i in range(N_BURST):
            js = JointState(name=["joint1"], position=[float(i)])
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
            pub.publish(js)
        rec.send(signal.SIGINT)
        assert rec.wait(timeout=20.0) == 0, rec.output()
    finally:
        if rec is not None:
            rec.close()
        probe.close()
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        got = [ts.deserialize_cdr(raw, c.msgtype).position[0] for c, _, raw in reader.messages(connections=conns)]
    assert got == [float(i) for i in range(N_BURST)], (len(got), got[:3], got[-3:])


def test_recorder_sigterm_finalizes_an_empty_bag(domain_id: int, node_env, tmp_path: Path) -> None:
    from std_msgs.msg import String

    bag = tmp_path / "bag"
    probe = Probe(domain_id, "recorder_test_watcher")
    rec = None
    try:
        stats = probe.collect(String, "run_recorder/stats", latched(), transform=lambda m: json.loads(m.data))
        rec = start_recorder("recorder_term", bag, node_env, tmp_path / "ros_logs")
        wait_for(lambda: len(stats) > 0, 20.0, "recorder stats", procs=[rec])
        assert stats[0]["bag_path"] == str(bag) and stats[0]["total"] == 0
        t0 = time.monotonic()
        rec.send(signal.SIGTERM)
        assert rec.wait(timeout=10.0) == 0, rec.output()
        assert time.monotonic() - t0 < STOP_GRACE_S
    finally:
        if rec is not None:
            rec.close()
        probe.close()
    assert (bag / "metadata.yaml").is_file()
    counts = topic_counts(bag)
    assert len(counts) == len(RECORDED_TOPICS) == 14 and set(counts.values()) == {0}


def test_recorder_refuses_an_existing_bag_path(node_env, tmp_path: Path) -> None:
    bag = tmp_path / "exists"
    bag.mkdir()
    rec = start_recorder("recorder_exists", bag, node_env, tmp_path / "ros_logs")
    try:
        assert rec.wait(timeout=20.0) == 1
        assert "exists already" in rec.output()
        assert list(bag.iterdir()) == []
    finally:
        rec.close()


# ---------------------------------------------------------------- N joints


def _copy_bag(src: Path, dst: Path, drop: Sequence[str]) -> None:
    """``src`` without the topics ``drop``."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=get_typestore(Stores.ROS2_JAZZY))
                 for c in reader.connections if c.topic not in drop}
        for c, t, raw in reader.messages():
            if c.id in conns:
                writer.write(conns[c.id], t, raw)


def _assert_same(back: Trace, sent: Trace) -> None:
    assert len(back) == len(sent)
    for name in FIELDS:
        np.testing.assert_allclose(np.asarray(getattr(back, name), dtype=float),
                                   np.asarray(getattr(sent, name), dtype=float), atol=1e-9, err_msg=name)


def test_seven_joint_round_trip_with_finger_joints(tmp_path: Path) -> None:
    """A Panda-like trace, written with the two finger joints in every joint state (first, so
    only a selection by name reads the arm), reads back exactly as a joint-space trace."""
    sent = synthetic_trace()
    assert sent.n_joints == 7 and not sent.is_paper_two_link
    bag = tmp_path / "panda"
    counts = write_trace_bag(sent, bag, extra_joints=["panda_finger_joint1", "panda_finger_joint2"],
                             controller_decimation=1)
    assert counts["/joint_states"] == counts["/controller_state"] == len(sent)
    back = read_trace(bag)
    _assert_same(back, sent)
    assert back.joint_names == PANDA_JOINTS and not back.is_paper_two_link
    assert back.waypoint_names == ["start", "B", "C"] and back.waypoint_xy == []
    np.testing.assert_allclose(back.waypoint_q, sent.waypoint_q, atol=1e-12)
    assert back.t_waypoints == pytest.approx(sent.t_waypoints, abs=1e-9)
    assert back.t_payload == pytest.approx(sent.t_payload, abs=1e-9)
    assert back.payload_link == "panda_link8"
    assert all(e == () for e in back.ee)


def test_seven_joint_names_without_the_manager_status(tmp_path: Path) -> None:
    """Without manager_status the joints come from joint_reference; without that too, from the
    joint states (every name: here the arm's, so the controller_state rows still fit)."""
    sent = synthetic_trace()
    full = tmp_path / "full"
    write_trace_bag(sent, full, extra_joints=["panda_finger_joint1"])
    no_status = tmp_path / "no_status"
    _copy_bag(full, no_status, drop=["/manager_status"])
    back = read_trace(no_status, window="all")
    assert back.joint_names == PANDA_JOINTS
    np.testing.assert_allclose(np.asarray(back.q), np.asarray(sent.q), atol=1e-12)
    # joint_states only, with a finger joint: 8 names but 7 controller_state rows: left out
    only_js = tmp_path / "only_js"
    _copy_bag(full, only_js, drop=["/manager_status", "/joint_reference"])
    with pytest.warns(UserWarning, match="one row per joint"):
        back = read_trace(only_js, window="all")
    assert back.joint_names == ["panda_finger_joint1"] + PANDA_JOINTS
    assert np.all(np.isnan(np.asarray(back.l_upper))) and np.all(np.asarray(back.mode) == -1)
    plain = tmp_path / "plain"
    write_trace_bag(sent, plain)
    only_arm = tmp_path / "only_arm"
    _copy_bag(plain, only_arm, drop=["/manager_status", "/joint_reference"])
    back = read_trace(only_arm, window="all")
    assert back.joint_names == PANDA_JOINTS
    np.testing.assert_allclose(np.asarray(back.l_upper), np.asarray(sent.l_upper), atol=1e-12)


def test_two_joint_joint_space_trace_is_not_the_paper_trace(tmp_path: Path) -> None:
    sent = synthetic_trace(joints=["shoulder", "elbow"], payload_link=None)
    bag = tmp_path / "two"
    write_trace_bag(sent, bag, controller_decimation=7)
    back = read_trace(bag)
    assert back.n_joints == 2 and not back.is_paper_two_link and back.joint_names == ["shoulder", "elbow"]
    k = np.arange(len(sent))
    np.testing.assert_array_equal(np.asarray(back.eta_upper), np.asarray(sent.eta_upper)[(k // 7) * 7])
    assert back.payload_link is None


def test_read_trace_skips_joint_states_without_a_controlled_joint(tmp_path: Path) -> None:
    """A joint state that lacks a controlled joint (or names one twice) is not a sample."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    JointState, Header = T["sensor_msgs/msg/JointState"], T["std_msgs/msg/Header"]
    Time = T["builtin_interfaces/msg/Time"]
    msgs = [(["a", "b", "f"], [1.0, 2.0, 9.0]), (["a", "f"], [1.5, 9.0]), (["a", "b", "a"], [3.0, 4.0, 5.0]),
            (["f", "b", "a"], [9.0, 6.0, 5.0])]
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        ref = w.add_connection("/joint_reference", "sensor_msgs/msg/JointState", typestore=ts)
        js = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        w.write(ref, 1, ts.serialize_cdr(JointState(header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""),
                                                    name=["a", "b"], position=np.array([0.0, 0.0]),
                                                    velocity=np.zeros(0), effort=np.zeros(0)),
                                         "sensor_msgs/msg/JointState"))
        for i, (names, pos) in enumerate(msgs):
            m = JointState(header=Header(stamp=Time(sec=i, nanosec=0), frame_id=""), name=names,
                           position=np.array(pos), velocity=np.zeros(len(pos)), effort=np.zeros(0))
            w.write(js, 10 + i, ts.serialize_cdr(m, "sensor_msgs/msg/JointState"))
    back = read_trace(tmp_path / "b", window="all")
    assert back.joint_names == ["a", "b"]
    assert back.q == [(1.0, 2.0), (5.0, 6.0)] and back.t == [0.0, 3.0]
