"""Forwards to :mod:`constrained_smc_ros.ros.live_view`: the form
``python -m constrained_smc_ros.live_view``."""

from constrained_smc_ros.ros.live_view import main

if __name__ == "__main__":
    raise SystemExit(main())
