"""Nominal robot models behind one interface (:class:`RobotModel`): the paper's two-link robot
(Appendix I, no extra dependency) and any arm from its URDF (Pinocchio, imported on use).

No ROS and no I/O in this package."""

from constrained_smc_ros.models.base import RobotModel, solve_spd

__all__ = ["RobotModel", "solve_spd"]
