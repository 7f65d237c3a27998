"""Tests of the nominal two-link model (constrained_smc_ros.models.two_link_equations): Table I/II,
eqs. (62), (68)-(72)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constrained_smc_ros.models.two_link_equations import (
    TwoLinkParams,
    computed_torque,
    coriolis_matrix,
    forward_kinematics,
    gravity,
    inverse_kinematics,
    mass_matrix,
)

P = TwoLinkParams()
angle = st.floats(-2.0 * math.pi, 2.0 * math.pi, allow_nan=False)
rate = st.floats(-5.0, 5.0, allow_nan=False)

#: Table I: x, y (m), q1, q2 (deg)
TABLE_I = {
    "A": (0.900, 0.100, 26.511, -51.318),
    "B": (-0.700, 0.500, 168.873, -62.720),
    "C": (0.100, 0.400, 117.562, -136.817),
}


@pytest.mark.parametrize("name", sorted(TABLE_I))
def test_ik_reproduces_table_i(name: str) -> None:
    x, y, q1_deg, q2_deg = TABLE_I[name]
    q1, q2 = inverse_kinematics(x, y, P)
    assert round(math.degrees(q1), 3) == q1_deg
    assert round(math.degrees(q2), 3) == q2_deg


def test_ik_positive_elbow_branch() -> None:
    x, y = 0.9, 0.1
    q1n, q2n = inverse_kinematics(x, y, P)
    q1p, q2p = inverse_kinematics(x, y, P, elbow_negative=False)
    assert q2p == pytest.approx(-q2n)
    assert forward_kinematics(q1p, q2p, P) == pytest.approx((x, y), abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(r=st.floats(0.2 + 1e-6, 1.0 - 1e-6), phi=st.floats(-math.pi, math.pi), neg=st.booleans())
def test_fk_of_ik_is_identity(r: float, phi: float, neg: bool) -> None:
    x, y = r * math.cos(phi), r * math.sin(phi)
    q1, q2 = inverse_kinematics(x, y, P, elbow_negative=neg)
    assert -math.pi <= q1 <= math.pi
    assert (q2 <= 0.0) if neg else (q2 >= 0.0)
    fx, fy = forward_kinematics(q1, q2, P)  # eq. (72)
    assert fx == pytest.approx(x, abs=1e-9) and fy == pytest.approx(y, abs=1e-9)


def test_fk_eq72() -> None:
    q1, q2 = 0.3, -0.7
    assert forward_kinematics(q1, q2, P) == pytest.approx(
        (0.6 * math.cos(q1) + 0.4 * math.cos(q1 + q2), 0.6 * math.sin(q1) + 0.4 * math.sin(q1 + q2)))


@pytest.mark.parametrize("xy", [(1.01, 0.0), (0.0, -1.2), (0.1, 0.1), (0.0, 0.0), (math.nan, 0.5), (0.5, math.inf)])
def test_ik_out_of_reach(xy: tuple) -> None:
    with pytest.raises(ValueError):
        inverse_kinematics(xy[0], xy[1], P)


def test_ik_reach_boundary() -> None:
    assert inverse_kinematics(1.0, 0.0, P) == pytest.approx((0.0, 0.0), abs=1e-6)  # fully stretched
    q1, q2 = inverse_kinematics(0.2, 0.0, P)  # fully folded
    assert abs(q2) == pytest.approx(math.pi, abs=1e-6)


@settings(max_examples=300, deadline=None)
@given(q2=angle)
def test_mass_matrix_spd(q2: float) -> None:
    b11, b12, b22 = mass_matrix(q2, P)  # eq. (68)
    assert b11 == pytest.approx(131.5 + 6.0 * math.cos(q2))
    assert b12 == pytest.approx(13.0 + 3.0 * math.cos(q2))
    assert b22 == 112.0
    B = np.array([[b11, b12], [b12, b22]])
    assert np.allclose(B, B.T)
    assert np.all(np.linalg.eigvalsh(B) > 100.0)  # smallest eigenvalue ~109 over every q2


def test_coriolis_as_printed() -> None:
    """Eq. (69) as printed: C = -c1 sin(q2) [[qd1, qd1 + qd2], [-qd1, 0]] (qd1, not qd2, in C11)."""
    q2, qd1, qd2 = 0.8, 0.7, -1.3
    h = -3.0 * math.sin(q2)
    assert coriolis_matrix(q2, qd1, qd2, P) == pytest.approx((h * qd1, h * (qd1 + qd2), -h * qd1, 0.0))


def test_gravity_eq70() -> None:
    q1, q2 = 0.4, -1.1
    assert gravity(q1, q2, P) == pytest.approx(
        (309.0 * math.cos(q1) + 98.1 * math.cos(q1 + q2), 98.1 * math.cos(q1 + q2)))


@settings(max_examples=300, deadline=None)
@given(q1=angle, q2=angle, qd1=rate, qd2=rate, nu1=st.floats(-100, 100), nu2=st.floats(-100, 100))
def test_computed_torque_eq62(q1: float, q2: float, qd1: float, qd2: float, nu1: float, nu2: float) -> None:
    b11, b12, b22 = mass_matrix(q2, P)
    c11, c12, c21, c22 = coriolis_matrix(q2, qd1, qd2, P)
    g1, g2 = gravity(q1, q2, P)
    B = np.array([[b11, b12], [b12, b22]])
    C = np.array([[c11, c12], [c21, c22]])
    expected = B @ np.array([nu1, nu2]) + C @ np.array([qd1, qd2]) + np.array([g1, g2])
    assert computed_torque(q1, q2, qd1, qd2, nu1, nu2, P) == pytest.approx(tuple(expected), rel=1e-9, abs=1e-8)


def test_params_table_ii_defaults() -> None:
    assert (P.b1, P.b2, P.b3, P.b4, P.b5, P.c1, P.g1, P.g2, P.d1, P.d2) == (
        131.5, 6.0, 13.0, 3.0, 112.0, 3.0, 309.0, 98.1, 0.6, 0.4)


@pytest.mark.parametrize("name", ["b1", "b2", "c1", "g1", "d2"])
@pytest.mark.parametrize("value", [math.nan, math.inf, "1", None])
def test_params_reject_non_finite(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        TwoLinkParams(**{name: value})  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["b1", "b5", "d1", "d2"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_params_reject_non_positive(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        TwoLinkParams(**{name: value})


@pytest.mark.parametrize("kwargs", [{"b2": 140.0}, {"b4": 120.0}, {"b3": 130.0}])
def test_params_reject_indefinite_mass_matrix(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="positive definite"):
        TwoLinkParams(**kwargs)
