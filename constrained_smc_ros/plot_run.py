"""Forwards to :mod:`constrained_smc_ros.analysis.plot_run` (the ``python -m constrained_smc_ros.plot_run`` form)."""

from constrained_smc_ros.analysis.plot_run import main

if __name__ == "__main__":
    raise SystemExit(main())
