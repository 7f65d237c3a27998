"""The ROS 2 side of :mod:`sim_node.drive`, shared by the simulator nodes.

:func:`declare_drive_parameters` declares the drive's parameters (same names and defaults in
every simulator); :class:`DriveTopics` puts a :class:`~sim_node.drive.base.Drive` on a node: it
publishes ``joint_states`` (sensor_msgs/JointState, reliable keep-last 10) and ``brake``
(std_msgs/Bool, latched), takes ``effort_controller/commands`` (std_msgs/Float64MultiArray, any
usual publisher QoS; a wrong length or a non-finite torque is ignored with a throttled WARN;
``layout.data_offset`` is the tag of the state the command was built from), ticks the drive
at ``publish_rate_hz``, and publishes the drive's counters (:meth:`Drive.stats
<sim_node.drive.base.Drive.stats>`: real-time factor, time paused, command expiries) as JSON on
``sim_status`` (std_msgs/String, latched) every :data:`STATUS_PERIOD_S` of wall clock.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Optional, Sequence

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, String

from constrained_smc_ros.formats.cdr import MalformedMessage, read_float64_multi_array
from constrained_smc_ros.parameters.checks import ParameterError
from constrained_smc_ros.parameters.drive import DRIVE_PARAMS
from constrained_smc_ros.parameters.spec import checked
from constrained_smc_ros.ros.inputs import InputTopic
from constrained_smc_ros.ros.params import declare_params
from constrained_smc_ros.ros.qos import QOS_LATCHED, QOS_STREAM, VALID_FOR_PREFIX, QosIncidents
from sim_node.drive.base import DriveParams, DrivePlant
from sim_node.drive.drive import make_drive

#: how often ``sim_status`` is published (s, wall clock)
STATUS_PERIOD_S = 0.1


@dataclass(frozen=True)
class DriveConfig:
    """The drive parameters of a simulator node: its executor, its brake (rad/s^2) and the
    drive's timing as :class:`DriveParams` (``step_s`` is one joint-state period until
    :meth:`params` gives the plant's step)."""

    executor: str
    brake_deceleration: float
    timing: DriveParams

    @property
    def publish_rate_hz(self) -> float:
        return 1.0 / self.timing.publish_period_s

    def params(self, step_s: float) -> DriveParams:
        return replace(self.timing, step_s=step_s)

    def describe(self) -> str:
        """One line: the sync mode and the emulated fieldbus (ms)."""
        t = self.timing
        bus = (f"actuation delay {t.actuation_delay_s * 1e3:g} ms + jitter 0..{t.actuation_jitter_s * 1e3:g} ms, "
               f"sensor delay {t.sensor_delay_s * 1e3:g} ms")
        if t.sync == "realtime":
            return (f"sync realtime (the world never waits; a command expires when the validity it carries is "
                    f"over, at most {t.command_validity_s * 1e3:g} ms late, then the brake); {bus}")
        return f"sync lockstep (a late controller pauses the world); {bus}"


def declare_drive_parameters(node: Node) -> DriveConfig:
    """Declare and check ``executor``, ``publish_rate_hz``, ``max_catch_up``,
    ``command_timeout``, ``max_command_hold``, ``brake_deceleration``, ``sync``,
    ``actuation_delay_s``, ``actuation_jitter_s``, ``sensor_delay_s``, ``command_validity`` and
    ``realtime_max_catch_up`` (read-only; a bad value raises :class:`ParameterError` naming it)."""
    v = checked(DRIVE_PARAMS, declare_params(node, DRIVE_PARAMS))  # each value checked (docs/parameters.md)
    executor, rate, catch_up = v["executor"], v["publish_rate_hz"], v["max_catch_up"]
    timeout, hold, brake, sync = v["command_timeout"], v["max_command_hold"], v["brake_deceleration"], v["sync"]
    delays = [v[name] for name in ("actuation_delay_s", "actuation_jitter_s", "sensor_delay_s")]
    validity = v["command_validity"]
    if sync == "realtime" and validity <= 1.0 / rate:
        raise ParameterError(f"parameter 'command_validity' must exceed one joint-state period ({1.0 / rate:g} s), "
                             f"else every command expires before the next one; got {validity!r}")
    rt_cap = v["realtime_max_catch_up"]
    period = 1.0 / rate
    timing = DriveParams(step_s=period, publish_period_s=period, command_timeout_s=timeout, max_command_hold_s=hold,
                         max_catch_up_s=catch_up, sync=sync, actuation_delay_s=delays[0], actuation_jitter_s=delays[1],
                         sensor_delay_s=delays[2], command_validity_s=validity, realtime_max_catch_up_s=rt_cap)
    return DriveConfig(executor, brake, timing)


class DriveTopics:
    """A :class:`Drive` of ``plant`` on ``node``: its topics, its timer and its log lines.

    ``joint_names`` name the values of ``plant.positions()`` (every published joint);
    commands carry ``n_commands`` torques.  :attr:`drive` is the drive, :attr:`pub` the
    joint-state publisher, :attr:`incidents` the QoS incidents of the inputs (a node adds its
    own inputs to it).
    """

    def __init__(self, node: Node, plant: DrivePlant, joint_names: Sequence[str], n_commands: int,
                 config: DriveConfig, step_s: float, incidents: Optional[QosIncidents] = None) -> None:
        self._node = node
        self._log = node.get_logger()
        self.pub = node.create_publisher(JointState, "joint_states", QOS_STREAM)
        self._brake_pub = node.create_publisher(Bool, "brake", QOS_LATCHED)
        self.drive = make_drive(plant, n_commands, config.params(step_s), node.get_clock().now().nanoseconds,
                                on_brake=self._on_brake, on_pause=self._on_pause)
        self._status_pub = node.create_publisher(String, "sim_status", QOS_LATCHED)
        self._js = JointState()
        self._js.name = list(joint_names)
        self._published = 0  # joint states published since the start
        self._republished = 0  # of them, a paused world's last state published again (same stamp)
        self._last_stamp_ns: Optional[int] = None  # the stamp of the newest one (ns)
        # inputs take publishers of any usual QoS (docs/topics.md)
        self.incidents = incidents if incidents is not None else QosIncidents(self._log)
        # the 1 kHz stream read from its bytes (constrained_smc_ros/formats/cdr.py)
        InputTopic(node, Float64MultiArray, "effort_controller/commands", self._on_command, raw=True,
                   incidents=self.incidents)
        self._publish_brake()
        node.create_timer(1.0 / config.publish_rate_hz, self._tick)
        node.create_timer(STATUS_PERIOD_S, self.publish_status)
        self._log.info(config.describe())

    def _on_command(self, raw: bytes) -> None:
        try:
            data, tag, label = read_float64_multi_array(raw)
        except MalformedMessage as exc:
            self._log.warn(f"ignored command: {exc}", throttle_duration_sec=1.0)
            return
        # a command may carry its validity: layout.dim[0].label "valid_for_us=<N>" (docs/topics.md)
        valid_for = None
        if label is not None and label.startswith(VALID_FOR_PREFIX):
            try:
                valid_for = int(label[len(VALID_FOR_PREFIX):]) * 1e-6
            except ValueError:
                valid_for = None
        if not self.drive.command(data, tag, valid_for):
            self._log.warn(f"ignored command {list(data)}: need {self.drive.n_commands} finite torques",
                           throttle_duration_sec=1.0)

    def _on_brake(self, engaged: bool) -> None:
        self._publish_brake()
        drive = self.drive
        if drive.brake_cause == "expired":  # may come and go quickly in a stall: throttled
            if engaged:
                self._log.warn(f"command expired ({drive.counts.expiries} so far): brake engaged until a "
                               f"valid command", throttle_duration_sec=1.0)
            else:
                self._log.info("valid command: brake released", throttle_duration_sec=1.0)
        elif engaged:
            self._log.warn(f"no command for {drive.command_timeout} s: brake engaged")
        else:
            self._log.info("command received: brake released")

    def publish_status(self) -> None:
        """The drive's counters as JSON on ``sim_status``, with ``joint_states_published`` (since
        the start), ``joint_states_republished`` (of them, a paused world's last state sent again
        with its stamp) and ``last_joint_state_stamp_ns`` (the newest one's stamp, ns; null before
        the first): a recorder can check that it holds every state between two statuses."""
        stats = self.drive.stats()
        stats["joint_states_published"] = self._published
        stats["joint_states_republished"] = self._republished
        stats["last_joint_state_stamp_ns"] = self._last_stamp_ns
        self._status_pub.publish(String(data=json.dumps(stats)))

    def _on_pause(self, paused_s: float, total_s: float) -> None:
        why = ("not scheduled beyond realtime_max_catch_up" if self.drive.realtime
               else "late controller or scheduling gap")
        self._log.warn(f"paused the simulated world for {paused_s * 1e3:.1f} ms ({why}; {total_s * 1e3:.0f} ms "
                       f"in all)", throttle_duration_sec=1.0)

    def _publish_brake(self) -> None:
        self._brake_pub.publish(Bool(data=self.drive.plant.brake_engaged))

    def _tick(self) -> None:
        s = self.drive.tick()
        if s is None:
            return
        js = self._js
        js.header.stamp.sec = s.stamp_ns // 1_000_000_000
        js.header.stamp.nanosec = s.stamp_ns % 1_000_000_000
        js.position = s.position
        js.velocity = s.velocity
        js.effort = s.effort
        self.pub.publish(js)
        self._published += 1
        if s.stamp_ns == self._last_stamp_ns:
            self._republished += 1
        self._last_stamp_ns = s.stamp_ns
