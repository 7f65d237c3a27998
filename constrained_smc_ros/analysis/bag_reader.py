"""Read a rosbag2 bag of a ROS run (recorded by ``run_recorder``) back into a :class:`Trace`.

(:mod:`constrained_smc_ros.analysis.bag_writer` writes a :class:`Trace` as such a bag.)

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
* Joints (any N): the controlled joints, in command order, are taken from the first source that
  names them: the ``joints`` of ``manager_status``; else the names of the first
  ``joint_reference`` (the manager publishes the controlled joints in command order); else the
  controller's ``/diagnostics`` (its ``bound.<joint>.upper`` keys, in its joint order); else every
  name of the first ``joint_states``.  Each ``joint_states`` message is read by name, so extra
  joints (a gripper's) are ignored; a message in which a controlled joint is missing or named
  twice, or that has fewer positions than names, is skipped.  ``controller_state`` must have one
  row per controlled joint (``N = len(data) // 10``); with another count it is left out (a
  warning), so bounds, manifolds and modes are unknown.
* Two-link paper trace or joint-space trace: with two joints and a ``manager_status`` that does
  not say ``"waypoint_space": "joint"``, the trace is the paper's (the end effector and the
  waypoints in Cartesian coordinates by the forward kinematics of ``model``, eq. 72; Fig. 2).
  Otherwise the waypoints are kept in joint space (``Trace.waypoint_q``) and there is no end
  effector position.
* Waypoints: each distinct ``joint_reference`` is a target; the start waypoint is the measured
  position at ``t = 0`` (named ``A`` before a ``B`` in the paper's trace, else ``start``, as the
  joint-space sequencer names it).  Names come from ``manager_status`` (``active``/``reached``),
  else letters.  A waypoint's instant is its ``manager_status.reached`` time when that lies
  within the recorded stamps (same clock), else the mapped receive time of the first status
  reporting it.  The payload instant is the first ``payload`` message with a non-zero force; its
  link is the status's ``payload_link``.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from constrained_smc_ros.analysis.trace import Trace
from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.core.joint_names import joint_indices
from constrained_smc_ros.core.sequencers import START_NAME
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, forward_kinematics

PathLike = Union[str, "os.PathLike[str]"]


_TS = None


def typestore():
    """The ROS 2 Jazzy message types (built once)."""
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
    ts = typestore()
    conns = [c for c in reader.connections if c.topic == topic]
    return [(t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages(connections=conns)]


def diagnostic_values(bag_path: PathLike, status_name: str = "constrained SMC",
                      namespace: Optional[str] = None) -> List[Tuple[int, Dict[str, str]]]:
    """``(receive time ns, {key: value})`` of every ``/diagnostics`` status whose name contains
    ``status_name`` (default: the controller's), in time order; ``namespace`` selects the statuses
    whose ``hardware_id`` is that namespace (the controller puts its namespace there)."""
    with Reader(os.fspath(bag_path)) as reader:
        diags = _read(reader, "/diagnostics" if "/diagnostics" in reader.topics else None)
    want = None if namespace is None else "/" + namespace.strip("/")
    return [(t, {kv.key: kv.value for kv in st.values}) for t, msg in diags for st in msg.status
            if status_name in st.name and (want is None or st.hardware_id == want)]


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


def _state_matrix(msg, n_joints: int) -> Optional[Dict[str, np.ndarray]]:
    """``controller_state`` as ``{field: per-joint array}``; None if it is not ``n_joints`` rows
    of the fields named in its layout (or of :data:`STATE_FIELDS` without a layout)."""
    dims = msg.layout.dim
    data = np.asarray(msg.data, dtype=float)
    if len(dims) >= 2:
        n, k = int(dims[0].size), int(dims[1].size)
        names = [s.strip() for s in dims[1].label.split(",")] if "," in dims[1].label else list(STATE_FIELDS)
    else:
        k = len(STATE_FIELDS)
        n, names = data.size // k, list(STATE_FIELDS)
    if n != n_joints or len(names) != k or data.size < n * k:
        return None
    m = data[: n * k].reshape(n, k)
    return {name: m[:, i] for i, name in enumerate(names)}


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


def _diagnostic_joints(diags: List[Tuple[int, object]]) -> Optional[List[str]]:
    """The controller's joints from its diagnostics (``bound.<joint>.upper`` keys, in order)."""
    for _, msg in diags:
        for status in msg.status:
            joints = [kv.key[len("bound."):-len(".upper")] for kv in status.values
                      if kv.key.startswith("bound.") and kv.key.endswith(".upper")]
            if joints:
                return joints
    return None


def _controlled_joints(statuses: List[Tuple[float, dict]], ref, diags, js) -> List[str]:
    """The controlled joints in command order (the module docstring's rule)."""
    for _, st in statuses:
        joints = st.get("joints")
        if isinstance(joints, list) and joints and all(isinstance(j, str) for j in joints):
            return list(joints)
    for _, m in ref:
        if len(m.name) and len(m.name) == len(m.position):
            return list(m.name)
    from_diag = _diagnostic_joints(diags)
    if from_diag:
        return from_diag
    for _, m in js:
        if len(m.name):
            return list(m.name)
    return []


class _Selector:
    """Rows of the controlled joints, by name, from JointState messages (indices cached per name list)."""

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = list(joints)
        self._cache: Dict[Tuple[str, ...], Optional[Tuple[int, ...]]] = {}

    def index(self, msg) -> Optional[Tuple[int, ...]]:
        key = tuple(msg.name)
        if key not in self._cache:
            try:
                self._cache[key] = joint_indices(key, self.joints) if key else None
            except ValueError:
                self._cache[key] = None
        return self._cache[key]

    @staticmethod
    def pick(values, idx: Tuple[int, ...], n_names: int) -> np.ndarray:
        """``values[idx]``, or NaN where the message does not carry that array in full."""
        if len(values) != n_names:
            return np.full(len(idx), math.nan)
        return np.asarray(values, dtype=float)[list(idx)]


class _Topics:
    """The messages of one robot's topics in a bag, ``(receive time ns, message)`` each, in time order."""

    def __init__(self, bag_path: PathLike, namespace: Optional[str]) -> None:
        with Reader(os.fspath(bag_path)) as reader:
            topics = list(reader.topics)
            self.joint_states = _read(reader, _pick(topics, "joint_states", namespace))
            self.controller_state = _read(reader, _pick(topics, "controller_state", namespace))
            self.joint_reference = _read(reader, _pick(topics, "joint_reference", namespace))
            self.payload = _read(reader, _pick(topics, "payload", namespace))
            self.manager_status = _read(reader, _pick(topics, "manager_status", namespace))
            self.diagnostics = _read(reader, "/diagnostics" if "/diagnostics" in topics else None)

    def statuses(self) -> List[Tuple[int, dict]]:
        """``(receive time ns, status)`` of every ``manager_status`` that is a JSON object."""
        out: List[Tuple[int, dict]] = []
        for t, m in self.manager_status:
            try:
                st = json.loads(m.data)
            except ValueError:
                continue
            if isinstance(st, dict):
                out.append((t, st))
        return out


class _Measured:
    """The ``joint_states`` of the controlled joints: stamps (s), the clock mapping receive times
    onto them, and ``q``, ``q_dot``, ``tau`` (one row per message, one column per joint)."""

    def __init__(self, js_all: List[Tuple[int, object]], sel: _Selector, bag_path: PathLike) -> None:
        k = len(sel.joints)
        js = []
        for t, m in js_all:
            idx = sel.index(m)
            if idx is not None and len(m.position) == len(m.name):
                js.append((t, m, idx))
        if not js:
            raise ValueError(f"{os.fspath(bag_path)!r} has no joint_states with positions of the joints {sel.joints}")
        recv = np.array([t for t, _, _ in js], dtype=np.int64)
        stamp = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m, _ in js])
        if not np.all(np.diff(stamp) >= 0.0) or np.all(stamp == stamp[0]):
            stamp = (recv - recv[0]) * 1e-9  # unstamped or non-monotonic: fall back to the receive time
        self.stamp = stamp
        self.clock = _Clock(recv, stamp)
        self.q = np.array([sel.pick(m.position, i, len(m.name)) for _, m, i in js]).reshape(-1, k)
        self.qd = np.array([sel.pick(m.velocity, i, len(m.name)) for _, m, i in js]).reshape(-1, k)
        self.eff = np.array([sel.pick(m.effort, i, len(m.name)) for _, m, i in js]).reshape(-1, k)


def _references(ref: List[Tuple[int, object]], sel: _Selector, k: int) -> List[Tuple[int, Tuple[float, ...]]]:
    """``(receive time ns, set-point rad per controlled joint)`` of each usable ``joint_reference``
    (named, or unnamed with one position per controlled joint)."""
    refs: List[Tuple[int, Tuple[float, ...]]] = []
    for t, m in ref:
        if len(m.position) != len(m.name) and not (len(m.name) == 0 and len(m.position) == k):
            continue
        idx = sel.index(m) if len(m.name) else tuple(range(k))
        if idx is not None:
            refs.append((t, tuple(float(m.position[i]) for i in idx)))
    return refs


class _Events:
    """What the manager reported, on the stamp clock (s): the running instant, the target names,
    the instants the waypoints were reached and the payload was picked up, and the trace's kind."""

    def __init__(self, statuses: List[Tuple[float, dict]], payload: List[Tuple[int, object]], clock: _Clock,
                 stamp: np.ndarray, k: int) -> None:
        self.t_running = next((t for t, st in statuses if st.get("state") == "running"), None)
        # the manager reports its time origin as a joint-state stamp: exact, no clock mapping needed
        t0_stamp = next((float(st["t0_stamp_s"]) for _, st in statuses
                         if isinstance(st.get("t0_stamp_s"), (int, float))), None)
        if t0_stamp is not None:
            self.t_running = t0_stamp
        self.names, reached = _status_names(statuses)
        span = (stamp[0] - 1e-6, stamp[-1] + 1e-6)
        if t0_stamp is not None:
            self.t_reached = {n: t0_stamp + rep for n, (rep, _) in reached.items()}
        else:
            self.t_reached = {n: (rep if span[0] <= rep <= span[1] else mapped)
                              for n, (rep, mapped) in reached.items()}
        self.t_payload = None
        for t, m in payload:
            f = m.force
            if abs(f.x) + abs(f.y) + abs(f.z) > 0.0:
                self.t_payload = float(clock(t))
                break
        space = next((st["waypoint_space"] for _, st in statuses if isinstance(st.get("waypoint_space"), str)), None)
        self.payload_link = next((st["payload_link"] for _, st in statuses
                                  if isinstance(st.get("payload_link"), str)), None)
        self.cartesian = k == 2 and space in (None, "cartesian")

    def window(self, window: str, stamp: np.ndarray) -> Tuple[float, float]:
        """``(t_start, t_stop)`` of the module docstring's ``window`` rule, stamp clock (s)."""
        if window == "run":
            t_start = self.t_running if self.t_running is not None else float(stamp[0])
            t_stop = max(self.t_reached.values()) if self.t_reached else float(stamp[-1])
            return t_start, t_stop
        return float(stamp[0]), float(stamp[-1])


def _sample_grid(grid: str, meas: _Measured, cs_t: np.ndarray, t_start: float, t_stop: float
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The grid times (s) and ``q``, ``q_dot``, ``tau`` on them (joint_states rows, or interpolated
    at the ``controller_state`` times)."""
    stamp, k = meas.stamp, meas.q.shape[1]
    if grid == "joint_states":
        keep = (stamp >= t_start - 1e-9) & (stamp <= t_stop + 1e-9)
        return stamp[keep], meas.q[keep], meas.qd[keep], meas.eff[keep]
    keep = (cs_t >= max(t_start, stamp[0]) - 1e-9) & (cs_t <= min(t_stop, stamp[-1]) + 1e-9)
    tg = cs_t[keep]

    def interp(a: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(tg, stamp, a[:, j]) for j in range(k)])

    return tg, interp(meas.q), interp(meas.qd), interp(meas.eff)


def _hold(times: np.ndarray, tg: np.ndarray) -> np.ndarray:
    """Index of the latest message at or before each grid time (-1: none yet)."""
    return np.searchsorted(times, tg + 1e-12, side="right") - 1


def _held_fields(states: List[Tuple[int, Dict[str, np.ndarray]]], k_cs: np.ndarray, k: int
                 ) -> Tuple[np.ndarray, Dict[str, np.ndarray]]:
    """The modes (-1: unknown) and the float fields of ``controller_state`` held on the grid."""
    size = k_cs.size
    nan_k = np.full(k, math.nan)

    def field_of(name: str, default: np.ndarray) -> np.ndarray:
        if not states:
            return np.tile(default, (size, 1))
        stacked = np.array([s.get(name, default) for _, s in states], dtype=float).reshape(-1, k)
        out = stacked[np.maximum(k_cs, 0)]
        out[k_cs < 0] = default
        return out

    mode = field_of("mode", np.full(k, -1.0))
    mode = np.where(np.isfinite(mode), mode, -1).astype(int)
    cols = {f: field_of(f, nan_k) for f in ("sigma_r", "sigma_c1", "sigma_c2", "l_upper", "l_lower",
                                             "eta_upper", "eta_lower", "tau")}
    cols["position_limited"] = field_of("position_limited", np.zeros(k))  # 0 in bags without the field
    return mode, cols


def _waypoints(refs: List[Tuple[int, Tuple[float, ...]]], names: List[str], cartesian: bool
               ) -> Tuple[List[str], List[Tuple[float, ...]]]:
    """The waypoint names (the start first) and the targets: one per distinct reference."""
    targets: List[Tuple[float, ...]] = []
    for _, qr in refs:
        if not targets or max(abs(a - b) for a, b in zip(qr, targets[-1])) > 1e-9:
            targets.append(qr)
    target_names = list(names[: len(targets)])
    for i in range(len(target_names), len(targets)):
        target_names.append(chr(ord("B") + i))
    first = target_names[0] if target_names else "B"
    start_name = START_NAME
    if cartesian and len(first) == 1 and first.isalpha() and first not in "Aa":
        start_name = chr(ord(first) - 1)
    return [start_name] + target_names, targets


def read_trace(bag_path: PathLike, grid: str = "joint_states", window: str = "run",
               model: TwoLinkParams = TwoLinkParams(), namespace: Optional[str] = None) -> Trace:
    """Rebuild a :class:`Trace` of N joints from a bag; see the module docstring for the joint
    names, the time alignment and the two kinds of trace.

    Args:
        bag_path: bag directory (or its ``.mcap`` file).
        grid: ``"joint_states"`` (one sample per joint state) or ``"controller_state"``.
        window: ``"run"`` (running -> last waypoint) or ``"all"``.
        model: link lengths for the end-effector position of the paper's trace (eq. 72).
        namespace: the robot namespace if the bag holds several (``"robot1"``).

    Raises:
        ValueError: no ``joint_states`` with positions of the controlled joints, or a bad
            ``grid``/``window``.
    """
    if grid not in ("joint_states", "controller_state"):
        raise ValueError(f"grid must be 'joint_states' or 'controller_state', got {grid!r}")
    if window not in ("run", "all"):
        raise ValueError(f"window must be 'run' or 'all', got {window!r}")
    bag = _Topics(bag_path, namespace)
    statuses_raw = bag.statuses()
    joints = _controlled_joints([(0.0, st) for _, st in statuses_raw], bag.joint_reference, bag.diagnostics,
                                bag.joint_states)
    k = len(joints)
    sel = _Selector(joints)
    meas = _Measured(bag.joint_states, sel, bag_path)
    stamp, clock = meas.stamp, meas.clock

    states = [(t, s) for t, s in ((t, _state_matrix(m, k)) for t, m in bag.controller_state) if s is not None]
    if bag.controller_state and not states:
        warnings.warn(f"controller_state of {os.fspath(bag_path)!r} does not have one row per joint of {joints}: "
                      "bounds, manifolds and modes left out", stacklevel=2)
    cs_t = clock(np.array([t for t, _ in states], dtype=np.int64)) if states else np.zeros(0)
    refs = _references(bag.joint_reference, sel, k)
    ref_t = clock(np.array([t for t, _ in refs], dtype=np.int64)) if refs else np.zeros(0)
    events = _Events([(float(clock(t)), st) for t, st in statuses_raw], bag.payload, clock, stamp, k)
    cartesian = events.cartesian
    t_start, t_stop = events.window(window, stamp)

    tg, qg, qdg, effg = _sample_grid(grid, meas, cs_t, t_start, t_stop)
    if tg.size == 0:
        raise ValueError(f"no samples between t = {t_start} s and {t_stop} s in {os.fspath(bag_path)!r}")
    mode, cols = _held_fields(states, _hold(cs_t, tg), k)
    if not np.any(np.isfinite(effg)):
        effg = cols["tau"]  # no effort in joint_states: use the commanded torque
    nan_k = tuple(np.full(k, math.nan))
    w = np.array([refs[i][1] if i >= 0 else nan_k for i in _hold(ref_t, tg)]).reshape(-1, k)

    # waypoints: the start = measured position at t_start, then one per distinct reference
    wp_names, targets = _waypoints(refs, events.names, cartesian)
    start_q = tuple(float(v) for v in qg[0])
    if cartesian:
        wp_xy = [forward_kinematics(start_q[0], start_q[1], model)] + [forward_kinematics(a, b, model)
                                                                       for a, b in targets]
        trace = Trace.empty(wp_names, wp_xy, joint_names=joints, waypoint_q=[start_q] + targets)
    else:
        trace = Trace.empty(wp_names, [], joint_names=joints, waypoint_q=[start_q] + targets)
    trace.payload_link = events.payload_link
    t0 = t_start if window == "run" else float(stamp[0])
    tl = (tg - t0).tolist()
    rows = {name: [tuple(r) for r in a.tolist()] for name, a in (
        ("q", qg), ("qd", qdg), ("w", w), ("tau", effg),
        *((f, cols[f]) for f in cols if f not in ("tau", "position_limited")))}
    trace.position_limited = [tuple(r) for r in np.nan_to_num(cols["position_limited"]).astype(int).tolist()]
    modes = [tuple(r) for r in mode.tolist()]
    for i in range(tg.size):
        qi = rows["q"][i]
        ee = forward_kinematics(qi[0], qi[1], model) if cartesian else None
        trace.append(tl[i], qi, rows["qd"][i], rows["w"][i], rows["l_upper"][i], rows["l_lower"][i],
                     rows["eta_upper"][i], rows["eta_lower"][i], rows["tau"][i], modes[i],
                     rows["sigma_r"][i], rows["sigma_c1"][i], rows["sigma_c2"][i], ee)
    trace.t_payload = None if events.t_payload is None else events.t_payload - t0
    trace.t_waypoints = {n: t - t0 for n, t in events.t_reached.items()}
    return trace


def robot_description(bag_path: PathLike, namespace: Optional[str] = None) -> Optional[str]:
    """The last ``robot_description`` (URDF text) recorded in the bag, or None."""
    with Reader(os.fspath(bag_path)) as reader:
        msgs = _read(reader, _pick(list(reader.topics), "robot_description", namespace))
    return msgs[-1][1].data if msgs else None
