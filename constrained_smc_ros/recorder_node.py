"""Forwards to :mod:`constrained_smc_ros.ros.recorder_node`: the form
``python -m constrained_smc_ros.recorder_node``."""

from constrained_smc_ros.ros.recorder_node import main

if __name__ == "__main__":
    raise SystemExit(main())
