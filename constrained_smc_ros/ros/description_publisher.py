"""``description_publisher``: publishes a URDF on the latched ``robot_description`` topic.

What robot_state_publisher does for the description (std_msgs/String, relative topic name,
reliable, transient local, depth 1), without the TF part: a late subscriber (the controller with
``model: urdf``, the ``mujoco_sim`` node, the recorder) gets the URDF whenever it joins.  Used by
``launch/arm_scenario.sh``; with a real robot, robot_state_publisher does this job.

Parameters: ``urdf_file`` (path of the URDF, read once at start-up; required).  A missing or
unreadable file, or one that is not a URDF (root element ``<robot>``), exits 2 with one line.
The node keeps the topic latched until SIGINT/SIGTERM.

Run: ``python -m constrained_smc_ros.description_publisher --ros-args -p urdf_file:=robot.urdf``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import List, Optional

from rclpy.node import Node
from std_msgs.msg import String

from constrained_smc_ros.parameters.checks import ParameterError
from constrained_smc_ros.parameters.recorder import DESCRIPTION_PUBLISHER, description_urdf_file
from constrained_smc_ros.ros.params import declare_params
from constrained_smc_ros.ros.qos import QOS_LATCHED
from constrained_smc_ros.ros.spin import run_node


def read_urdf(path: str) -> "tuple[str, str]":
    """``(text, robot name)`` of a URDF file; ``ParameterError`` naming the file if it is not one."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise ParameterError(f"parameter 'urdf_file': cannot read {path!r}: {exc.strerror or exc}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ParameterError(f"parameter 'urdf_file': {path!r} is not XML: {exc}") from None
    if root.tag != "robot":
        raise ParameterError(f"parameter 'urdf_file': {path!r} is not a URDF (root <{root.tag}>, not <robot>)")
    return text, str(root.get("name", ""))


class DescriptionPublisher(Node):
    """One latched String message: the URDF."""

    def __init__(self) -> None:
        super().__init__("robot_description_publisher")
        path = description_urdf_file(declare_params(self, DESCRIPTION_PUBLISHER.params))
        text, robot = read_urdf(path)
        self._pub = self.create_publisher(String, "robot_description", QOS_LATCHED)
        self._pub.publish(String(data=text))
        self.get_logger().info(f"publishing robot_description of robot '{robot}' ({len(text)} characters, "
                               f"{path}) on {self._pub.topic_name}, latched")


def main(args: Optional[List[str]] = None) -> int:
    """``ros2 run constrained_smc_ros description_publisher``."""
    return run_node(DescriptionPublisher, args)


if __name__ == "__main__":
    raise SystemExit(main())
