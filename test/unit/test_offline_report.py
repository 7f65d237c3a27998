"""The offline loops' shared report (sim_node.loops.report) and controller step (sim_node.loops.delay)."""

from __future__ import annotations

import json
from typing import List, Sequence, Tuple

from sim_node.loops.delay import control_step
from sim_node.loops.report import finish, progress_metrics, timing_metrics


def test_progress_metrics_name_the_targets_and_round_the_times() -> None:
    m = progress_metrics([("B", 5.5831234567), ("C", 10.4)], True, ["A", "B", "C"], 0, 5.583)
    assert m == {"completed": True, "reached": ["B", "C"], "waypoints": ["B", "C"],
                 "t_waypoints": {"B": 5.583123, "C": 10.4}, "t_payload_s": 5.583}
    assert progress_metrics([("B", 1.0)], False, ["A", "B", "C"], 0, None)["completed"] is False
    assert progress_metrics([("B", 1.0), ("C", 2.0)], True, ["A", "B", "C"], 3, None)["completed"] is False


def test_timing_metrics_round_and_have_no_factor_without_wall_time() -> None:
    assert timing_metrics(10.4011111111, 0.51234567) == {"sim_time_s": 10.401111, "wall_time_s": 0.5123,
                                                         "real_time_factor": round(10.4011111111 / 0.51234567, 3)}
    assert timing_metrics(1.0, 0.0)["real_time_factor"] is None


def test_finish_prints_the_summary_and_the_json_last_and_gives_the_exit_status(capsys) -> None:
    m = {"completed": True, "reached": ["B"], "t_waypoints": {"B": 1.5}, **timing_metrics(2.0, 0.5)}
    assert finish(m, "max 0.9", True) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "reached ['B'] at {'B': 1.5} s; max 0.9; wall 0.5 s (x4.0 real time)"
    assert json.loads(lines[-1]) == m and len(lines) == 2
    assert finish(dict(m, completed=False), "x", False) == 1
    assert len(capsys.readouterr().out.splitlines()) == 1


class _Predictor:
    """Shifts every position by 1 and records the torques it is told."""

    def __init__(self) -> None:
        self.recorded: List[Tuple[float, Sequence[float]]] = []

    def predict(self, q, qd, t_state, t_now):
        assert t_state == t_now
        return [x + 1.0 for x in q], list(qd)

    def record(self, t, tau) -> None:
        self.recorded.append((t, tau))


def test_control_step_runs_on_the_sampled_or_the_predicted_state() -> None:
    def step(q, qd, w, *bounds):
        return (q[0] + 10.0 * len(bounds), qd[0] + w[0])

    bounds = ([1.0], [1.0], [0.0], [0.0])
    assert control_step(step, None, 0.5, [1.0], [2.0], [3.0], *bounds) == (41.0, 5.0)
    pred = _Predictor()
    tau = control_step(step, pred, 0.5, [1.0], [2.0], [3.0], *bounds)  # type: ignore[arg-type]
    assert tau == (42.0, 5.0) and pred.recorded == [(0.5, (42.0, 5.0))]
