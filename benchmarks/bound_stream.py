"""The manager's ``velocity_bounds`` stream against the true funnel, offline (no ROS).

:func:`offline_bound_stream`: the paper scenario of ``sim_node.loops.paper`` with the controller
obeying the manager's bound stream (:class:`~constrained_smc_ros.core.bound_sender.FunnelStream`,
on delta or on every state) as its ``BoundArbiter`` takes it, each message taken 0, 1 or 2
periods late: the worst excess of the controller's bound over the true funnel (rad/s).  Used by
section 9 (:mod:`benchmarks.section_scenario_cpu`) and ``test/unit/test_bound_sender.py``.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Any, Deque, Dict, List, Optional, Sequence, Tuple

if TYPE_CHECKING:  # imported by the functions when they run
    from constrained_smc_ros.core.bound_sender import SendOnDeltaParams
    from constrained_smc_ros.models.two_link_equations import TwoLinkParams
    from sim_node.loops.paper import ScenarioConfig

#: the controller's side of the offline bound stream: config/two_link.yaml's values
OFFLINE_MAX_VELOCITY = math.pi
OFFLINE_BOUNDS_TIMEOUT_S = 0.1
OFFLINE_FALLBACK = 0.2
#: the start of the motion, left out of ``worst_excess_after_start_rad_s``: the first message is
#: computed at rest, where no acceleration is known yet (docs/studies/cpu_profile.md)
OFFLINE_START_S = 0.01


class _StreamedBoundsController:
    """The paper's controller obeying what a :class:`BoundArbiter` makes of the manager's
    ``velocity_bounds`` stream (:class:`FunnelStream`), delivered ``lag`` periods late, with the
    controller's bound at every step compared with the true funnel at the same state."""

    def __init__(self, cfg: "ScenarioConfig", model: "TwoLinkParams", params: "SendOnDeltaParams",
                 send_on_delta: bool, lag: int) -> None:
        from constrained_smc_ros.core.bound_sender import FunnelStream
        from constrained_smc_ros.core.bounds import BoundArbiter
        from constrained_smc_ros.core.controller import ConstrainedController
        from constrained_smc_ros.core.sequencers import WaypointSequencer, make_waypoints
        from constrained_smc_ros.models.two_link import TwoLinkModel

        self.inner = ConstrainedController(cfg.smc, TwoLinkModel(model), cfg.margin_rad_s)
        # the manager's sequencer, fed the same states as the run's own, switches with it
        self.seq = WaypointSequencer(make_waypoints(cfg.waypoints, model), model, cfg.switch_distance_m,
                                     cfg.payload_at)
        self.stream = FunnelStream(self.seq, params, send_on_delta)
        self.arbiter = BoundArbiter(2, [OFFLINE_MAX_VELOCITY] * 2, cfg.smc.eta_dot_max,
                                    {"velocity_bounds": OFFLINE_BOUNDS_TIMEOUT_S}, fallback=OFFLINE_FALLBACK)
        self.arbiter.expect("velocity_bounds", True)  # required_bound_sources
        self.period = 1.0 / cfg.rate_hz
        self.lag = lag
        self.k = 0
        #: (step before which it is taken, data, stamp the controller has when it takes it)
        self.in_flight: Deque[Tuple[int, List[float], float]] = deque()
        self.worst = -math.inf
        self.worst_t = math.nan
        self.worst_after_start = -math.inf
        self.worst_after_start_t = math.nan

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float], lower_dot: Sequence[float]) -> Tuple[float, ...]:
        k = self.k
        self.k += 1
        t = k * self.period  # the state's stamp; also the wall clock (no pauses offline)
        self.seq.update(t, q)
        data = self.stream.on_state(t, t, q, q_dot)
        if data is not None:
            # taken by the controller once it has the state ``lag`` periods newer, used from the next
            # step on; the first is sent while the arm is braked at A, so it is there before the motion
            self.in_flight.append((k + self.lag + 1, data, (k + self.lag) * self.period) if k else (0, data, 0.0))
        while self.in_flight and self.in_flight[0][0] <= k:
            _, d, t_data = self.in_flight.popleft()
            self.arbiter.update("velocity_bounds", t_data, d, t_data)
        up, lo, upd, lod = self.arbiter.effective(t, t)
        truth = self.seq.bounds(q)
        for j, l in enumerate(truth):
            x = max(up[j], lo[j]) - l
            if x > self.worst:
                self.worst, self.worst_t = x, t
            if t >= OFFLINE_START_S and x > self.worst_after_start:
                self.worst_after_start, self.worst_after_start_t = x, t
        return self.inner.step(q, q_dot, w, up, lo, upd, lod)


def offline_bound_stream(params: Optional["SendOnDeltaParams"] = None, send_on_delta: bool = True,
                         lag: int = 0, cfg: Optional["ScenarioConfig"] = None) -> Dict[str, Any]:
    """The offline paper scenario (``sim_node.loops.paper.run_scenario``: plant, friction, payload,
    monitor at every plant step) with the controller obeying the manager's ``velocity_bounds``
    stream as its :class:`BoundArbiter` takes it: each message taken when the controller's newest
    state is ``lag`` periods newer than the state it was computed from (0: before the next state).

    Returns B, C (s), max |qdot_j| / l_j, messages per simulated second and per reason, and the
    worst excess of the controller's bound over the true funnel at the same state (rad/s), over
    the whole motion and after its first ``OFFLINE_START_S``, with the time it occurred.
    ``params`` default: the manager's defaults."""
    from constrained_smc_ros.core.bound_sender import SendOnDeltaParams
    from sim_node.loops.paper import ScenarioConfig, run_scenario

    cfg = cfg or ScenarioConfig()
    p = params or SendOnDeltaParams()
    made: List[_StreamedBoundsController] = []

    def factory(c: "ScenarioConfig", model: "TwoLinkParams") -> _StreamedBoundsController:
        made.append(_StreamedBoundsController(c, model, p, send_on_delta, lag))
        return made[-1]

    metrics, _ = run_scenario(cfg, controller_factory=factory)
    ctl = made[0]
    sim_s = float(metrics["sim_time_s"])  # type: ignore[arg-type]
    reached = metrics["t_waypoints"]
    return {"send_on_delta": send_on_delta, "lag_periods": lag, "completed": metrics["completed"],
            "t_b_s": reached.get("B"), "t_c_s": reached.get("C"),  # type: ignore[union-attr]
            "max_velocity_ratio": metrics["max_velocity_ratio"],
            "messages": ctl.stream.sender.total, "messages_per_s": ctl.stream.sender.total / sim_s,
            "sent": dict(ctl.stream.sent), "worst_excess_rad_s": ctl.worst, "worst_excess_t_s": ctl.worst_t,
            "worst_excess_after_start_rad_s": ctl.worst_after_start,
            "worst_excess_after_start_t_s": ctl.worst_after_start_t}
