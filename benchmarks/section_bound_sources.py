"""Section 12, ``bound_sources``: what the bounds computed from the state cost per update.

The position limits' bound (``PositionLimitBounds.bounds`` + ``BoundArbiter.set_state_bounds``, in
every control step of an arm with limits; benchmarks/position_limit_cost.py) on the Panda's 7
joints, against the arbiter alone; and one update of the separation monitor (the control points'
positions and Jacobians, then ``separation_bounds``, 15 points and 2 people;
benchmarks/separation_cost.py).  Medians of repeats, us.  Target: the monitor's update under 1 ms.
"""

from __future__ import annotations

from benchmarks.common import RunOptions, Section, load_avg
from benchmarks.position_limit_cost import step_us
from benchmarks.separation_cost import update_us

NUMBER = 12
KEY = "bound_sources"
TITLE = "Cost of the bounds computed from the state"


def run(opts: RunOptions) -> Section:
    """Section 12: us per control step for the position limits, us per separation update."""
    steps, updates = (2000, 50) if opts.quick else (20000, 500)
    base, with_limits = step_us(False, steps), step_us(True, steps)
    points_us, bounds_us, update, n_points = update_us(updates)
    data = {"arbiter_us": round(base, 2), "arbiter_with_position_limits_us": round(with_limits, 2),
            "position_limits_added_us": round(with_limits - base, 2), "separation_points_us": round(points_us, 1),
            "separation_bounds_us": round(bounds_us, 1), "separation_update_us": round(update, 1),
            "separation_control_points": n_points, "load_avg": load_avg()}
    lines = [
        "| what (Panda, 7 joints) | us |",
        "|---|---|",
        f"| arbiter, funnel source only, per step | {base:.2f} |",
        f"| with the position limits' bound, per step | {with_limits:.2f} ({with_limits - base:+.2f}) |",
        f"| separation monitor: {n_points} control points and Jacobians | {points_us:.0f} |",
        f"| separation monitor: bounds for 2 people | {bounds_us:.0f} |",
        f"| separation monitor: one update (target < 1000) | {update:.0f} |",
        "",
        f"Load average {data['load_avg']}.",
    ]
    return Section(NUMBER, KEY, TITLE, data, lines)
