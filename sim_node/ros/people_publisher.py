"""``people_publisher``: the simulated people tracker of a people file.

Publishes ``people`` (geometry_msgs/PoseArray, one pose per person present, positions in the
robot's base frame ``base_frame``) at the file's tracker rate, each sample ``latency_s`` late and
stamped with its detection time (system clock).  Time in the file counts from the start of the
motion: the first ``brake`` release (the simulator's latched topic); before it the people stand
where they are at t = 0.  From ``silent_from_s`` on nothing is published (a failed tracker).  The
file format: :mod:`constrained_smc_ros.formats.people_file`, docs/separation.md.

Run: ``python -m sim_node.ros.people_publisher --ros-args -p people_file:=config/people_example.yaml``.
"""

from __future__ import annotations

import math
import time
from typing import List, Optional

from geometry_msgs.msg import Pose, PoseArray
from rclpy.node import Node
from std_msgs.msg import Bool

from constrained_smc_ros.formats.people_file import load_people
from constrained_smc_ros.parameters.checks import ParameterError
from constrained_smc_ros.parameters.separation_monitor import PEOPLE_PUBLISHER
from constrained_smc_ros.ros.inputs import InputTopic
from constrained_smc_ros.ros.params import declare_params
from constrained_smc_ros.ros.qos import QOS_STREAM
from constrained_smc_ros.ros.spin import run_node


class PeoplePublisher(Node):
    """The tracker: one timer at its rate, publishing the sample that has arrived by now."""

    def __init__(self) -> None:
        super().__init__("people_publisher")
        v = declare_params(self, PEOPLE_PUBLISHER.params)
        if not v["people_file"]:
            raise ParameterError("parameter 'people_file' is required")
        try:
            self.track = load_people(str(v["people_file"]))
        except (OSError, ValueError) as exc:
            raise ParameterError(f"parameter 'people_file': {exc}") from None
        self.frame = str(v["base_frame"])
        self._t0: Optional[float] = None  # monotonic time of the motion's start (s)
        self._pub = self.create_publisher(PoseArray, "people", QOS_STREAM)
        InputTopic(self, Bool, "brake", self._on_brake, latched=True, reliable=True)
        self.create_timer(1.0 / self.track.rate_hz, self._publish)
        self.get_logger().info(f"people {[p.name for p in self.track.people]} at {self.track.rate_hz:g} Hz, "
                               f"{self.track.latency_s * 1e3:g} ms late")

    def _on_brake(self, msg: Bool) -> None:
        if not msg.data and self._t0 is None:
            self._t0 = time.monotonic()

    def _publish(self) -> None:
        if self._t0 is None:  # before the motion: where everyone is at t = 0
            people = self.track.at(0.0)
        else:
            t = time.monotonic() - self._t0
            t_k, people = self.track.sample(t)
            if not math.isfinite(t_k) or t - self.track.latency_s > self.track.silent_from_s:
                return  # no sample has arrived yet, or the tracker has fallen silent
        msg = PoseArray()
        stamp_ns = time.time_ns() - int(self.track.latency_s * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.header.frame_id = self.frame
        poses: List[Pose] = []
        for person in people:
            pose = Pose()
            pose.position.x, pose.position.y = float(person.x), float(person.y)
            pose.position.z = 0.5 * float(person.height_m)
            pose.orientation.w = 1.0
            poses.append(pose)
        msg.poses = poses
        self._pub.publish(msg)


def main(args: Optional[List[str]] = None) -> int:
    """Publish until SIGINT/SIGTERM; exit 2 on a bad parameter or file."""
    return run_node(PeoplePublisher, args)


if __name__ == "__main__":
    raise SystemExit(main())
