"""What one update of the separation monitor costs on the Panda preset: the control points and
their Jacobians (``UrdfModel.frame_points``, 15 points) and ``separation_bounds`` for 2 people,
medians of 7 repeats of 500 updates, in us per update (docs/separation.md; target: under 1 ms).

Run: ``PYTHONPATH=. python benchmarks/separation_cost.py``.
"""

from __future__ import annotations

import statistics
import time

from constrained_smc_ros.core.separation import Person, SeparationParams, separation_bounds
from constrained_smc_ros.models.presets import preset_urdf
from constrained_smc_ros.models.urdf import UrdfModel

JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
Q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]  # the preset's start, rad
PEOPLE = [Person(1.0, -0.2, 0.25, 1.8), Person(-0.8, 0.9, 0.3, 1.9)]


def update_us(updates: int = 500, repeats: int = 7) -> tuple:
    """Median us per update: (control points and Jacobians, the bounds, both)."""
    model = UrdfModel(preset_urdf("panda"), JOINTS)
    frames = model.control_frames(["panda_link8"])
    params = SeparationParams()
    ceiling, floor = [1.0] * 14, [0.172] * 7
    points, jacs = model.frame_points(Q, frames)
    geo, law = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(updates):
            points, jacs = model.frame_points(Q, frames)
        t1 = time.perf_counter()
        for _ in range(updates):
            separation_bounds(points, jacs, PEOPLE, ceiling, floor, params)
        t2 = time.perf_counter()
        geo.append((t1 - t0) / updates * 1e6)
        law.append((t2 - t1) / updates * 1e6)
    g, b = statistics.median(geo), statistics.median(law)
    return g, b, g + b, len(points)


def main() -> None:
    g, b, total, n_points = update_us()
    print(f"separation monitor, Panda, {n_points} control points, 2 people: points and Jacobians {g:.0f} us, "
          f"bounds {b:.0f} us, update {total:.0f} us (target < 1000 us)")


if __name__ == "__main__":
    main()
