"""Forwards to :mod:`constrained_smc_ros.ros.controller_node`: the form
``python -m constrained_smc_ros.controller_node``."""

from constrained_smc_ros.ros.controller_node import main

if __name__ == "__main__":
    raise SystemExit(main())
