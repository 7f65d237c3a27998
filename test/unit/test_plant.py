"""Tests of the simulated true plant (sim_node.plants.two_link): eq. (58) with friction (67) and payload (71),
RK4 convergence order, and the holding-brake model."""

from __future__ import annotations

import math
from typing import Tuple

import numpy as np
import pytest

from constrained_smc_ros.models.two_link_equations import TwoLinkParams, coriolis_matrix, gravity, mass_matrix
from sim_node.plants.two_link import FrictionParams, TwoLinkPlant, payload_torque

P = TwoLinkParams()
NO_FRICTION = FrictionParams(0.0, 0.0)


def expected_accel(q: Tuple[float, float], qd: Tuple[float, float], tau: Tuple[float, float],
                   fr: FrictionParams, fy: float) -> np.ndarray:
    """q_ddot = B^-1 (tau + xi - C qdot - f_v qdot - f_s sgn(qdot) - g), eqs. (58), (59), (67)-(71)."""
    b11, b12, b22 = mass_matrix(q[1], P)
    c11, c12, c21, c22 = coriolis_matrix(q[1], qd[0], qd[1], P)
    B = np.array([[b11, b12], [b12, b22]])
    C = np.array([[c11, c12], [c21, c22]])
    v = np.array(qd)
    xi = np.array([fy * (P.d1 * math.cos(q[0]) + P.d2 * math.cos(q[0] + q[1])), fy * P.d2 * math.cos(q[0] + q[1])])
    rhs = np.array(tau) + xi - C @ v - fr.f_v * v - fr.f_s * np.sign(v) - np.array(gravity(q[0], q[1], P))
    return np.linalg.solve(B, rhs)


@pytest.mark.parametrize("qd", [(0.7, -1.1), (-0.4, 0.0), (0.0, 0.0)])
@pytest.mark.parametrize("fy", [0.0, 784.8])
def test_accel_eq58(qd: Tuple[float, float], fy: float) -> None:
    plant = TwoLinkPlant((0.3, -0.8))
    plant.payload_force_n = fy
    q, tau = (0.3, -0.8), (120.0, -40.0)
    got = plant.accel(q[0], q[1], qd[0], qd[1], tau[0], tau[1])
    assert got == pytest.approx(tuple(expected_accel(q, qd, tau, FrictionParams(), fy)), rel=1e-12, abs=1e-12)


def test_friction_terms_eq67() -> None:
    """Friction changes the acceleration by B^-1 (-f_v qdot - f_s sgn(qdot)); sgn(0) = 0 (no stiction
    torque at rest)."""
    q, tau = (0.2, -0.5), (10.0, 5.0)
    with_f = TwoLinkPlant(q, friction=FrictionParams(0.2, 0.4))
    without = TwoLinkPlant(q, friction=NO_FRICTION)
    b11, b12, b22 = mass_matrix(q[1], P)
    B = np.array([[b11, b12], [b12, b22]])
    for qd in [(1.5, -0.3), (-2.0, 0.0), (0.0, 0.0)]:
        diff = np.subtract(with_f.accel(*q, *qd, *tau), without.accel(*q, *qd, *tau))
        v = np.array(qd)
        assert diff == pytest.approx(np.linalg.solve(B, -0.2 * v - 0.4 * np.sign(v)), abs=1e-14)
    assert FrictionParams().scaled(2.0) == FrictionParams(0.4, 0.8)


def test_payload_torque_eq71_and_sign() -> None:
    q1, q2, f = 0.4, -0.9, 784.8
    assert payload_torque(q1, q2, f, P) == pytest.approx(
        (f * (0.6 * math.cos(q1) + 0.4 * math.cos(q1 + q2)), f * 0.4 * math.cos(q1 + q2))
    )
    # with g(q) on the left of (58) and xi on the right, +F_y pushes the end effector up (+y):
    # arm stretched along +x, gravity compensated, at rest -> joint 1 accelerates counter-clockwise.
    plant = TwoLinkPlant((0.0, 0.0), friction=NO_FRICTION)
    g1, g2 = gravity(0.0, 0.0, P)
    plant.payload_force_n = f
    a1, _ = plant.accel(0.0, 0.0, 0.0, 0.0, g1, g2)
    assert a1 > 0.0
    down = TwoLinkPlant((0.0, 0.0), friction=NO_FRICTION, payload_sign=-1.0)
    down.payload_force_n = f
    assert down.accel(0.0, 0.0, 0.0, 0.0, g1, g2)[0] == pytest.approx(-a1)


def _swing(h: float, t_end: float = 0.4) -> np.ndarray:
    plant = TwoLinkPlant((0.3, -0.5), friction=NO_FRICTION)
    plant.brake_engaged = False
    plant.qd1, plant.qd2 = 0.5, -0.8
    for _ in range(int(round(t_end / h))):
        plant.step(0.0, 0.0, h)  # torque-free swing under gravity
    return np.array(plant.state)


def test_rk4_fourth_order() -> None:
    """Halving the step divides the error by ~2^4 = 16 (Richardson ratio of successive differences)."""
    y1, y2, y3, y4 = _swing(0.02), _swing(0.01), _swing(0.005), _swing(0.0025)
    r1 = np.linalg.norm(y1 - y2) / np.linalg.norm(y2 - y3)
    r2 = np.linalg.norm(y2 - y3) / np.linalg.norm(y3 - y4)
    assert 15.0 < r1 < 17.0 and 15.0 < r2 < 17.0


def test_advance_equals_reference_rk4() -> None:
    """advance() (inlined hot loop) is bit-identical to RK4 built from accel()."""
    plant = TwoLinkPlant((0.3, -0.5))
    plant.brake_engaged = False
    plant.payload_force_n = 784.8
    plant.qd1, plant.qd2 = 0.5, -0.8
    q1, q2, v1, v2 = plant.state
    h, tau = 1e-4, (300.0, 50.0)
    ref = TwoLinkPlant((0.3, -0.5))
    ref.payload_force_n = 784.8
    for _ in range(50):
        a1, b1 = ref.accel(q1, q2, v1, v2, *tau)
        k2 = (v1 + 0.5 * h * a1, v2 + 0.5 * h * b1)
        a2, b2 = ref.accel(q1 + 0.5 * h * v1, q2 + 0.5 * h * v2, *k2, *tau)
        k3 = (v1 + 0.5 * h * a2, v2 + 0.5 * h * b2)
        a3, b3 = ref.accel(q1 + 0.5 * h * k2[0], q2 + 0.5 * h * k2[1], *k3, *tau)
        k4 = (v1 + h * a3, v2 + h * b3)
        a4, b4 = ref.accel(q1 + h * k3[0], q2 + h * k3[1], *k4, *tau)
        q1, q2, v1, v2 = (
            q1 + h / 6 * (v1 + 2 * k2[0] + 2 * k3[0] + k4[0]),
            q2 + h / 6 * (v2 + 2 * k2[1] + 2 * k3[1] + k4[1]),
            v1 + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4),
            v2 + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4),
        )
    plant.advance(*tau, h, 50)
    assert plant.state == (q1, q2, v1, v2)
    assert plant.t == pytest.approx(50 * h)


def test_brake_decelerates_then_holds() -> None:
    """Brake: |qdot| falls at the brake deceleration regardless of torque, then the joint is locked."""
    plant = TwoLinkPlant((0.3, -0.5), brake_decel_rad_s2=20.0)
    assert plant.brake_engaged  # engaged before the first command
    plant.qd1, plant.qd2 = 1.0, -0.5
    h = 1e-3
    for k in range(1, 11):
        plant.step(1e5, -1e5, h)  # torques are ignored while braked
        assert plant.qd1 == pytest.approx(1.0 - 20.0 * k * h)
        assert plant.qd2 == pytest.approx(-0.5 + 20.0 * k * h)
    for _ in range(100):
        plant.step(1e5, -1e5, h)
    assert plant.qd1 == 0.0 and plant.qd2 == 0.0
    # stopping distance v^2 / (2 a) (trapezoidal position update)
    assert plant.q1 - 0.3 == pytest.approx(1.0 / 40.0, abs=2e-4)
    assert plant.q2 + 0.5 == pytest.approx(-0.25 / 40.0, abs=2e-4)
    held = plant.state
    for _ in range(100):
        plant.step(1e5, 1e5, h)
    assert plant.state == held
    assert plant.t == pytest.approx(210 * h)


def test_released_brake_follows_torque() -> None:
    plant = TwoLinkPlant((0.0, 0.0))
    plant.brake_engaged = False
    g1, g2 = gravity(0.0, 0.0, P)
    plant.step(g1 + 100.0, g2, 1e-3)
    assert plant.qd1 > 0.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"q0": (math.nan, 0.0)}, "initial angles"),
        ({"brake_decel_rad_s2": 0.0}, "brake_decel"),
        ({"brake_decel_rad_s2": math.inf}, "brake_decel"),
        ({"payload_sign": 0.5}, "payload_sign"),
        ({"friction": FrictionParams(-0.1, 0.4)}, "f_v"),
        ({"friction": FrictionParams(0.2, math.nan)}, "f_s"),
    ],
)
def test_plant_validation(kwargs: dict, match: str) -> None:
    kw = {"q0": (0.0, 0.0), **kwargs}
    with pytest.raises(ValueError, match=match):
        TwoLinkPlant(**kw)
