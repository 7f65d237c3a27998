"""The actuation-delay predictor (constrained_smc_ros.core.delay_compensation): exact on the nominal model,
its horizon rules (bound, stale and negative ages, zero horizon, start-up) and its parameters."""

from __future__ import annotations

import math
from typing import List, Sequence, Tuple

import pytest

from constrained_smc_ros.core.delay_compensation import StatePredictor
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.models.two_link import TwoLinkModel

PERIOD_S = 1e-3
FINE_S = 1e-5  # the true plant's RK4 step; every time below is a whole number of these
State = Tuple[List[float], List[float]]


def _ticks(t_s: float) -> int:
    n = round(t_s / FINE_S)
    assert abs(n * FINE_S - t_s) < 1e-12, "test times must lie on the fine grid"
    return n


def _rk4_fine(model: RobotModel, q: List[float], v: List[float], tau: Sequence[float], n: int) -> State:
    """The nominal model as the plant: ``n`` RK4 steps of FINE_S under a constant torque."""
    fd, h = model.forward_dynamics, FINE_S
    for _ in range(n):
        a1 = fd(q, v, tau)
        q2 = [x + 0.5 * h * y for x, y in zip(q, v)]
        v2 = [x + 0.5 * h * y for x, y in zip(v, a1)]
        a2 = fd(q2, v2, tau)
        q3 = [x + 0.5 * h * y for x, y in zip(q, v2)]
        v3 = [x + 0.5 * h * y for x, y in zip(v, a2)]
        a3 = fd(q3, v3, tau)
        q4 = [x + h * y for x, y in zip(q, v3)]
        v4 = [x + h * y for x, y in zip(v, a3)]
        a4 = fd(q4, v4, tau)
        q = [x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4) for x, k1, k2, k3, k4 in zip(q, v, v2, v3, v4)]
        v = [x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4) for x, k1, k2, k3, k4 in zip(v, a1, a2, a3, a4)]
    return q, v


def _torques(model: RobotModel, q0: Sequence[float], n_commands: int) -> List[List[float]]:
    """Torques (N m) that would accelerate each joint at ``q0`` by up to 20 rad/s^2, different for
    every command (eq. 62 at rest)."""
    rest = [0.0] * model.nv
    return [model.computed_torque(q0, rest, [20.0 * math.sin(0.7 * k + 1.3 * j) for j in range(model.nv)])
            for k in range(n_commands)]


def _true_run(model: RobotModel, q0: Sequence[float], torques: List[List[float]], delay_s: float,
              times_s: Sequence[float]) -> List[State]:
    """The plant from rest at ``q0`` under command k acting from ``k * PERIOD_S + delay_s`` (before
    the first: the gravity-holding torque of ``q0``): its states at ``times_s`` (on the fine grid)."""
    effects = {_ticks(k * PERIOD_S + delay_s): tau for k, tau in enumerate(torques)}
    wanted = {_ticks(t) for t in times_s}
    q, v = list(q0), [0.0] * model.nv
    tau: Sequence[float] = model.gravity(q0)
    states = {}
    tick = 0
    for stop in sorted(set(effects) | wanted | {0}):
        q, v = _rk4_fine(model, q, v, tau, stop - tick)
        tick = stop
        states[tick] = (q, v)
        tau = effects.get(tick, tau)
    return [states[_ticks(t)] for t in times_s]


def _predictor_with_history(model: RobotModel, delay_s: float, torques: List[List[float]], k_now: int,
                            **kw) -> StatePredictor:
    p = StatePredictor(model, delay_s, step_s=PERIOD_S, **kw)
    for k in range(k_now):  # the commands sent before now; the one of this step is not yet computed
        p.record(k * PERIOD_S, torques[k])
    return p


def _panda() -> RobotModel:
    from constrained_smc_ros.models.presets import PRESET_JOINTS, preset_urdf
    from constrained_smc_ros.models.urdf import UrdfModel

    return UrdfModel(preset_urdf("panda"), PRESET_JOINTS["panda"], armature=0.1)


TWO_LINK_Q0 = [0.3, -1.1]
PANDA_Q0 = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


@pytest.mark.parametrize("which, delay_s, age_s", [
    ("two_link", 2.5e-3, 0.0),    # the effect times fall between the RK4 steps
    ("two_link", 3e-3, 0.7e-3),   # an older state: the horizon covers its age too
    ("two_link", 0.0, 1.3e-3),    # no actuation delay, only the state's age
    ("panda", 2.5e-3, 0.4e-3),
])
def test_the_prediction_is_the_nominal_plants_state_when_the_torque_acts(which: str, delay_s: float,
                                                                         age_s: float) -> None:
    model, q0 = (TwoLinkModel(), TWO_LINK_Q0) if which == "two_link" else (_panda(), PANDA_Q0)
    k_now = 12
    t_now = k_now * PERIOD_S
    torques = _torques(model, q0, k_now)
    (q, v), (tq, tv) = _true_run(model, q0, torques, delay_s, [t_now - age_s, t_now + delay_s])
    p = _predictor_with_history(model, delay_s, torques, k_now)
    pq, pv = p.predict(q, v, t_now - age_s, t_now)
    assert p.last_horizon_s == pytest.approx(age_s + delay_s, abs=1e-15)
    assert max(abs(a - b) for a, b in zip(pq, tq)) < 1e-6
    assert max(abs(a - b) for a, b in zip(pv, tv)) < 1e-6
    # and it predicted something: the velocity moved a thousand times the tolerance over the horizon
    assert max(abs(a - b) for a, b in zip(pv, v)) > 1e-3


def test_the_horizon_is_clipped_at_max_horizon() -> None:
    model = TwoLinkModel()
    k_now, delay_s, age_s, bound_s = 12, 2.5e-3, 1.5e-3, 3e-3
    t_now = k_now * PERIOD_S
    torques = _torques(model, TWO_LINK_Q0, k_now)
    # the truth as far as the bound reaches
    (q, v), (tq, tv) = _true_run(model, TWO_LINK_Q0, torques, delay_s, [t_now - age_s, t_now - age_s + bound_s])
    p = _predictor_with_history(model, delay_s, torques, k_now, max_horizon_s=bound_s)
    pq, pv = p.predict(q, v, t_now - age_s, t_now)
    assert p.last_horizon_s == bound_s and p.clipped_horizon_count == 1 and p.stale_age_count == 0
    assert max(abs(a - b) for a, b in zip(pq + pv, tq + tv)) < 1e-6


def test_an_age_beyond_max_horizon_predicts_over_the_actuation_delay_from_now() -> None:
    model = TwoLinkModel()
    k_now, delay_s, bound_s = 12, 2e-3, 4e-3
    t_now = k_now * PERIOD_S
    torques = _torques(model, TWO_LINK_Q0, k_now)
    p = _predictor_with_history(model, delay_s, torques, k_now, max_horizon_s=bound_s)
    q, v = [0.2, -0.9], [0.4, -0.3]
    stale = [list(x) for x in p.predict(q, v, t_now - 5e-3, t_now)]  # e.g. a paused simulator's stamp
    assert p.stale_age_count == 1 and p.last_horizon_s == delay_s and p.last_age_s == pytest.approx(5e-3)
    fresh = [list(x) for x in p.predict(q, v, t_now, t_now)]
    assert stale == fresh and p.stale_age_count == 1


def test_a_negative_age_counts_as_zero() -> None:
    model = TwoLinkModel()
    k_now, delay_s = 12, 2e-3
    t_now = k_now * PERIOD_S
    p = _predictor_with_history(model, delay_s, _torques(model, TWO_LINK_Q0, k_now), k_now)
    q, v = [0.2, -0.9], [0.4, -0.3]
    skewed = [list(x) for x in p.predict(q, v, t_now + 0.8e-3, t_now)]
    assert p.negative_age_count == 1 and p.last_horizon_s == delay_s
    assert skewed == [list(x) for x in p.predict(q, v, t_now, t_now)]


def test_a_zero_horizon_returns_the_state_itself() -> None:
    p = StatePredictor(TwoLinkModel(), 0.0)
    q, v = (0.2, -0.9), (0.4, -0.3)
    p.record(0.0, [100.0, -50.0])
    pq, pv = p.predict(q, v, 1.0, 1.0)
    assert pq is q and pv is v and p.last_horizon_s == 0.0
    # a state with an age is still predicted (no actuation delay, but the sample is old)
    pq, pv = p.predict(q, v, 1.0 - 1e-3, 1.0)
    assert p.last_horizon_s == pytest.approx(1e-3) and pv[0] != v[0]


def test_before_any_command_the_drive_is_assumed_to_hold_the_arm() -> None:
    model = TwoLinkModel()
    p = StatePredictor(model, 3e-3)
    q = [0.3, -1.1]
    pq, pv = p.predict(q, [0.0, 0.0], 0.0, 0.0)
    assert list(pq) == q and list(pv) == [0.0, 0.0]  # at rest: g(q) holds it, exactly
    # moving: the gravity-holding torque of the sampled state acts over the whole horizon
    v = [0.5, -0.2]
    pq, pv = (list(x) for x in p.predict(q, v, 0.0, 0.0))
    tq, tv = _rk4_fine(model, list(q), list(v), model.gravity(q), _ticks(3e-3))
    assert max(abs(a - b) for a, b in zip(pq + pv, tq + tv)) < 1e-9
    # and until the first recorded command takes effect
    p.record(0.0, [500.0, 200.0])
    assert [list(x) for x in p.predict(q, v, -3e-3, -3e-3)] == [pq, pv]
    p.reset()
    assert p.commands_in_flight == 0


def test_only_the_commands_a_usable_state_can_need_are_kept() -> None:
    p = StatePredictor(TwoLinkModel(), 2e-3, max_horizon_s=5e-3)
    for k in range(1000):
        p.record(k * PERIOD_S, [float(k), 0.0])
    # the effect times reach back to t_send - max_horizon (5 ms) plus the one acting then
    assert 5 <= p.commands_in_flight <= 9
    before = p.commands_in_flight
    p.record(0.5, [1.0, 1.0])  # sent before the last one: out of order, ignored
    assert p.commands_in_flight == before


def test_recent_ages_give_the_median_and_the_maximum() -> None:
    p = StatePredictor(TwoLinkModel(), 0.0, age_window=3)
    assert p.age_stats() is None
    for age in (5e-3, 1e-3, 2e-3, 4e-3):
        p.predict([0.0, 0.0], [0.0, 0.0], 1.0 - age, 1.0)
    assert p.recent_ages() == pytest.approx([1e-3, 2e-3, 4e-3])
    median, worst = p.age_stats()
    assert median == pytest.approx(2e-3) and worst == pytest.approx(4e-3)
    assert p.predict_count == 4 and p.last_age_s == pytest.approx(4e-3)
    d = p.diagnostics()
    assert (d["predict_count"], d["age_median_s"], d["age_max_s"]) == (4, median, worst)
    assert math.isnan(StatePredictor(TwoLinkModel(), 0.0).diagnostics()["age_max_s"])


@pytest.mark.parametrize("kwargs, name", [
    ({"actuation_delay_s": -1e-3}, "actuation_delay_s"),
    ({"actuation_delay_s": math.nan}, "actuation_delay_s"),
    ({"actuation_delay_s": "soon"}, "actuation_delay_s"),
    ({"actuation_delay_s": 0.0, "max_horizon_s": 0.0}, "max_horizon_s"),
    ({"actuation_delay_s": 0.0, "max_horizon_s": math.inf}, "max_horizon_s"),
    ({"actuation_delay_s": 0.03}, "max_horizon_s"),  # beyond the default bound of 20 ms
    ({"actuation_delay_s": 0.0, "step_s": 0.0}, "step_s"),
    ({"actuation_delay_s": 0.0, "age_window": 0}, "age_window"),
    ({"actuation_delay_s": 0.0, "age_window": 2.5}, "age_window"),
])
def test_bad_parameters_are_named(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        StatePredictor(TwoLinkModel(), **kwargs)


def test_the_model_must_be_a_robot_model() -> None:
    with pytest.raises(ValueError, match="model"):
        StatePredictor(object(), 1e-3)  # type: ignore[arg-type]
