"""Forwards to :mod:`sim_node.loops.arm` (the ``python -m sim_node.offline_arm`` form)."""

from sim_node.loops.arm import main

if __name__ == "__main__":
    raise SystemExit(main())
