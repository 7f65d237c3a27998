"""What the offline loops (:mod:`sim_node.loops.paper`, :mod:`sim_node.loops.arm`) report alike.

A run's metrics hold the waypoints reached (:func:`progress_metrics`) and ``sim_time_s``,
``wall_time_s`` and ``real_time_factor`` (:func:`timing_metrics`); :func:`finish` prints a run's
summary line and, with ``--json``, the metrics as the last line, and gives the exit status.
"""

from __future__ import annotations

import json
from typing import Dict, Mapping, Optional, Sequence, Tuple


def progress_metrics(reached: Sequence[Tuple[str, float]], done: bool, waypoint_names: Sequence[str],
                     violation_steps: int, t_payload_s: Optional[float]) -> Dict[str, object]:
    """``completed`` (every waypoint reached, ``done``, with no plant step at or over the bound),
    ``reached`` (names, in order), ``waypoints`` (the targets: ``waypoint_names`` after the start),
    ``t_waypoints`` (name -> time reached, s, 6 decimals) and ``t_payload_s`` (s, or None)."""
    return {
        "completed": done and violation_steps == 0,
        "reached": [name for name, _ in reached],
        "waypoints": list(waypoint_names[1:]),
        "t_waypoints": {name: round(t, 6) for name, t in reached},
        "t_payload_s": t_payload_s,
    }


def timing_metrics(sim_time_s: float, wall_time_s: float) -> Dict[str, object]:
    """``sim_time_s`` (6 decimals), ``wall_time_s`` (4) and ``real_time_factor`` = sim / wall
    (3; None for no wall time)."""
    return {
        "sim_time_s": round(sim_time_s, 6),
        "wall_time_s": round(wall_time_s, 4),
        "real_time_factor": round(sim_time_s / wall_time_s, 3) if wall_time_s > 0 else None,
    }


def finish(metrics: Mapping[str, object], summary: str, as_json: bool) -> int:
    """Print the waypoints reached, ``summary``, the wall time and the real-time factor on one
    line, then, if ``as_json``, the metrics as one JSON line (sorted keys); the exit status: 0
    only if ``completed``."""
    print(f"reached {metrics['reached']} at {metrics['t_waypoints']} s; {summary}; "
          f"wall {metrics['wall_time_s']} s (x{metrics['real_time_factor']} real time)")
    if as_json:
        print(json.dumps(metrics, sort_keys=True))
    return 0 if metrics["completed"] else 1
