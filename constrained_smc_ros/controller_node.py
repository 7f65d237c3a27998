"""Forwards to :mod:`constrained_smc_ros.ros.controller_node` (the ``python -m constrained_smc_ros.controller_node`` form)."""

from constrained_smc_ros.ros.controller_node import main

if __name__ == "__main__":
    main()
