"""What the position-limit bound costs a control step: ``BoundArbiter.effective`` on the Panda's 7
joints with the funnel source alone, and with ``PositionLimitBounds.bounds`` +
``set_state_bounds`` + the third source; medians of 7 repeats of 20000 steps, in us per step.

Run: ``PYTHONPATH=. python benchmarks/position_limit_cost.py``.
"""

from __future__ import annotations

import statistics
import time

from constrained_smc_ros.core.bounds import BoundArbiter
from constrained_smc_ros.core.position_limits import PositionLimitBounds

N = 7
LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)  # panda.urdf, rad
UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
Q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]  # the preset's start, rad
QD = [0.1] * N


def step_us(with_limits: bool, steps: int = 20000, repeats: int = 7) -> float:
    """Median us per step of the arbiter (and the position-limit bound if ``with_limits``)."""
    sources = {"velocity_bounds": 0.1, "velocity_bounds_override": 0.0}
    if with_limits:
        sources["position_limits"] = 0.0
    arbiter = BoundArbiter(N, [1.0] * N, 6.0, sources, fallback=0.2)
    arbiter.update("velocity_bounds", 0.0, [0.5] * (4 * N))
    limits = PositionLimitBounds([f"j{i}" for i in range(N)], LOWER, UPPER, 0.005, [6.0] * N, [0.172] * N)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            t = k * 1e-3
            if with_limits:
                b, r = limits.bounds(Q, QD)
                arbiter.set_state_bounds("position_limits", t, b, r)
            arbiter.effective(t)
        out.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(out)


def main() -> None:
    base, with_limits = step_us(False), step_us(True)
    print(f"arbiter alone {base:.2f} us/step; with the position limits {with_limits:.2f} us/step; "
          f"added {with_limits - base:.2f} us ({with_limits / base:.2f}x)")


if __name__ == "__main__":
    main()
