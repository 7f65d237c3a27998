"""Forwards to :mod:`sim_node.loops.paper` (the ``python -m sim_node.offline`` form)."""

from sim_node.loops.paper import main

if __name__ == "__main__":
    raise SystemExit(main())
