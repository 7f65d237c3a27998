"""Tests of constrained_smc_ros.core.robustness (channel bounds from a stated uncertainty) and
constrained_smc_ros.core.gain_check (the start-up check of the gains); docs/theory.md, "Robustness
a user can state".

The derivation is checked against "true" robots: the same URDF with every link's mass and inertia
scaled by ``1 + delta``, unknown friction applied as a torque and an unannounced payload as a force
at the tool, for the Panda, the UR5 and the paper's two-link robot.
"""

from __future__ import annotations

import math
import re
from typing import List

import numpy as np
import pytest

from constrained_smc_ros.core.funnel import funnel_bound
from constrained_smc_ros.core.gain_check import KT_WARN_RATIO, check_gains
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S, PAPER_WAYPOINTS
from constrained_smc_ros.core.robustness import (
    ChannelBounds,
    Uncertainty,
    coriolis_bound,
    derive_channel_bounds,
    nominal_terms,
    params_from_uncertainty,
    sample_configurations,
)
from constrained_smc_ros.core.sequencers import make_waypoints
from constrained_smc_ros.core.smc import SmcParams
from constrained_smc_ros.models import two_link_equations as tl
from constrained_smc_ros.models.base import RobotModel
from constrained_smc_ros.models.presets import preset_urdf
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.urdf import UrdfModel

PANDA = preset_urdf("panda")
UR5 = preset_urdf("ur5")
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
              "wrist_3_joint"]
STATED = Uncertainty(mass_error=0.1, joint_friction_nm=0.1, joint_damping_nm_s=0.1, payload_kg=0.0)


def scaled_urdf(xml: str, factor: float) -> str:
    """The URDF with every ``<mass value>`` and every ``<inertia>`` entry times ``factor``."""
    def times(match: "re.Match[str]") -> str:
        return f'{match.group(1)}"{float(match.group(2)) * factor!r}"'

    xml = re.sub(r'(<mass\s+value=)"([^"]+)"', times, xml)
    return re.sub(r"<inertia\b[^>]*>", lambda m: re.sub(r'(i[xyz]{2}=)"([^"]+)"', times, m.group(0)), xml)


# -- Uncertainty, samples ------------------------------------------------------------------------

def test_uncertainty_is_validated() -> None:
    assert Uncertainty(joint_friction_nm=(0.1, 0.2)).joint_friction_nm == (0.1, 0.2)
    for bad in ({"mass_error": 1.0}, {"mass_error": -0.1}, {"joint_friction_nm": -1.0},
                {"joint_damping_nm_s": (0.1, math.nan)}, {"payload_kg": math.inf}, {"payload_link": ""},
                {"joint_friction_nm": ()}):
        with pytest.raises(ValueError):
            Uncertainty(**bad)


def test_samples_lie_inside_the_limits_and_include_is_appended() -> None:
    panda = UrdfModel(PANDA, PANDA_JOINTS)
    samples = sample_configurations(panda, 50, seed=3, include=[[0.0] * 7])
    assert len(samples) == 51 and samples[-1] == [0.0] * 7
    arr = np.array(samples[:-1])
    assert np.all(arr >= np.array(panda.position_lower)) and np.all(arr <= np.array(panda.position_upper))
    assert np.ptp(arr[:, 3]) > 2.0  # spread over joint 4's range [-3.07, -0.07]
    assert sample_configurations(panda, 5, seed=3) == samples[:5]
    free = np.array(sample_configurations(TwoLinkModel(), 200))  # no limits: [-pi, pi]
    assert np.all(np.abs(free) <= math.pi) and free.min() < -2.5 and free.max() > 2.5
    with pytest.raises(ValueError):
        sample_configurations(panda, 2, include=[[0.0] * 6])


def test_coriolis_bound_covers_the_box_and_is_exact_for_the_two_link() -> None:
    """Two-link (eq. 69): (C qd)_1 = h (qd1^2 + qd1 qd2 + qd2^2), (C qd)_2 = -h qd1^2, h = -c1 sin q2:
    both extremes sit at the vertex (v1, v2)."""
    model = TwoLinkModel()
    q, v = (0.3, -0.8), (2.0, 1.5)
    h = abs(3.0 * math.sin(q[1]))
    assert coriolis_bound(model, q, v) == pytest.approx([h * (4.0 + 3.0 + 2.25), h * 4.0], rel=1e-9)
    panda = UrdfModel(PANDA, PANDA_JOINTS, armature=0.1)
    rng = np.random.default_rng(0)
    vp = np.array(panda.velocity_limits)
    for q in sample_configurations(panda, 3):
        bound = coriolis_bound(panda, q, vp)
        zero = [0.0] * 7
        g = np.array(panda.computed_torque(q, zero, zero))
        worst = np.zeros(7)
        vertices = [vp * np.array([1.0] + [(-1.0) ** (k >> i) for i in range(6)]) for k in range(64)]
        for qd in vertices + [vp * rng.uniform(-1.0, 1.0, 7) for _ in range(100)]:
            c = 0.5 * (np.array(panda.computed_torque(q, list(qd), zero))
                       + np.array(panda.computed_torque(q, list(-qd), zero))) - g
            worst = np.maximum(worst, np.abs(c))
        # over the whole box; 1.1 to 1.5 times the largest value at the vertices
        assert np.all(worst <= bound + 1e-9) and np.all(bound < 2.0 * worst)


# -- the derivation against true robots ----------------------------------------------------------

def _check_against_true_urdf(xml: str, joints: List[str], armature: float, unc: Uncertainty,
                             seed: int) -> float:
    """Asserts |Psi_j| <= psi_max_j and gamma_min <= Gamma_jj <= gamma_max on a true robot at the
    samples, random velocities in the box (half of them at vertices), random nu within k_r, and
    delta in [-eps, eps]; returns the largest |Psi_j| / psi_max_j seen."""
    nominal = UrdfModel(xml, joints, armature=armature)
    n = nominal.nv
    samples = sample_configurations(nominal, 6, seed=seed)
    v = np.array(nominal.velocity_limits)
    bounds = derive_channel_bounds(nominal, unc, v, samples)
    psi = np.array([b.psi_max for b in bounds])
    gmin = np.array([b.gamma_min for b in bounds])
    gmax = np.array([b.gamma_max for b in bounds])
    nu_max = np.array([p.k_r for p in params_from_uncertainty(SmcParams(), bounds)])
    friction = np.array([unc.joint_friction_nm] * n)
    damping = np.array([unc.joint_damping_nm_s] * n)
    weight = np.array([0.0, 0.0, -9.81 * unc.payload_kg])  # Pinocchio's gravity: world -z
    eps = unc.mass_error
    a = np.array(nominal.armature)
    rng = np.random.default_rng(seed)
    worst = np.zeros(n)
    for delta in (-eps, -0.4 * eps, 0.3 * eps, eps):
        true = UrdfModel(scaled_urdf(xml, 1.0 + delta), joints, armature=armature, compensate_friction=False)
        true_damping = np.array(true.damping) + damping  # the URDF's (compensated) plus the unknown
        for q in samples:
            m_true = np.array(true.mass_matrix(q))
            m_hat = np.array(nominal.mass_matrix(q))
            # the scaling is what the derivation assumes: M = M^ + delta (M^ - A)
            assert m_true == pytest.approx(m_hat + delta * (m_hat - np.diag(a)), rel=1e-9, abs=1e-12)
            gamma = np.linalg.solve(m_true, m_hat)
            assert np.all(np.diag(gamma) >= gmin - 1e-12) and np.all(np.diag(gamma) <= gmax + 1e-12)
            jac = np.array(nominal.payload_jacobian(q))
            for k in range(25):
                qd = v * (rng.choice([-1.0, 1.0], n) if k % 2 else rng.uniform(-1.0, 1.0, n))
                nu = nu_max * (rng.choice([-1.0, 1.0], n) if k % 3 else rng.uniform(-1.0, 1.0, n))
                tau = np.array(nominal.computed_torque(q, list(qd), list(nu)))
                tau_f = true_damping * qd + friction * np.sign(qd)
                rhs = tau - np.array(true.computed_torque(q, list(qd), [0.0] * n)) - tau_f + jac.T @ weight
                qdd = np.linalg.solve(m_true, rhs)
                worst = np.maximum(worst, np.abs(qdd - np.diag(gamma) * nu))
    assert np.all(worst <= psi), f"Psi {worst} exceeds the derived {psi}"
    return float(np.max(worst / psi))


@pytest.mark.parametrize("armature", [0.1, 0.0])
def test_derived_bounds_hold_on_a_true_panda(armature: float) -> None:
    unc = Uncertainty(mass_error=0.1, joint_friction_nm=0.1, joint_damping_nm_s=0.1, payload_kg=1.0)
    tightest = _check_against_true_urdf(PANDA, PANDA_JOINTS, armature, unc, seed=1)
    assert tightest > 0.5  # the bound is reached to within a factor 2 on some joint: not vacuous


def test_derived_bounds_hold_on_a_true_ur5() -> None:
    unc = Uncertainty(mass_error=0.15, joint_friction_nm=0.3, joint_damping_nm_s=0.05, payload_kg=2.0)
    assert _check_against_true_urdf(UR5, UR5_JOINTS, 0.1, unc, seed=2) > 0.5


def test_gamma_range_is_the_link_share_and_armature_narrows_it() -> None:
    """Gamma_jj in [1/(1 + eps l_j), 1/(1 - eps l_j)], l_j = link share of M^_jj: the eigenvalue
    range [1/(1+eps), 1/(1-eps)] without armature, narrower where the armature dominates."""
    samples = sample_configurations(UrdfModel(PANDA, PANDA_JOINTS), 8)
    bare = derive_channel_bounds(UrdfModel(PANDA, PANDA_JOINTS), STATED, [2.0] * 7, samples)
    assert all(b.gamma_min == pytest.approx(1 / 1.1) and b.gamma_max == pytest.approx(1 / 0.9) for b in bare)
    geared = derive_channel_bounds(UrdfModel(PANDA, PANDA_JOINTS, armature=0.1), STATED, [2.0] * 7, samples)
    assert geared[6].gamma_min > 0.99 and geared[6].gamma_max < 1.01  # wrist: M^_77 ~ 0.1 + 0.003
    assert all(g.psi_max < b.psi_max for g, b in zip(geared, bare))


def test_terms_state_unknown_friction_and_reuse() -> None:
    """Uncompensated URDF damping counts as unknown; precomputed terms give the same bounds and
    must match the velocity limits they were made for."""
    samples = sample_configurations(TwoLinkModel(), 4)
    panda_s = sample_configurations(UrdfModel(PANDA, PANDA_JOINTS), 4)
    v = [2.0] * 7
    comp = derive_channel_bounds(UrdfModel(PANDA, PANDA_JOINTS, armature=0.1), STATED, v, panda_s)
    raw = derive_channel_bounds(UrdfModel(PANDA, PANDA_JOINTS, armature=0.1, compensate_friction=False),
                                STATED, v, panda_s)
    assert all(r.psi_max > c.psi_max for r, c in zip(raw, comp))  # + 0.003 N m s/rad x 2 rad/s per joint
    model = TwoLinkModel()
    terms = nominal_terms(model, (1.0, 1.0), samples)
    assert derive_channel_bounds(model, STATED, (1.0, 1.0), samples, terms=terms) == \
        derive_channel_bounds(model, STATED, (1.0, 1.0), samples)
    with pytest.raises(ValueError, match="terms were computed"):
        derive_channel_bounds(model, STATED, (2.0, 1.0), samples, terms=terms)
    with pytest.raises(ValueError, match="velocity_limits"):
        derive_channel_bounds(model, STATED, (math.inf, 1.0), samples)


def _two_link_funnel_limits() -> List[float]:
    """The largest funnel bound of eq. (61) over the segments of Table I, rad/s per joint."""
    wps = make_waypoints(PAPER_WAYPOINTS, tl.TwoLinkParams())
    return [max(funnel_bound(b.q[j], a.q[j]) for a, b in zip(wps, wps[1:])) for j in range(2)]


@pytest.mark.parametrize("eps", [0.0, 0.1])
def test_two_link_paper_friction_and_payload(eps: float) -> None:
    """The paper's friction (0.2 N m s/rad, 0.4 N m) and 80 kg: the derived Psi_M is several times
    the paper's Psi_M = 1 and covers the drift measured in the paper's run (4.05, 2.80 rad/s^2,
    docs/theory.md); it holds on the true two-link robot (Table II scaled, armature 0)."""
    model = TwoLinkModel()
    v = _two_link_funnel_limits()
    unc = Uncertainty(mass_error=eps, joint_friction_nm=0.4, joint_damping_nm_s=0.2, payload_kg=80.0)
    samples = sample_configurations(model, 128, seed=4)
    bounds = derive_channel_bounds(model, unc, v, samples)
    psi = np.array([b.psi_max for b in bounds])
    assert psi[0] > 4.05 and psi[1] > 2.80 and psi.min() > 3.0  # against the paper's Psi_M = 1
    if eps == 0.0:
        assert all(b.gamma_min == b.gamma_max == 1.0 for b in bounds)  # exact model: Gamma = 1
    nu_max = np.array([p.k_r for p in params_from_uncertainty(SmcParams(), bounds)])
    rng = np.random.default_rng(7)
    weight = 80.0 * 9.81
    worst = np.zeros(2)
    for delta in sorted({-eps, eps, 0.0}):
        f = 1.0 + delta
        p = tl.TwoLinkParams()
        true = tl.TwoLinkParams(b1=p.b1 * f, b2=p.b2 * f, b3=p.b3 * f, b4=p.b4 * f, b5=p.b5 * f, c1=p.c1 * f,
                                g1=p.g1 * f, g2=p.g2 * f)
        for q in samples:
            b11, b12, b22 = tl.mass_matrix(q[1], true)
            m_true = np.array([[b11, b12], [b12, b22]])
            gamma = np.linalg.solve(m_true, np.array(model.mass_matrix(q)))
            assert gamma[0, 1] == pytest.approx(0.0, abs=1e-12)  # no armature: Gamma = I / (1 + delta)
            assert bounds[0].gamma_min - 1e-12 <= gamma[0, 0] <= bounds[0].gamma_max + 1e-12
            jac = np.array(model.payload_jacobian(q))
            for _ in range(10):
                qd = np.array(v) * rng.uniform(-1.0, 1.0, 2)
                nu = nu_max * rng.uniform(-1.0, 1.0, 2)
                tau = np.array(model.computed_torque(q, list(qd), list(nu)))
                c11, c12, c21, c22 = tl.coriolis_matrix(q[1], qd[0], qd[1], true)
                bias = np.array([c11 * qd[0] + c12 * qd[1], c21 * qd[0] + c22 * qd[1]])
                bias += np.array(tl.gravity(q[0], q[1], true)) + 0.2 * qd + 0.4 * np.sign(qd)
                for sign in (1.0, -1.0):  # eq. (71) as printed (+y) and as a weight (-y)
                    qdd = np.linalg.solve(m_true, tau - bias + sign * weight * jac[1])
                    worst = np.maximum(worst, np.abs(qdd - np.diag(gamma) * nu))
    assert np.all(worst <= psi) and np.all(worst > 0.5 * psi)


class _ConstantModel(RobotModel):
    """Two joints with a constant ``M = A + L`` (armature ``A``, links ``L``), no gravity or Coriolis."""

    def __init__(self, links: "List[List[float]]", armature: "tuple[float, float]") -> None:
        self.joint_names = ("a", "b")
        self.velocity_limits = self.effort_limits = (math.inf, math.inf)
        self.position_lower, self.position_upper = (-math.inf,) * 2, (math.inf,) * 2
        self.armature = armature
        self._m = np.diag(armature) + np.array(links)

    def computed_torque(self, q, qd, nu):  # type: ignore[no-untyped-def]
        return list(self._m @ np.array(nu, dtype=float))

    def gravity(self, q):  # type: ignore[no-untyped-def]
        return [0.0, 0.0]

    def mass_matrix(self, q):  # type: ignore[no-untyped-def]
        return self._m.tolist()


def test_bounds_are_exact_for_uncoupled_joints() -> None:
    """M = diag(a_j + (1 + delta) l_j): the worst drift of a friction F_j + D_j v_j is at
    delta = -eps, (F_j + D_j v_j) / (a_j + (1 - eps) l_j), and Gamma_jj = M^_jj / M_jj reaches
    1/(1 +- eps l_j / M^_jj); the derived bounds are these, exactly."""
    a, links, eps = (1.0, 0.0), (1.0, 0.5), 0.2
    model = _ConstantModel([[links[0], 0.0], [0.0, links[1]]], a)
    unc = Uncertainty(mass_error=eps, joint_friction_nm=(0.3, 0.1), joint_damping_nm_s=0.05)
    bounds = derive_channel_bounds(model, unc, (2.0, 1.0), [[0.0, 0.0]])
    drift = (0.3 + 0.05 * 2.0, 0.1 + 0.05 * 1.0)
    for j in range(2):
        share = links[j] / (a[j] + links[j])
        assert bounds[j].psi_max == pytest.approx(drift[j] / (a[j] + (1 - eps) * links[j]), rel=1e-12)
        assert bounds[j].gamma_min == pytest.approx(1 / (1 + eps * share), rel=1e-12)
        assert bounds[j].gamma_max == pytest.approx(1 / (1 - eps * share), rel=1e-12)


def test_cross_coupling_fixed_point_converges_or_says_eps_is_too_large() -> None:
    samples = [[0.0, 0.0]]
    model = _ConstantModel((100.0 * np.array([[1.0, 0.999], [0.999, 1.0]])).tolist(), (1.0, 1.0))
    unc = Uncertainty(mass_error=0.1, joint_friction_nm=1.0, joint_damping_nm_s=0.0)
    bounds = derive_channel_bounds(model, unc, (1.0, 1.0), samples)
    nu = [p.k_r for p in params_from_uncertainty(SmcParams(), bounds)]
    # the fixed point: Psi_M itself, with nu_max = k_r(Psi_M)
    assert [b.psi_max for b in derive_channel_bounds(model, unc, (1.0, 1.0), samples, nu_max=nu)] == \
        pytest.approx([b.psi_max for b in bounds], rel=1e-7)
    uncoupled = derive_channel_bounds(model, unc, (1.0, 1.0), samples, nu_max=(0.0, 0.0))
    assert bounds[0].psi_max > uncoupled[0].psi_max
    with pytest.raises(ValueError, match="does not converge.*mass_error 0.8 is too large"):
        derive_channel_bounds(model, Uncertainty(mass_error=0.8), (1.0, 1.0), samples)


# -- gains and the start-up check ----------------------------------------------------------------

def test_params_from_uncertainty_replaces_only_the_bounds() -> None:
    base = SmcParams(mu_r=4.0, eps_r=0.05, eps_c=0.005, a0=70.0)
    out = params_from_uncertainty(base, [ChannelBounds(20.0, 0.9, 1.1), ChannelBounds(5.0, 0.5, 2.0)])
    assert [(p.psi_max, p.gamma_min, p.gamma_max) for p in out] == [(20.0, 0.9, 1.1), (5.0, 0.5, 2.0)]
    assert all(p.mu_r == 4.0 and p.a0 == 70.0 and p.eps_r == 0.05 and p.eps_c == 0.005 for p in out)
    assert out[0].k_r == pytest.approx((4.0 + 20.0 * math.sqrt(2)) / (0.9 * math.sqrt(2)) + 6.0 / 0.9)


def test_paper_gains_fit_one_kilohertz_and_break_at_one_hundred_hertz() -> None:
    """k_r = 45.6 rad/s^2: 0.046 rad/s per 1 ms against the 0.070 rad/s margin (0.65: ok); at
    100 Hz ten times that (error), at 750 Hz in between (0.87: warn)."""
    model = TwoLinkModel()
    samples = sample_configurations(model, 16)
    v = _two_link_funnel_limits()
    fast = check_gains(model, [SmcParams()] * 2, PAPER_MARGIN_RAD_S, 1e-3, v, samples)
    assert [c.level for c in fast] == ["ok", "ok"] and all(c.message == "" for c in fast)
    assert fast[0].k_period_over_margin == pytest.approx(SmcParams().k_r * 1e-3 / PAPER_MARGIN_RAD_S)
    assert 0.6 < fast[0].k_period_over_margin < 0.7
    slow = check_gains(model, SmcParams(), PAPER_MARGIN_RAD_S, 1e-2, v, samples)
    assert [c.level for c in slow] == ["error", "error"]
    msg = slow[1].message
    k_r = SmcParams().k_r  # eq. (42) with the paper's gains, rad/s^2
    assert msg.startswith("joint2: ") and f"{k_r * 1e-2 / PAPER_MARGIN_RAD_S:.2f} x the margin" in msg
    assert f"{PAPER_MARGIN_RAD_S:.4f} rad/s" in msg
    # the rate that brings k_r T to the warning's threshold, KT_WARN_RATIO of the margin
    assert f"raise the rate to >= {k_r / (KT_WARN_RATIO * PAPER_MARGIN_RAD_S):.0f} Hz" in msg
    assert "widen the margin" in msg and "armature" in msg
    mid = check_gains(model, SmcParams(), PAPER_MARGIN_RAD_S, 1.0 / 750.0, v, samples)
    assert [c.level for c in mid] == ["warn", "warn"] and "above 0.75 of it" in mid[0].message


def test_peak_torque_above_the_effort_limit_warns() -> None:
    model = TwoLinkModel()
    samples = sample_configurations(model, 16)
    v = _two_link_funnel_limits()
    free = check_gains(model, SmcParams(), PAPER_MARGIN_RAD_S, 1e-3, v, samples)
    # |g| + |M| k_r: B11 + |B12| = 131.5 + 6 + 13 + 3, times 45.6, plus g1 + g2 = 407.1 (and Coriolis)
    assert 7000.0 < free[0].peak_torque_nm < 7800.0 and free[0].effort_limit_nm == math.inf
    limited = check_gains(model, SmcParams(), PAPER_MARGIN_RAD_S, 1e-3, v, samples,
                          effort_limits=(5000.0, 1e5))
    assert [c.level for c in limited] == ["warn", "ok"]
    assert limited[0].message.startswith("joint1: estimated peak torque") and "5000 N m" in limited[0].message
    both = check_gains(model, SmcParams(), PAPER_MARGIN_RAD_S, 1e-2, v, samples, effort_limits=(5000.0, 1e5))
    assert both[0].level == "error" and "margin" in both[0].message and "effort limit" in both[0].message


def test_panda_at_the_stated_mismatch() -> None:
    """With the drives' armature (0.1 kg m^2) the stated mismatch fits 1 kHz on every joint of the
    Panda; with the bare URDF (armature 0) the wrist's few 1e-3 kg m^2 make it an error."""
    geared = UrdfModel(PANDA, PANDA_JOINTS, armature=0.1)
    samples = sample_configurations(geared, 32)
    v = geared.velocity_limits
    for armature, worst in ((0.1, "warn"), (0.0, "error")):
        model = UrdfModel(PANDA, PANDA_JOINTS, armature=armature)
        params = params_from_uncertainty(SmcParams(), derive_channel_bounds(model, STATED, v, samples))
        checks = check_gains(model, params, PAPER_MARGIN_RAD_S, 1e-3, v, samples)
        levels = {c.level for c in checks}
        assert worst in levels and (armature == 0.0 or "error" not in levels)
        assert all(c.effort_limit_nm in (87.0, 12.0) for c in checks)
        for c in checks:
            assert (c.message == "") == (c.level == "ok") and (c.level == "ok" or c.joint in c.message)
