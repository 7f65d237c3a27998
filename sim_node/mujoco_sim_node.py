"""Forwards to :mod:`sim_node.ros.mujoco_sim_node` (the ``python -m sim_node.mujoco_sim_node`` form)."""

from sim_node.ros.mujoco_sim_node import main

if __name__ == "__main__":
    raise SystemExit(main())
