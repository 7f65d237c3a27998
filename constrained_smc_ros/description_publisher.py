"""Forwards to :mod:`constrained_smc_ros.ros.description_publisher`: the form
``python -m constrained_smc_ros.description_publisher``."""

from constrained_smc_ros.ros.description_publisher import main

if __name__ == "__main__":
    raise SystemExit(main())
