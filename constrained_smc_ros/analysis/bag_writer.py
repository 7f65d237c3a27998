"""Write a :class:`Trace` as the topics of a ROS run (the layouts of docs/topics.md) into an MCAP bag.

For replaying an offline run in Foxglove/PlotJuggler and for testing
:func:`~constrained_smc_ros.analysis.bag_reader.read_trace`, which reads such a bag back.
"""

from __future__ import annotations

import json
import math
import os
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from constrained_smc_ros.analysis.bag_reader import typestore
from constrained_smc_ros.analysis.trace import Trace
from constrained_smc_ros.core.controller_state import STATE_FIELDS

PathLike = Union[str, "os.PathLike[str]"]

#: the topics of a run, relative to the namespace, and their message types
_TOPICS = (("joint_states", "sensor_msgs/msg/JointState"),
           ("controller_state", "std_msgs/msg/Float64MultiArray"),
           ("joint_reference", "sensor_msgs/msg/JointState"),
           ("payload", "geometry_msgs/msg/Wrench"),
           ("manager_status", "std_msgs/msg/String"))


class _RunWriter:
    """The messages of one run, written into an open bag ``writer``; counts them per topic."""

    def __init__(self, writer, trace: Trace, t0_ns: int, namespace: str, extra_joints: Sequence[str]) -> None:
        self.ts = ts = typestore()
        self.T = ts.types
        self.writer = writer
        self.trace = trace
        self.t0_ns = t0_ns
        self.prefix = "/" + namespace.strip("/") if namespace.strip("/") else ""
        n = trace.n_joints
        self.names = list(trace.joint_names) if trace.joint_names else [f"joint{j + 1}" for j in range(n)]
        self.extra = [str(e) for e in extra_joints]
        self.cartesian = trace.is_paper_two_link
        k_fields = len(STATE_FIELDS)
        layout_t, dim_t = self.T["std_msgs/msg/MultiArrayLayout"], self.T["std_msgs/msg/MultiArrayDimension"]
        self.layout = layout_t(dim=[dim_t(label="joint", size=n, stride=n * k_fields),
                                    dim_t(label=",".join(STATE_FIELDS), size=k_fields, stride=1)], data_offset=0)
        self.counts: Dict[str, int] = {}
        self.conns = {}
        for topic, msgtype in _TOPICS:
            self.conns[topic] = (writer.add_connection(f"{self.prefix}/{topic}", msgtype, typestore=ts), msgtype)
            self.counts[f"{self.prefix}/{topic}"] = 0

    def put(self, topic: str, t_s: float, msg: object) -> None:
        """Write ``msg`` on ``topic`` received at ``t0_ns + t_s``."""
        conn, msgtype = self.conns[topic]
        self.writer.write(conn, self.t0_ns + int(round(t_s * 1e9)), self.ts.serialize_cdr(msg, msgtype))
        self.counts[f"{self.prefix}/{topic}"] += 1

    def robot_description(self, urdf: str) -> None:
        """The URDF once, at the trace's first instant."""
        conn = self.writer.add_connection(f"{self.prefix}/robot_description", "std_msgs/msg/String",
                                          typestore=self.ts)
        self.writer.write(conn, self.t0_ns + int(round(self.trace.t[0] * 1e9)),
                          self.ts.serialize_cdr(self.T["std_msgs/msg/String"](data=urdf), "std_msgs/msg/String"))
        self.counts[f"{self.prefix}/robot_description"] = 1

    def status(self, state: str, t_s: float, reached: Dict[str, float], active: str) -> None:
        """A ``manager_status`` (JSON) at ``t_s``."""
        self.put("manager_status", t_s, self.T["std_msgs/msg/String"](data=json.dumps(
            {"state": state, "active": active, "reached": reached, "t_s": t_s, "joints": self.names,
             "waypoint_space": "cartesian" if self.cartesian else "joint",
             "payload_link": self.trace.payload_link})))

    def payload(self) -> None:
        """The payload message at ``trace.t_payload``: any non-zero force."""
        vector3 = self.T["geometry_msgs/msg/Vector3"]
        marker = (0.0, -1.0, 0.0) if self.cartesian else (0.0, 0.0, -1.0)
        self.put("payload", self.trace.t_payload, self.T["geometry_msgs/msg/Wrench"](
            force=vector3(x=marker[0], y=marker[1], z=marker[2]), torque=vector3(x=0.0, y=0.0, z=0.0)))

    def _joint_state(self, names: List[str], position, velocity, effort, stamp: Tuple[int, int]) -> object:
        T = self.T
        header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=stamp[0], nanosec=stamp[1]),
                                          frame_id="")
        return T["sensor_msgs/msg/JointState"](header=header, name=names, position=position, velocity=velocity,
                                               effort=effort)

    def reference(self, t_s: float, w: Sequence[float]) -> None:
        """A ``joint_reference`` (unstamped) with the set-points ``w`` (rad)."""
        self.put("joint_reference", t_s, self._joint_state(self.names, np.array(w, dtype=float), np.zeros(0),
                                                           np.zeros(0), (0, 0)))

    def sample(self, k: int, with_state: bool) -> None:
        """The ``joint_states`` of sample ``k`` (stamped with its time, the extra joints first at 0)
        and, if ``with_state``, its ``controller_state``."""
        tr = self.trace
        t = tr.t[k]
        zeros = [0.0] * len(self.extra)

        def array(values: Sequence[float]) -> np.ndarray:
            return np.array(list(zeros) + list(values), dtype=float)

        sec = int(math.floor(t))
        self.put("joint_states", t, self._joint_state(self.extra + self.names, array(tr.q[k]), array(tr.q_dot[k]),
                                                      array(tr.tau[k]), (sec, int(round((t - sec) * 1e9)))))
        if with_state:
            limited = tr.position_limited[k] if tr.position_limited else (0,) * tr.n_joints
            rows = [[tr.mode[k][j], tr.sigma_r[k][j], tr.sigma_c1[k][j], tr.sigma_c2[k][j],
                     tr.l_upper[k][j], tr.l_lower[k][j], tr.eta_upper[k][j], tr.eta_lower[k][j],
                     0.0, tr.tau[k][j], float(limited[j])] for j in range(tr.n_joints)]  # nu: not in a Trace
            self.put("controller_state", t, self.T["std_msgs/msg/Float64MultiArray"](
                layout=self.layout, data=np.array(rows, dtype=float).ravel()))


def write_trace_bag(trace: Trace, bag_path: PathLike, t0_ns: int = 1_700_000_000_000_000_000,
                    controller_decimation: int = 1, namespace: str = "",
                    extra_joints: Sequence[str] = (), robot_description: Optional[str] = None) -> Dict[str, int]:
    """Write ``trace`` as the topics of a ROS run (docs/topics.md layouts) into a new MCAP bag.

    Joints: ``trace.joint_names``, or ``joint1`` .. ``jointN``.  ``joint_states`` are stamped with
    the trace time and carry ``extra_joints`` first (position, velocity, effort 0: a gripper's
    joints that a reader must skip); every message's receive time is ``t0_ns + t``;
    ``controller_state`` (N rows of :data:`STATE_FIELDS`) is written every
    ``controller_decimation`` samples; ``manager_status`` is written at ``running``, at each
    waypoint reached and at ``done``, with the joints, the waypoint space (``cartesian`` for the
    paper's trace, else ``joint``) and the payload link; ``robot_description`` (a URDF), if
    given, once at the start.  Returns the messages written per topic.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    if len(trace) == 0:
        raise ValueError("the trace has no samples")
    if controller_decimation < 1:
        raise ValueError(f"controller_decimation must be >= 1, got {controller_decimation!r}")
    with Writer(os.fspath(bag_path), version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        run = _RunWriter(writer, trace, t0_ns, namespace, extra_joints)
        if robot_description is not None:
            run.robot_description(robot_description)
        targets = trace.waypoint_names[1:]
        events = sorted(trace.t_waypoints.items(), key=lambda kv: kv[1])
        reached: Dict[str, float] = {}
        run.status("running", trace.t[0], {}, targets[0] if targets else "")
        last_w = None
        payload_done = False
        for k, t in enumerate(trace.t):
            while events and events[0][1] <= t:
                name, tw = events.pop(0)
                reached[name] = tw
                nxt = [w for w in targets if w not in reached]
                run.status("done" if not nxt else "running", tw, dict(reached), nxt[0] if nxt else name)
            if trace.t_payload is not None and not payload_done and trace.t_payload <= t:
                run.payload()
                payload_done = True
            if trace.w[k] != last_w:
                last_w = trace.w[k]
                run.reference(t, trace.w[k])
            run.sample(k, k % controller_decimation == 0)
        for name, tw in events:  # reached after the last sample
            reached[name] = tw
            run.status("done", tw, dict(reached), name)
    return run.counts
