"""Parameters of the simulated drive, the same in every simulator node (declared by
:func:`sim_node.ros.drive_ros.declare_drive_parameters`)."""

from __future__ import annotations

from constrained_smc_ros.parameters.checks import NON_NEGATIVE, POSITIVE, choice
from constrained_smc_ros.parameters.spec import Param
from sim_node.drive.base import SYNC_MODES

DRIVE_PARAMS = (
    Param("executor", "string", "events", "events or single", rule="events or single"),
    Param("publish_rate_hz", "double", 1000.0, "joint_states rate (Hz)", unit="Hz", check=POSITIVE),
    Param("max_catch_up", "double", 0.003, "longest wall-clock gap integrated at once (s); the rest is dropped",
          unit="s", check=POSITIVE),
    Param("command_timeout", "double", 0.5, "watchdog: brake after this long without a command (s, wall clock)",
          unit="s", check=POSITIVE),
    Param("max_command_hold", "double", 0.0,
          "longest simulated time one command is held, then a late controller pauses the world (s); 0 = one "
          "joint-state period", unit="s", check=NON_NEGATIVE),
    Param("brake_deceleration", "double", 20.0, "holding brake deceleration (rad/s^2)", unit="rad/s^2",
          check=POSITIVE),
    Param("sync", "string", "lockstep",
          "lockstep: a late controller pauses the simulated world; realtime: the world runs on the wall clock "
          "and never waits", check=choice("one of " + ", ".join(SYNC_MODES), *SYNC_MODES)),
    Param("actuation_delay_s", "double", 0.0,
          "emulated fieldbus: a command takes effect this long after it arrives (s)", unit="s", check=NON_NEGATIVE),
    Param("actuation_jitter_s", "double", 0.0,
          "emulated fieldbus: a further random delay, uniform in 0..this (s), in order", unit="s",
          check=NON_NEGATIVE),
    Param("sensor_delay_s", "double", 0.0,
          "emulated fieldbus: a joint state is published this long after it is sampled, stamped with its "
          "sample time (s)", unit="s", check=NON_NEGATIVE),
    Param("command_validity", "double", 0.01,
          "realtime: a command expires this long past the time it would act had the controller answered at "
          "once (s); then the brake engages", unit="s", check=POSITIVE,
          rule="> 0; sync realtime: > 1/publish_rate_hz"),
    Param("realtime_max_catch_up", "double", 1.0,
          "realtime: longest wall-clock gap integrated at once (s); the rest is dropped and counted", unit="s",
          check=POSITIVE),
)
