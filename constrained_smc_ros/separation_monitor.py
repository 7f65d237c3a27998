"""Forwards to :mod:`constrained_smc_ros.ros.separation_monitor`: the form
``python -m constrained_smc_ros.separation_monitor``."""

from constrained_smc_ros.ros.separation_monitor import main

if __name__ == "__main__":
    raise SystemExit(main())
