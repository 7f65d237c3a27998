"""Read a rosbag2 bag of a ROS run (recorded by ``run_recorder``) back into a :class:`Trace`.

Time base and alignment (the choices made here):

* The trace's time axis is the ``joint_states`` header stamp (simulation time, s), one trace
  sample per ``joint_states`` message (``grid="joint_states"``, the default): the measured
  ``q``, ``q_dot`` and applied ``tau`` are never interpolated.
* Topics without a header (``controller_state``, ``joint_reference``, ``payload``,
  ``manager_status``) carry only the recorder's receive time.  Receive times are mapped onto the
  stamp clock by interpolating the (receive time -> stamp) pairs of ``joint_states``, so the
  mapping holds even when the simulator runs slower or faster than real time.
* ``controller_state`` and ``joint_reference`` are then sampled with a causal zero-order hold:
  each trace sample takes the latest message received at or before it.  With a decimated
  ``controller_state`` the bounds, manifolds, sigmas and modes are held between its messages
  (lag <= one ``controller_state`` period plus transport latency, ~0.5 ms).  Before the first
  message, floats are NaN and the mode is -1 (unknown).
* ``grid="controller_state"`` instead puts one sample per ``controller_state`` message (the
  controller rate) and interpolates ``q``, ``q_dot`` and ``tau`` linearly between ``joint_states``.
* ``window="run"`` (default) keeps the samples from the first ``manager_status`` with state
  ``running`` (else the first ``joint_states``) to the instant the last waypoint was reached
  (else the end); ``t = 0`` at the start of the window.  ``window="all"`` keeps everything,
  ``t = 0`` at the first ``joint_states``.
* Waypoints: each distinct ``joint_reference`` is a target, its position is the forward
  kinematics of the reference; the start waypoint is the end effector at ``t = 0``.  Names come
  from ``manager_status`` (``active``/``reached``), else letters.  A waypoint's instant is its
  ``manager_status.reached`` time when that lies within the recorded stamps (same clock),
  else the mapped receive time of the first status reporting it.  The payload instant is the
  first ``payload`` message with a non-zero force.
"""

from __future__ import annotations

import json
import math
import os
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from .trace import Trace
from .two_link import TwoLinkParams, forward_kinematics

PathLike = Union[str, "os.PathLike[str]"]

#: controller_state fields this reader uses (docs/topics.md); the layout label gives their order
STATE_FIELDS = ("mode", "sigma_r", "sigma_c1", "sigma_c2", "l_upper", "l_lower", "eta_upper", "eta_lower",
                "nu", "tau")

_TS = None


def _typestore():
    global _TS
    if _TS is None:
        _TS = get_typestore(Stores.ROS2_JAZZY)
    return _TS


def topic_counts(bag_path: PathLike) -> Dict[str, int]:
    """Messages per topic in the bag (fully qualified names, e.g. ``/joint_states``)."""
    with Reader(os.fspath(bag_path)) as reader:
        return {name: info.msgcount for name, info in reader.topics.items()}


def _pick(topics: Sequence[str], name: str, namespace: Optional[str]) -> Optional[str]:
    """The bag topic for relative ``name``: ``/<namespace>/<name>`` or the only one ending in it."""
    if namespace is not None:
        full = "/" + "/".join(p for p in (namespace.strip("/"), name) if p)
        return full if full in topics else None
    if "/" + name in topics:
        return "/" + name
    cands = [t for t in topics if t.endswith("/" + name)]
    if len(cands) > 1:
        raise ValueError(f"several topics end in {name!r}: {sorted(cands)}; pass namespace=")
    return cands[0] if cands else None


def _read(reader: Reader, topic: Optional[str]) -> List[Tuple[int, object]]:
    """``(receive time ns, message)`` of one topic, in time order."""
    if topic is None:
        return []
    ts = _typestore()
    conns = [c for c in reader.connections if c.topic == topic]
    return [(t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages(connections=conns)]


def _vec2(values: Sequence[float]) -> Tuple[float, float]:
    v = list(values)[:2]
    return (float(v[0]), float(v[1])) if len(v) == 2 else (math.nan, math.nan)


class _Clock:
    """Maps recorder receive times (ns) onto the ``joint_states`` stamp clock (s)."""

    def __init__(self, recv_ns: np.ndarray, stamp_s: np.ndarray) -> None:
        order = np.argsort(recv_ns, kind="stable")
        self.origin_ns = int(recv_ns[order][0])
        # relative integer ns before the float conversion: epoch ns in float64 would lose 256 ns
        self.recv = (recv_ns[order].astype(np.int64) - self.origin_ns).astype(np.float64)
        self.stamp = stamp_s[order]

    def __call__(self, recv_ns: Union[int, np.ndarray]) -> np.ndarray:
        x = (np.asarray(recv_ns, dtype=np.int64) - self.origin_ns).astype(np.float64)
        out = np.interp(x, self.recv, self.stamp)
        before, after = x < self.recv[0], x > self.recv[-1]
        out = np.where(before, self.stamp[0] + (x - self.recv[0]) * 1e-9, out)
        return np.where(after, self.stamp[-1] + (x - self.recv[-1]) * 1e-9, out)


def _state_matrix(msg) -> Optional[Dict[str, np.ndarray]]:
    """``controller_state`` as ``{field: per-joint array}``; None if its layout is not N x K."""
    dims = msg.layout.dim
    data = np.asarray(msg.data, dtype=float)
    if len(dims) < 2:
        return None
    n, k = int(dims[0].size), int(dims[1].size)
    names = [s.strip() for s in dims[1].label.split(",")] if "," in dims[1].label else list(STATE_FIELDS)
    if n < 2 or len(names) != k or data.size < n * k:
        return None
    m = data[: n * k].reshape(n, k)
    return {name: m[:2, i] for i, name in enumerate(names)}


def _status_names(statuses: List[Tuple[float, dict]]) -> Tuple[List[str], Dict[str, Tuple[float, float]]]:
    """Target names in order and ``{name: (reported t_s, mapped receive time s)}`` of first report."""
    names: List[str] = []
    reached: Dict[str, Tuple[float, float]] = {}
    for t_map, st in statuses:
        active = st.get("active")
        if isinstance(active, str) and active and active not in names:
            names.append(active)
        rd = st.get("reached")
        if isinstance(rd, dict):
            for name, t_rep in sorted(rd.items(), key=lambda kv: float(kv[1])):
                if name not in names:
                    names.append(name)
                if name not in reached:
                    reached[name] = (float(t_rep), float(t_map))
    return names, reached


def read_trace(bag_path: PathLike, grid: str = "joint_states", window: str = "run",
               model: TwoLinkParams = TwoLinkParams(), namespace: Optional[str] = None) -> Trace:
    """Rebuild a :class:`Trace` from a bag; see the module docstring for the time alignment.

    Args:
        bag_path: bag directory (or its ``.mcap`` file).
        grid: ``"joint_states"`` (one sample per joint state) or ``"controller_state"``.
        window: ``"run"`` (running -> last waypoint) or ``"all"``.
        model: link lengths for the end-effector position (eq. 72).
        namespace: the robot namespace if the bag holds several (``"robot1"``).

    Raises:
        ValueError: no ``joint_states`` with positions, or a bad ``grid``/``window``.
    """
    if grid not in ("joint_states", "controller_state"):
        raise ValueError(f"grid must be 'joint_states' or 'controller_state', got {grid!r}")
    if window not in ("run", "all"):
        raise ValueError(f"window must be 'run' or 'all', got {window!r}")
    with Reader(os.fspath(bag_path)) as reader:
        topics = list(reader.topics)
        js = _read(reader, _pick(topics, "joint_states", namespace))
        cs = _read(reader, _pick(topics, "controller_state", namespace))
        ref = _read(reader, _pick(topics, "joint_reference", namespace))
        pay = _read(reader, _pick(topics, "payload", namespace))
        status = _read(reader, _pick(topics, "manager_status", namespace))

    js = [(t, m) for t, m in js if len(m.position) >= 2]
    if not js:
        raise ValueError(f"{os.fspath(bag_path)!r} has no joint_states with 2 positions")
    recv = np.array([t for t, _ in js], dtype=np.int64)
    stamp = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in js])
    if not np.all(np.diff(stamp) >= 0.0) or np.all(stamp == stamp[0]):
        stamp = (recv - recv[0]) * 1e-9  # unstamped or non-monotonic: fall back to the receive time
    clock = _Clock(recv, stamp)
    q = np.array([_vec2(m.position) for _, m in js])
    qd = np.array([_vec2(m.velocity) for _, m in js])
    eff = np.array([_vec2(m.effort) for _, m in js])

    states = [(t, s) for t, s in ((t, _state_matrix(m)) for t, m in cs) if s is not None]
    cs_t = clock(np.array([t for t, _ in states], dtype=np.int64)) if states else np.zeros(0)
    refs = [(t, _vec2(m.position)) for t, m in ref if len(m.position) >= 2]
    ref_t = clock(np.array([t for t, _ in refs], dtype=np.int64)) if refs else np.zeros(0)
    statuses: List[Tuple[float, dict]] = []
    for t, m in status:
        try:
            st = json.loads(m.data)
        except ValueError:
            continue
        if isinstance(st, dict):
            statuses.append((float(clock(t)), st))

    # events, still on the stamp clock
    t_running = next((t for t, st in statuses if st.get("state") == "running"), None)
    # the manager reports its time origin as a joint-state stamp: exact, no clock mapping needed
    t0_stamp = next((float(st["t0_stamp_s"]) for _, st in statuses
                     if isinstance(st.get("t0_stamp_s"), (int, float))), None)
    if t0_stamp is not None:
        t_running = t0_stamp
    names, reached = _status_names(statuses)
    span = (stamp[0] - 1e-6, stamp[-1] + 1e-6)
    if t0_stamp is not None:
        t_reached = {n: t0_stamp + rep for n, (rep, _) in reached.items()}
    else:
        t_reached = {n: (rep if span[0] <= rep <= span[1] else mapped) for n, (rep, mapped) in reached.items()}
    t_payload = None
    for t, m in pay:
        f = m.force
        if abs(f.x) + abs(f.y) + abs(f.z) > 0.0:
            t_payload = float(clock(t))
            break

    if window == "run":
        t_start = t_running if t_running is not None else float(stamp[0])
        t_stop = max(t_reached.values()) if t_reached else float(stamp[-1])
    else:
        t_start, t_stop = float(stamp[0]), float(stamp[-1])

    # the sample grid
    if grid == "joint_states":
        sel = (stamp >= t_start - 1e-9) & (stamp <= t_stop + 1e-9)
        tg = stamp[sel]
        qg, qdg, effg = q[sel], qd[sel], eff[sel]
    else:
        sel = (cs_t >= max(t_start, stamp[0]) - 1e-9) & (cs_t <= min(t_stop, stamp[-1]) + 1e-9)
        tg = cs_t[sel]
        interp = lambda a: np.column_stack([np.interp(tg, stamp, a[:, j]) for j in range(2)])  # noqa: E731
        qg, qdg, effg = interp(q), interp(qd), interp(eff)
    if tg.size == 0:
        raise ValueError(f"no samples between t = {t_start} s and {t_stop} s in {os.fspath(bag_path)!r}")

    def hold(times: np.ndarray) -> np.ndarray:
        """Index of the latest message at or before each grid time (-1: none yet)."""
        return np.searchsorted(times, tg + 1e-12, side="right") - 1

    nan2 = np.full(2, math.nan)
    k_cs = hold(cs_t)
    k_ref = hold(ref_t)

    def field_of(name: str, default: np.ndarray) -> np.ndarray:
        if not states:
            return np.tile(default, (tg.size, 1))
        stacked = np.array([s.get(name, default) for _, s in states], dtype=float).reshape(-1, 2)
        out = stacked[np.maximum(k_cs, 0)]
        out[k_cs < 0] = default
        return out

    mode = field_of("mode", np.array([-1.0, -1.0]))
    mode = np.where(np.isfinite(mode), mode, -1).astype(int)
    cols = {f: field_of(f, nan2) for f in ("sigma_r", "sigma_c1", "sigma_c2", "l_upper", "l_lower",
                                             "eta_upper", "eta_lower", "tau")}
    if not np.any(np.isfinite(effg)):
        effg = cols["tau"]  # no effort in joint_states: use the commanded torque
    w = np.array([refs[k][1] if k >= 0 else (math.nan, math.nan) for k in k_ref]).reshape(-1, 2)

    # waypoints: start = end effector at t_start, then one per distinct reference
    targets: List[Tuple[float, float]] = []
    for _, qr in refs:
        if not targets or max(abs(qr[0] - targets[-1][0]), abs(qr[1] - targets[-1][1])) > 1e-9:
            targets.append(qr)
    target_names = list(names[: len(targets)])
    for i in range(len(target_names), len(targets)):
        target_names.append(chr(ord("B") + i))
    first = target_names[0] if target_names else "B"
    start_name = chr(ord(first) - 1) if len(first) == 1 and first.isalpha() and first not in "Aa" else "start"
    wp_names = [start_name] + target_names
    wp_xy = [forward_kinematics(qg[0, 0], qg[0, 1], model)] + [forward_kinematics(a, b, model) for a, b in targets]

    trace = Trace.empty(wp_names, wp_xy)
    t0 = t_start if window == "run" else float(stamp[0])
    for i in range(tg.size):
        q1, q2 = float(qg[i, 0]), float(qg[i, 1])
        row = lambda a: (float(a[i, 0]), float(a[i, 1]))  # noqa: E731
        trace.append(float(tg[i] - t0), (q1, q2), row(qdg), row(w), row(cols["l_upper"]), row(cols["l_lower"]),
                     row(cols["eta_upper"]), row(cols["eta_lower"]), row(effg), (int(mode[i, 0]), int(mode[i, 1])),
                     row(cols["sigma_r"]), row(cols["sigma_c1"]), row(cols["sigma_c2"]),
                     forward_kinematics(q1, q2, model))
    trace.t_payload = None if t_payload is None else t_payload - t0
    trace.t_waypoints = {n: t - t0 for n, t in t_reached.items()}
    return trace


def write_trace_bag(trace: Trace, bag_path: PathLike, t0_ns: int = 1_700_000_000_000_000_000,
                    controller_decimation: int = 1, namespace: str = "") -> Dict[str, int]:
    """Write ``trace`` as the topics of a ROS run (docs/topics.md layouts) into a new MCAP bag.

    For replaying an offline run in Foxglove/PlotJuggler and for testing :func:`read_trace`.
    ``joint_states`` are stamped with the trace time; every message's receive time is
    ``t0_ns + t``; ``controller_state`` is written every ``controller_decimation`` samples;
    ``manager_status`` is written at ``running``, at each waypoint reached and at ``done``.
    Returns the messages written per topic.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    if len(trace) == 0:
        raise ValueError("the trace has no samples")
    if controller_decimation < 1:
        raise ValueError(f"controller_decimation must be >= 1, got {controller_decimation!r}")
    ts = _typestore()
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    JointState, F64 = T["sensor_msgs/msg/JointState"], T["std_msgs/msg/Float64MultiArray"]
    Layout, Dim = T["std_msgs/msg/MultiArrayLayout"], T["std_msgs/msg/MultiArrayDimension"]
    String, Wrench, Vector3 = T["std_msgs/msg/String"], T["geometry_msgs/msg/Wrench"], T["geometry_msgs/msg/Vector3"]
    prefix = "/" + namespace.strip("/") if namespace.strip("/") else ""
    names = ["joint1", "joint2"]
    k_fields = len(STATE_FIELDS)
    layout = Layout(dim=[Dim(label="joint", size=2, stride=2 * k_fields),
                         Dim(label=",".join(STATE_FIELDS), size=k_fields, stride=1)], data_offset=0)
    counts: Dict[str, int] = {}
    with Writer(os.fspath(bag_path), version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for topic, msgtype in (("joint_states", "sensor_msgs/msg/JointState"),
                               ("controller_state", "std_msgs/msg/Float64MultiArray"),
                               ("joint_reference", "sensor_msgs/msg/JointState"),
                               ("payload", "geometry_msgs/msg/Wrench"),
                               ("manager_status", "std_msgs/msg/String")):
            conns[topic] = (writer.add_connection(f"{prefix}/{topic}", msgtype, typestore=ts), msgtype)
            counts[f"{prefix}/{topic}"] = 0

        def put(topic: str, t_s: float, msg: object) -> None:
            conn, msgtype = conns[topic]
            writer.write(conn, t0_ns + int(round(t_s * 1e9)), ts.serialize_cdr(msg, msgtype))
            counts[f"{prefix}/{topic}"] += 1

        def status(state: str, t_s: float, reached: Dict[str, float], active: str) -> None:
            put("manager_status", t_s, String(data=json.dumps(
                {"state": state, "active": active, "reached": reached, "t_s": t_s})))

        targets = trace.waypoint_names[1:]
        events = sorted(trace.t_waypoints.items(), key=lambda kv: kv[1])
        reached: Dict[str, float] = {}
        status("running", trace.t[0], {}, targets[0] if targets else "")
        last_w = None
        payload_done = False
        for k, t in enumerate(trace.t):
            while events and events[0][1] <= t:
                name, tw = events.pop(0)
                reached[name] = tw
                nxt = [n for n in targets if n not in reached]
                status("done" if not nxt else "running", tw, dict(reached), nxt[0] if nxt else name)
            if trace.t_payload is not None and not payload_done and trace.t_payload <= t:
                put("payload", trace.t_payload, Wrench(force=Vector3(x=0.0, y=-1.0, z=0.0),
                                                       torque=Vector3(x=0.0, y=0.0, z=0.0)))
                payload_done = True
            if trace.w[k] != last_w:
                last_w = trace.w[k]
                put("joint_reference", t, JointState(
                    header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""), name=names,
                    position=np.array(trace.w[k], dtype=float), velocity=np.zeros(0), effort=np.zeros(0)))
            sec = int(math.floor(t))
            put("joint_states", t, JointState(
                header=Header(stamp=Time(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=""), name=names,
                position=np.array(trace.q[k], dtype=float), velocity=np.array(trace.q_dot[k], dtype=float),
                effort=np.array(trace.tau[k], dtype=float)))
            if k % controller_decimation == 0:
                rows = [[trace.mode[k][j], trace.sigma_r[k][j], trace.sigma_c1[k][j], trace.sigma_c2[k][j],
                         trace.l_upper[k][j], trace.l_lower[k][j], trace.eta_upper[k][j], trace.eta_lower[k][j],
                         0.0, trace.tau[k][j]] for j in range(2)]
                put("controller_state", t, F64(layout=layout, data=np.array(rows, dtype=float).ravel()))
        for name, tw in events:  # reached after the last sample
            reached[name] = tw
            status("done", tw, dict(reached), name)
    return counts
