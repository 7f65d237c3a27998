"""Forwards to :mod:`sim_node.ros.two_link_sim_node` (the ``python -m sim_node.two_link_sim_node`` form)."""

from sim_node.ros.two_link_sim_node import main

if __name__ == "__main__":
    raise SystemExit(main())
