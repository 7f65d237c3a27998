"""One set of checks over every implementation of an interface: every nominal robot model
(:class:`~constrained_smc_ros.models.base.RobotModel`) and every simulated plant (the
``DrivePlant`` protocol the shared drive runs).

A new model or plant is added to ``MODELS`` or ``PLANTS`` and must pass every check here; the
implementation-specific tests (test_models.py, test_plant.py, test_mujoco_plant.py) stay where
they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, List, Sequence

import numpy as np
import pytest

from arm_models import PANDA, PANDA_ARM, PANDA_Q0, UR5, UR5_ARM
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.urdf import UrdfModel
from sim_node.plants.mujoco_arm import MujocoPlant
from sim_node.plants.two_link import TwoLinkPlant

TABLE2_URDF = (Path(__file__).resolve().parents[2] / "config" / "two_link_table2.urdf").read_text()
UR5_Q0 = [0.3, -1.2, 1.0, -0.5, 0.8, 0.1]

MODELS: dict = {
    "two_link": lambda: TwoLinkModel(),
    "two_link_urdf": lambda: UrdfModel(TABLE2_URDF, ["joint1", "joint2"]),
    "panda": lambda: UrdfModel(PANDA, PANDA_ARM, armature=0.1),
    "ur5": lambda: UrdfModel(UR5, UR5_ARM, armature=0.1),
}


def _samples(model: RobotModel, rng: np.random.Generator, k: int = 8):
    """``k`` random (q, qdot, nu) inside the joint ranges (rad, rad/s, rad/s^2)."""
    lo = np.array([x if math.isfinite(x) else -math.pi for x in model.position_lower])
    hi = np.array([x if math.isfinite(x) else math.pi for x in model.position_upper])
    for _ in range(k):
        yield (rng.uniform(lo, hi).tolist(), rng.uniform(-1.0, 1.0, model.nv).tolist(),
               rng.uniform(-2.0, 2.0, model.nv).tolist())


@pytest.fixture(params=sorted(MODELS), scope="module")
def model(request) -> RobotModel:
    return MODELS[request.param]()


def test_a_model_describes_each_joint_once(model: RobotModel) -> None:
    n = model.nv
    assert n == len(model.joint_names) == len(set(model.joint_names)) >= 1
    for name in ("velocity_limits", "effort_limits", "position_lower", "position_upper"):
        values = getattr(model, name)
        assert len(values) == n, name
        assert not any(math.isnan(v) for v in values), name
    assert all(v > 0.0 for v in model.velocity_limits + model.effort_limits)
    assert all(lo < hi for lo, hi in zip(model.position_lower, model.position_upper))


def test_the_mass_matrix_is_symmetric_positive_definite(model: RobotModel) -> None:
    rng = np.random.default_rng(1)
    for q, _, _ in _samples(model, rng):
        m = np.array(model.mass_matrix(q))
        assert m.shape == (model.nv, model.nv)
        assert np.allclose(m, m.T, rtol=0.0, atol=1e-9 * np.abs(m).max())
        assert np.linalg.eigvalsh(m).min() > 0.0


def test_computed_torque_is_eq62_affine_in_nu_with_the_mass_matrix(model: RobotModel) -> None:
    """``tau(nu) = M(q) nu + bias(q, qdot)`` (eq. 62, general form)."""
    rng = np.random.default_rng(2)
    for q, qd, nu in _samples(model, rng):
        tau = np.array(model.computed_torque(q, qd, nu))
        bias = np.array(model.bias(q, qd))
        m = np.array(model.mass_matrix(q))
        assert np.allclose(tau, m @ np.array(nu) + bias, rtol=1e-9, atol=1e-9 * (1.0 + np.abs(tau).max()))


def test_forward_dynamics_inverts_computed_torque(model: RobotModel) -> None:
    rng = np.random.default_rng(3)
    for q, qd, nu in _samples(model, rng):
        qdd = model.forward_dynamics(q, qd, model.computed_torque(q, qd, nu))
        assert np.allclose(qdd, nu, rtol=1e-7, atol=1e-7)


def test_gravity_is_the_torque_that_holds_the_arm_at_rest(model: RobotModel) -> None:
    """At rest the bias is the gravity torque (the safe hold); friction has no sign at qdot = 0."""
    rng = np.random.default_rng(4)
    for q, _, _ in _samples(model, rng):
        g = np.array(model.gravity(q))
        assert g.shape == (model.nv,)
        assert np.allclose(model.bias(q, [0.0] * model.nv), g, rtol=1e-9, atol=1e-9)


def test_the_payload_jacobian_is_the_tool_velocity_per_joint_rate(model: RobotModel) -> None:
    """Rows x, y, z (m/rad) of the tool end: J^T F is the torque of a force F there, so the
    weight of a mass the model does not know shows up as torque in gravity's direction."""
    rng = np.random.default_rng(5)
    q, _, _ = next(_samples(model, rng, 1))
    jac = np.array(model.payload_jacobian(q))
    assert jac.shape == (3, model.nv)
    assert np.isfinite(jac).all() and np.abs(jac).max() > 0.0


# -- plants ---------------------------------------------------------------------------------------------
@dataclass
class PlantCase:
    plant: object
    commanded: List[int]  # indices of the commanded joints in positions() order
    hold: Callable[[], Sequence[float]]  # a torque (N m, command order) near gravity at the start
    step_s: float  # the integration step the plant takes (s)


def _two_link() -> PlantCase:
    plant = TwoLinkPlant((0.46, -0.9))
    nominal = TwoLinkModel()
    return PlantCase(plant, [0, 1], lambda: nominal.gravity(list(plant.positions())), 1e-4)


def _mujoco(urdf: str, joints: List[str], q0: List[float]) -> Callable[[], PlantCase]:
    def make() -> PlantCase:
        plant = MujocoPlant.from_urdf(urdf, joints, q0)
        nominal = UrdfModel(urdf, joints)
        index = [plant.joint_names.index(j) for j in joints]
        return PlantCase(plant, index, lambda: nominal.gravity(plant.command_state()[0]), plant.timestep)
    return make


PLANTS = {"two_link": _two_link, "panda": _mujoco(PANDA, PANDA_ARM, PANDA_Q0), "ur5": _mujoco(UR5, UR5_ARM, UR5_Q0)}


@pytest.fixture(params=sorted(PLANTS))
def make(request) -> Callable[[], PlantCase]:
    return PLANTS[request.param]


def test_a_plant_starts_braked_at_rest_and_advances_its_clock(make) -> None:
    case = make()
    p = case.plant
    assert p.brake_engaged
    assert all(v == 0.0 for v in p.velocities())
    n = len(p.positions())
    assert len(p.velocities()) == n and n >= len(case.commanded)
    t0 = p.t
    p.advance_steps(case.hold(), case.step_s, 5)
    assert p.t == pytest.approx(t0 + 5 * case.step_s, abs=1e-12)


def test_the_brake_never_lets_a_velocity_grow_and_applies_no_commanded_torque(make) -> None:
    case = make()
    p = case.plant
    nj = len(case.commanded)
    p.brake_engaged = False
    tau = np.array(case.hold()) + [5.0 * (1 if k % 2 else -1) for k in range(nj)]
    p.advance_steps(tau.tolist(), case.step_s, round(0.05 / case.step_s))  # moving
    p.brake_engaged = True
    speed = np.abs(np.array(p.velocities()))
    assert speed.max() > 0.0
    for _ in range(20):
        p.advance_steps([1e3] * nj, case.step_s, 5)  # a torque the brake must ignore
        now = np.abs(np.array(p.velocities()))
        assert (now <= speed + 1e-12).all()
        speed = now
    efforts = p.efforts([1e3] * nj)
    assert all(efforts[i] == 0.0 for i in case.commanded)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_released_plant_accelerates_each_joint_along_its_torque(make, sign: float) -> None:
    """From rest with the nominal gravity held, a torque step on one joint moves it that way."""
    nj = len(make().commanded)
    for k in range(nj):
        case = make()
        p = case.plant
        p.brake_engaged = False
        tau = np.array(case.hold())
        tau[k] += sign * 2.0
        p.advance_steps(tau.tolist(), case.step_s, 2)
        v = p.velocities()[case.commanded[k]]
        assert sign * v > 0.0, f"joint {k}: velocity {v} under a torque step of sign {sign}"


def test_a_plant_is_deterministic(make) -> None:
    """The same commands from the same start give the same trajectory, bit for bit."""
    traces = []
    for _ in range(2):
        case = make()
        p = case.plant
        p.brake_engaged = False
        trace = []
        for i in range(30):
            tau = np.array(case.hold()) + 3.0 * math.sin(0.3 * i)
            p.advance_steps(tau.tolist(), case.step_s, 2)
            trace.append((tuple(p.positions()), tuple(p.velocities())))
        traces.append(trace)
    assert traces[0] == traces[1]
