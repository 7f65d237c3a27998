"""Forwards to :mod:`constrained_smc_ros.ros.recorder_node` (the ``python -m constrained_smc_ros.recorder_node`` form)."""

from constrained_smc_ros.ros.recorder_node import main

if __name__ == "__main__":
    main()
