"""Tests of the MIMO controller (constrained_smc_ros.core.controller): eq. (62) around Algorithm 1, eq. (66) offsets."""

from __future__ import annotations

import math

import pytest

from constrained_smc_ros.core.controller import ConstrainedController, manifold_offset
from constrained_smc_ros.core.paper import DEG, PAPER_MARGIN_RAD_S
from constrained_smc_ros.core.smc import MODE_C1, MODE_TRACKING, SmcParams, control_law_detail
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, computed_torque

P = SmcParams(eps_r=0.05, eps_b=0.1, eps_c=0.005, eps_q=0.1)


def test_manifold_offset_normal() -> None:
    """eq. (66): eta = l - margin when that stays above the floor."""
    assert manifold_offset(0.5, 0.07, 0.102) == (pytest.approx(0.43), False)


def test_manifold_offset_clamped_to_floor() -> None:
    """l - margin <= floor < l: eta = floor, margin shrinks (eq. 10 still holds)."""
    eta, clamped = manifold_offset(0.15, 0.07, 0.102)
    assert clamped and eta == 0.102
    eta, clamped = manifold_offset(0.172, 0.07, 0.102)  # l - margin == floor exactly
    assert clamped and eta == 0.102 and eta < 0.172


def test_manifold_offset_bound_below_floor() -> None:
    """l <= floor: no eta satisfies eq. (10); eta = l/2 keeps the manifold below the bound."""
    assert manifold_offset(0.08, 0.07, 0.102) == (0.04, True)
    assert manifold_offset(0.102, 0.07, 0.102) == (0.051, True)


def test_paper_funnel_never_clamps() -> None:
    """With the paper's funnel (l >= 10 deg/s) eta >= 6 deg/s > 1.02 eta_m = 0.102 rad/s."""
    eta, clamped = manifold_offset(10.0 * DEG, PAPER_MARGIN_RAD_S, 0.102)
    assert not clamped and eta == pytest.approx(6.0 * DEG)


def TwoLinkConstrainedController(params=None, **kw) -> ConstrainedController:
    """The controller on the paper's two-link model."""
    return ConstrainedController(params, TwoLinkModel(), **kw)


def _args() -> tuple:
    return (0.2, -0.6), (0.3, -0.1), (0.5, -0.9), (1.0, 1.0), (1.0, 1.0), (0.0, 0.0), (0.0, 0.0)


def test_step_is_computed_torque_of_algorithm1() -> None:
    ctrl = TwoLinkConstrainedController(P)
    q, qd, w, up, lo, upd, lod = (0.2, -0.6), (0.5, -0.1), (0.5, -0.9), (0.4, 1.0), (1.0, 0.3), (0.2, -0.3), (0.1, 0.5)
    tau = ctrl.step(q, qd, w, up, lo, upd, lod)
    m = PAPER_MARGIN_RAD_S
    r1 = control_law_detail(q[0], qd[0], w[0], up[0] - m, lo[0] - m, upd[0], lod[0], P)
    r2 = control_law_detail(q[1], qd[1], w[1], up[1] - m, lo[1] - m, upd[1], lod[1], P)
    assert r1.mode == MODE_C1 and r2.mode == MODE_TRACKING  # 0.5 > 0.4 - margin
    assert ctrl.last == [r1, r2]
    assert ctrl.last_eta == pytest.approx((up[0] - m, lo[0] - m, up[1] - m, lo[1] - m))
    assert tau == pytest.approx(computed_torque(q[0], q[1], qd[0], qd[1], r1.u, r2.u, TwoLinkParams()))
    assert ctrl.saturation_count == 0 and ctrl.clamp_count == 0


def test_per_joint_params() -> None:
    p2 = P.replace(mu_r=5.0)
    ctrl = TwoLinkConstrainedController((P, p2))
    ctrl.step(*_args())
    assert ctrl.last[1] == control_law_detail(-0.6, -0.1, -0.9, 1.0 - PAPER_MARGIN_RAD_S, 1.0 - PAPER_MARGIN_RAD_S,
                                              0.0, 0.0, p2)


def test_effort_saturation_counts() -> None:
    ctrl = TwoLinkConstrainedController(P, effort_limits_nm=(50.0, 5000.0))
    free = TwoLinkConstrainedController(P)
    raw = free.step(*_args())
    assert abs(raw[0]) > 50.0 and abs(raw[1]) < 5000.0
    tau = ctrl.step(*_args())
    assert tau == [math.copysign(50.0, raw[0]), pytest.approx(raw[1])]
    assert ctrl.saturation_count == 1
    ctrl.step(*_args())
    assert ctrl.saturation_count == 2  # counted per step
    roomy = TwoLinkConstrainedController(P, effort_limits_nm=(1e6, 1e6))
    assert roomy.step(*_args()) == pytest.approx(raw)
    assert roomy.saturation_count == 0


def test_clamp_count() -> None:
    ctrl = TwoLinkConstrainedController(P)
    args = list(_args())
    args[3] = (0.12, 1.0)  # upper bound of joint 1 within margin of the floor
    ctrl.step(*args)
    assert ctrl.clamp_count == 1
    assert ctrl.last_eta[0] == pytest.approx(1.02 * P.eta_min)
    ctrl.step(*_args())
    assert ctrl.clamp_count == 1


def test_set_params_takes_effect() -> None:
    ctrl = TwoLinkConstrainedController(P)
    a = ctrl.step(*_args())
    ctrl.set_params(P.replace(mu_r=20.0))
    b = ctrl.step(*_args())
    assert a != b
    with pytest.raises(ValueError):
        ctrl.set_params((P,))


@pytest.mark.parametrize("kwargs, match", [
    ({"params": (P,)}, "params"),
    ({"params": (P, P, P)}, "params"),
    ({"params": (P, "x")}, "params"),
    ({"margin_rad_s": 0.0}, "margin_rad_s"),
    ({"margin_rad_s": math.nan}, "margin_rad_s"),
    ({"eta_floor_rad_s": 0.1}, "eta_floor_rad_s"),  # must exceed eta_min (eq. 10)
    ({"eta_floor_rad_s": -1.0}, "eta_floor_rad_s"),
    ({"effort_limits_nm": (10.0,)}, "effort_limits_nm"),
    ({"effort_limits_nm": (10.0, 0.0)}, "effort_limits_nm"),
    ({"effort_limits_nm": (10.0, -1.0)}, "effort_limits_nm"),
])
def test_controller_validation(kwargs: dict, match: str) -> None:
    kw = {"params": P, **kwargs}
    with pytest.raises(ValueError, match=match):
        TwoLinkConstrainedController(**kw)


def test_custom_floor() -> None:
    ctrl = TwoLinkConstrainedController(P, eta_floor_rad_s=0.2)
    assert ctrl.eta_floor == (0.2, 0.2)


def test_the_step_places_each_manifold_as_manifold_offset_does() -> None:
    """step() writes eq. (66) out for speed: it must give manifold_offset's eta in every branch
    (above the floor, clamped to the floor, below the floor)."""
    ctrl = TwoLinkConstrainedController(P)
    floor = 1.02 * P.eta_min
    for lu, ll in ((1.0, 0.5), (floor + 0.01, 0.3), (0.5 * floor, 2.0), (floor, floor)):
        ctrl.step((0.2, -0.6), (0.0, 0.0), (0.5, -0.9), (lu, ll), (ll, lu), (0.0, 0.0), (0.0, 0.0))
        expected = [manifold_offset(b, PAPER_MARGIN_RAD_S, floor)[0] for b in (lu, ll, ll, lu)]
        assert list(ctrl.last_eta) == expected


def test_step_refuses_fewer_values_than_joints() -> None:
    ctrl = ConstrainedController(SmcParams(), TwoLinkModel(TwoLinkParams()))
    with pytest.raises(ValueError, match="2 values"):
        ctrl.step((0.1,), (0.0, 0.0), (0.0, 0.0), (1.0, 1.0), (1.0, 1.0), (0.0, 0.0), (0.0, 0.0))
