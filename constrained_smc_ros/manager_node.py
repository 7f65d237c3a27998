"""Forwards to :mod:`constrained_smc_ros.ros.manager_node` (the ``python -m constrained_smc_ros.manager_node`` form)."""

from constrained_smc_ros.ros.manager_node import main

if __name__ == "__main__":
    raise SystemExit(main())
