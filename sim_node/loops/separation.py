"""The separation monitor in an offline loop, and the run's separation figures.

Each control step: the control points and their Jacobians from the nominal model at the measured
state; the monitor's bound (:func:`~constrained_smc_ros.core.separation.separation_bounds`) from the
newest tracker sample that has arrived (:meth:`~constrained_smc_ros.formats.people_file.PeopleTrack.sample`);
and the figures (:class:`~constrained_smc_ros.core.separation_figures.SeparationFigures`) from
where the people truly are.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence

from constrained_smc_ros.core.separation import SeparationParams, allowed_speed, separation_bounds
from constrained_smc_ros.core.separation_figures import SeparationFigures
from constrained_smc_ros.formats.people_file import PeopleTrack

#: the arbiter's name of the monitor's bound: the controller node's topic
SEPARATION_SOURCE = "velocity_bounds_separation"


class SeparationLoop:
    """The monitor (``monitor``: bound the joints) and the figures for one run."""

    def __init__(self, track: PeopleTrack, params: SeparationParams, model, ceiling: Sequence[float],
                 floor: Sequence[float], monitor: bool, extra_links: Sequence[str] = ()) -> None:
        self.track, self.params, self.model, self.monitor = track, params, model, monitor
        self.floor = list(floor)
        self.frames = model.control_frames(extra_links)
        self.ceiling = list(ceiling) + list(ceiling)
        self.bound: Optional[List[float]] = None  # the bound of the newest step (2N, rad/s)
        self.figures = SeparationFigures(params)
        #: per control step, with :meth:`record`: t (s), the least margin's separation S (m), S_p at
        #: that point's approach speed (m), that approach speed and the allowed speed at S (m/s)
        self.series: Optional[Dict[str, List[float]]] = None

    def step(self, t_s: float, q: Sequence[float], qd: Sequence[float], period_s: float) -> Optional[List[float]]:
        """One control step at motion time ``t_s`` (s); the monitor's 2N bound, or None without it."""
        points, jacs = self.model.frame_points(q, self.frames)
        d, s_p, v_r = self.figures.observe(points, jacs, qd, self.track.at(t_s), period_s)
        if self.series is not None:
            for key, value in zip(("t_s", "separation_m", "protective_m", "approach_m_s", "allowed_m_s"),
                                  (t_s, d, s_p, v_r, allowed_speed(d, self.params) if math.isfinite(d) else math.nan)):
                self.series[key].append(value)
        if not self.monitor:
            self.bound = None
            return None
        t_k, tracked = self.track.sample(t_s)
        fresh = t_s - t_k <= self.params.stale_timeout_s
        res = separation_bounds(points, jacs, tracked if fresh else None, self.ceiling, self.floor, self.params)
        self.figures.note_bounds(res.bounds, res.stopped, False, period_s)
        self.bound = res.bounds
        return res.bounds

    def record(self) -> None:
        """Keep the per-step series (:attr:`series`) from now on."""
        self.series = {k: [] for k in ("t_s", "separation_m", "protective_m", "approach_m_s", "allowed_m_s")}

    def note_limiting(self, limiting: Sequence[str], period_s: float) -> None:
        """The arbiter's ``limiting`` of this step: time the separation set a bound."""
        if any(w.startswith(SEPARATION_SOURCE) for w in limiting):
            self.figures.time_slowed_s += period_s

    def metrics(self) -> Dict[str, object]:
        """The ``separation`` object of the run's metrics (m, s)."""
        return self.figures.metrics([q.name for q in self.track.people], self.monitor)
