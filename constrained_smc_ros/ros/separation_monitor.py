"""``separation_monitor``: velocity bounds from the distance of the arm to each person.

Reads ``joint_states`` (the controlled ``joints`` by name), ``people`` (geometry_msgs/PoseArray:
one pose per tracked person, positions in the robot's base frame) and the URDF (the
``robot_description`` parameter or the latched topic).  Every ``1/rate_hz`` s it runs
:func:`~constrained_smc_ros.core.separation.separation_bounds` on the newest of each and publishes
the 2N bounds (rad/s, 0 = stop) on ``velocity_bounds_separation``, a bound source of its own for
the controller.  No people message for ``stale_timeout_s`` (or none yet): every bound 0 and ERROR
in ``/diagnostics``; an empty PoseArray means nobody is there.  Once a second it publishes the
run's figures as it saw them (least separation and margin, time moving inside S_p(0), time
slowed and stopped) as JSON on ``separation_status`` (latched), which the manager's summary
carries.  The law: docs/separation.md.

Run: ``python -m constrained_smc_ros.separation_monitor --ros-args -p joints:='[...]'``.
"""

from __future__ import annotations

import json
import math
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from constrained_smc_ros.core.separation import Person, protective_distance, separation_bounds
from constrained_smc_ros.core.separation_figures import SeparationFigures, slowed_by
from constrained_smc_ros.parameters.separation_monitor import SEPARATION_MONITOR, separation_monitor_config
from constrained_smc_ros.parameters.shared import velocity_ceiling
from constrained_smc_ros.ros.inputs import InputTopic, diagnostic_array
from constrained_smc_ros.ros.params import declare_params
from constrained_smc_ros.ros.qos import QOS_LATCHED, QOS_STREAM
from constrained_smc_ros.ros.spin import run_node

OK, WARN, ERROR = 0, 1, 2


class SeparationMonitor(Node):
    """The monitor: inputs kept newest-only, one update per timer tick."""

    def __init__(self) -> None:
        super().__init__("separation_monitor")
        cfg = separation_monitor_config(declare_params(self, SEPARATION_MONITOR.params))
        self.cfg = cfg
        self.joints = list(cfg.joints)
        self._model = None
        self._frames = ()
        self._ceiling: List[float] = []
        self._q: Optional[List[float]] = None
        self._people: Optional[List[Person]] = None
        self._t_people = -math.inf  # monotonic time of the newest people message (s)
        self._error = "waiting for robot_description"
        self._last = None
        self._updates = 0
        self._qd: List[float] = []
        self.figures = SeparationFigures(cfg.law)
        self._pub = self.create_publisher(Float64MultiArray, "velocity_bounds_separation", QOS_STREAM)
        self._status_pub = self.create_publisher(String, "separation_status", QOS_LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        InputTopic(self, JointState, "joint_states", self._on_state)
        InputTopic(self, PoseArray, "people", self._on_people)
        if cfg.description:
            self._build(cfg.description)
        else:
            self.create_subscription(String, "robot_description", lambda m: self._build(m.data), QOS_LATCHED)
        self.create_timer(1.0 / cfg.rate_hz, self._update)
        self.create_timer(1.0, self._publish_diagnostics)

    def _build(self, urdf: str) -> None:
        if self._model is not None:
            return
        from constrained_smc_ros.models.urdf import UrdfModel

        try:
            model = UrdfModel(urdf, self.joints)
            frames = model.control_frames(self.cfg.control_links)
        except ValueError as exc:
            self._error = f"robot_description rejected: {exc}"
            self.get_logger().error(self._error)
            return
        ceiling, _ = velocity_ceiling(self.cfg.max_velocity, model)  # as the controller's
        self._model, self._frames, self._ceiling = model, frames, ceiling + ceiling
        self._error = ""
        self.get_logger().info(f"separation monitor: {len(self.joints)} joints, control points on "
                               f"{len(frames)} links and their midpoints, S_p(0) "
                               f"{protective_distance(0.0, self.cfg.law):.3f} m")

    def _on_state(self, msg: JointState) -> None:
        try:
            idx = [list(msg.name).index(j) for j in self.joints]
            self._q = [msg.position[i] for i in idx]
            self._qd = [msg.velocity[i] for i in idx] if len(msg.velocity) == len(msg.name) else [0.0] * len(idx)
        except (ValueError, IndexError):
            pass  # a state without every controlled joint says nothing about the arm

    def _on_people(self, msg: PoseArray) -> None:
        c = self.cfg
        self._people = [Person(p.position.x, p.position.y, c.person_radius_m, c.person_height_m) for p in msg.poses]
        self._t_people = time.monotonic()

    def _update(self) -> None:
        if self._model is None or self._q is None:
            return
        fresh = time.monotonic() - self._t_people <= self.cfg.law.stale_timeout_s
        points, jacs = self._model.frame_points(self._q, self._frames)
        floor = [self.cfg.floor] * len(self.joints)
        res = separation_bounds(points, jacs, self._people if fresh else None, self._ceiling, floor, self.cfg.law)
        self._last = res
        self._updates += 1
        self._pub.publish(Float64MultiArray(data=res.bounds))
        period = 1.0 / self.cfg.rate_hz  # the figures, where the tracker saw the people
        self.figures.observe(points, jacs, self._qd, self._people if fresh else [], period)
        self.figures.note_bounds(res.bounds, res.stopped, slowed_by(res.bounds, self._ceiling), period)

    def publish_status(self) -> None:
        """``separation_status`` (latched JSON): the run's figures from this node's view
        (:meth:`~constrained_smc_ros.core.separation_figures.SeparationFigures.metrics`)."""
        names = [f"person{k + 1}" for k in range(len(self._people or []))]
        self._status_pub.publish(String(data=json.dumps(self.figures.metrics(names, True), sort_keys=True)))

    def on_exit(self) -> None:
        self.publish_status()

    def _publish_diagnostics(self) -> None:
        self.publish_status()
        res = self._last
        stale = time.monotonic() - self._t_people > self.cfg.law.stale_timeout_s
        if self._error:
            level, message = WARN, self._error
        elif stale:
            level, message = ERROR, "people stale or missing: every joint stopped"
        elif res is not None and res.stopped:
            level, message = WARN, "a person inside the protective distance: every joint stopped"
        else:
            level, message = OK, "ok"
        values = [("updates", str(self._updates))]
        if res is not None:
            values += [("min_separation_m", f"{res.min_separation_m:.4f}"),
                       ("allowed_speed_m_s", f"{res.allowed_m_s:.4f}"), ("people", str(len(self._people or [])))]
        self._diag_pub.publish(diagnostic_array(self, level, f"{self.get_name()}: separation", message, values))


def main(args: Optional[List[str]] = None) -> int:
    """Run the monitor until SIGINT/SIGTERM; exit 2 on a bad parameter."""
    return run_node(SeparationMonitor, args)


if __name__ == "__main__":
    raise SystemExit(main())
