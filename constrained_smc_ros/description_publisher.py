"""Forwards to :mod:`constrained_smc_ros.ros.description_publisher` (the ``python -m constrained_smc_ros.description_publisher`` form)."""

from constrained_smc_ros.ros.description_publisher import main

if __name__ == "__main__":
    main()
