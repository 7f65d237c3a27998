"""Tests of Algorithm 1 (constrained_smc_ros.core.smc): reachability (17)/(23), the typo resolutions
of eqs. (32), (34), parameter validation and smoothness of the boundary-layer law (32)-(36)."""

from __future__ import annotations

import math
import random
import re
from typing import Callable, List, Tuple

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from constrained_smc_ros.core.smc import (
    DEFAULT_EPS,
    MODE_C1,
    MODE_C2,
    MODE_TRACKING,
    SmcParams,
    control_law,
    control_law_detail,
    min_a0,
)

SQRT2 = math.sqrt(2.0)
State = Tuple[float, float, float, float, float, float, float]  # y, y_dot, w, eta_u, eta_l, eta_u_dot, eta_l_dot
Law = Callable[..., float]


# --------------------------------------------------------------------------------------------
# A literal transcription of Algorithm 1 / eqs. (32)-(36), with switches for the printed typos.
# --------------------------------------------------------------------------------------------

def algorithm1(y: float, y_dot: float, w: float, eta_u: float, eta_l: float, eta_u_dot: float,
               eta_l_dot: float, p: SmcParams, *, typo_a: bool = False, typo_b_sign: bool = False,
               typo_b_gamma: bool = False) -> float:
    """Algorithm 1 as printed when the flags are set, as resolved in smc.py when not.

    typo_a: Gamma_m in both branches of u_s,r (eq. 32 as printed).
    typo_b_sign: ``+ q_s`` in k_s (eq. 34 as printed; Algorithm 1 text has ``-``).
    typo_b_gamma: Gamma_m in both branches of k_s (eq. 34 as printed).
    """
    a0 = p.a0
    sr = y_dot - a0 * w + a0 * y  # eq. (13)
    sc1 = y_dot - eta_u  # eq. (9)
    sc2 = -y_dot - eta_l
    k_r = (p.mu_r + p.psi_max * SQRT2) / (p.gamma_min * SQRT2) + p.eta_dot_max / p.gamma_min  # eq. (20)
    prod = y_dot * sr
    gb = p.gamma_min if (prod >= 0.0 or typo_a) else p.gamma_max
    sat_b = prod / (abs(prod) + p.eps_b) if abs(prod) + p.eps_b > 0.0 else 0.0
    sat_r = sr / (abs(sr) + p.eps_r) if abs(sr) + p.eps_r > 0.0 else 0.0
    u_sr = -sat_r * (k_r + a0 * sat_b * abs(y_dot) / gb)  # eq. (32)
    if sc1 <= 0.0 and sc2 <= 0.0:
        return u_sr
    if sc1 > 0.0:
        s, sc, ed = 1.0, sc1, eta_u_dot
    else:
        s, sc, ed = -1.0, sc2, eta_l_dot
    sat_c = sc / (abs(sc) + p.eps_c)
    p_s = (p.mu_c + p.psi_max * SQRT2) / (p.gamma_min * SQRT2) + sat_c * s * u_sr  # eq. (36), u_s,r for u_r
    q = -ed * (1.0 if sc > 0 else -1.0)  # eq. (30)
    gq = p.gamma_min if (q >= 0.0 or typo_b_gamma) else p.gamma_max
    prod = ed * sc
    q_s = prod / (abs(prod) + p.eps_q) if abs(prod) + p.eps_q > 0.0 else 0.0  # eq. (35)
    sign = 1.0 if typo_b_sign else -1.0
    k_s = p_s + sign * q_s * abs(ed) / gq  # eq. (34)
    return u_sr - s * k_s * sat_c  # eq. (33)


def sigmas(state: State, p: SmcParams) -> Tuple[float, float, float]:
    y, yd, w, eu, el, _, _ = state
    return yd - p.a0 * w + p.a0 * y, yd - eu, -yd - el


def reach_margin(state: State, u: float, psi: float, gamma: float, p: SmcParams) -> Tuple[float, float, float]:
    """``(lhs, rhs, scale)`` of the reachability condition that Algorithm 1 must satisfy.

    Tracking (no constraint active): eq. (17) ``sigma_r (Psi + Gamma u + a0 y_dot) <= -mu_r/sqrt2 |sigma_r|``.
    Constraint c_i active: eq. (23) ``sigma_c (-eta_dot + s Psi + s Gamma u) <= -mu_c/sqrt2 |sigma_c|``.
    ``scale`` bounds the size of the summed terms, for a rounding tolerance.
    """
    y, yd, w, eu, el, eud, eld = state
    sr, sc1, sc2 = sigmas(state, p)
    if sc1 <= 0.0 and sc2 <= 0.0:
        lhs = sr * (psi + gamma * u + p.a0 * yd)
        rhs = -p.mu_r / SQRT2 * abs(sr)
        scale = abs(sr) * (abs(psi) + abs(gamma * u) + abs(p.a0 * yd) + p.mu_r)
        return lhs, rhs, scale
    s, sc, ed = (1.0, sc1, eud) if sc1 > 0.0 else (-1.0, sc2, eld)
    lhs = sc * (-ed + s * psi + s * gamma * u)
    rhs = -p.mu_c / SQRT2 * abs(sc)
    scale = abs(sc) * (abs(ed) + abs(psi) + abs(gamma * u) + p.mu_c)
    return lhs, rhs, scale


def satisfied(state: State, u: float, psi: float, gamma: float, p: SmcParams) -> bool:
    lhs, rhs, scale = reach_margin(state, u, psi, gamma, p)
    return lhs <= rhs + 1e-10 * scale  # float rounding only


def uncertainty_points(p: SmcParams, fracs: List[Tuple[float, float]]) -> List[Tuple[float, float]]:
    """The four corners of eq. (8) plus interior points given by fractions in [0, 1]."""
    pts = [(sp * p.psi_max, g) for sp in (-1.0, 1.0) for g in (p.gamma_min, p.gamma_max)]
    pts += [((2.0 * a - 1.0) * p.psi_max, p.gamma_min + b * (p.gamma_max - p.gamma_min)) for a, b in fracs]
    return pts


# ------------------------------------------------------------------ strategies
coord = st.floats(-4.0, 4.0, allow_nan=False)
vel = st.floats(-8.0, 8.0, allow_nan=False)
eta = st.floats(0.005, 6.0, allow_nan=False)
eta_dot = st.floats(-12.0, 12.0, allow_nan=False)
fracs = st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)), min_size=1, max_size=6)


@st.composite
def smc_params(draw: st.DrawFn) -> SmcParams:
    """Random valid SmcParams with all eps = 0 (the exact law of Theorem III.1)."""
    gmin = draw(st.floats(0.05, 3.0))
    eta_dot_max = draw(st.floats(0.1, 10.0))
    eta_min = draw(st.floats(0.01, 1.0))
    mu_a = draw(st.floats(0.001, 1.0))
    a0 = draw(st.one_of(st.none(), st.floats(1.0, 3.0).map(lambda f: f * min_a0(eta_dot_max, eta_min, mu_a))))
    return SmcParams(
        mu_r=draw(st.floats(0.05, 10.0)), mu_c=draw(st.floats(0.05, 10.0)), psi_max=draw(st.floats(0.0, 5.0)),
        gamma_min=gmin, gamma_max=gmin * draw(st.floats(1.0, 20.0)), eta_dot_max=eta_dot_max,
        eta_min=eta_min, mu_a=mu_a, a0=a0,
    )


def _check_state(state: State, p: SmcParams, pts: List[Tuple[float, float]]) -> None:
    sr, sc1, sc2 = sigmas(state, p)
    assume(sr != 0.0 and sc1 != 0.0 and sc2 != 0.0)
    out = control_law_detail(*state, p)
    expected_mode = MODE_C1 if sc1 > 0 else (MODE_C2 if sc2 > 0 else MODE_TRACKING)
    assert out.mode == expected_mode
    assert (out.sigma_r, out.sigma_c1, out.sigma_c2) == pytest.approx((sr, sc1, sc2), rel=1e-12, abs=1e-12)
    for psi, gamma in pts:
        lhs, rhs, scale = reach_margin(state, out.u, psi, gamma, p)
        assert lhs <= rhs + 1e-10 * scale, (state, psi, gamma, out)


@settings(max_examples=400, deadline=None)
@given(y=coord, yd=vel, w=coord, eu=eta, el=eta, eud=eta_dot, eld=eta_dot, f=fracs)
def test_reachability_paper_params(y: float, yd: float, w: float, eu: float, el: float, eud: float,
                                   eld: float, f: List[Tuple[float, float]]) -> None:
    """Eq. (17) in tracking mode and eq. (23) in constraint mode, every Psi, Gamma of eq. (8)."""
    p = SmcParams()  # eps = 0
    _check_state((y, yd, w, eu, el, eud, eld), p, uncertainty_points(p, f))


@settings(max_examples=400, deadline=None)
@given(p=smc_params(), y=coord, yd=vel, w=coord, eu=eta, el=eta, eud=eta_dot, eld=eta_dot, f=fracs)
def test_reachability_random_params(p: SmcParams, y: float, yd: float, w: float, eu: float, el: float,
                                    eud: float, eld: float, f: List[Tuple[float, float]]) -> None:
    _check_state((y, yd, w, eu, el, eud, eld), p, uncertainty_points(p, f))


@settings(max_examples=200, deadline=None)
@given(p=smc_params(), yd=st.floats(0.01, 8.0), eu=eta, el=eta, eud=eta_dot, eld=eta_dot,
       side=st.sampled_from((1.0, -1.0)), y=coord, w=coord)
def test_reachability_constraint_mode_forced(p: SmcParams, yd: float, eu: float, el: float, eud: float,
                                             eld: float, side: float, y: float, w: float) -> None:
    """Same as above, with the state placed beyond a manifold so (23) is exercised often."""
    state = (y, side * (eu + yd) if side > 0 else -(el + yd), w, eu, el, eud, eld)
    _check_state(state, p, uncertainty_points(p, [(0.3, 0.7)]))


def test_exact_law_closed_form() -> None:
    """With eps = 0 u_r cancels out of the constraint law: u_c = -s k_c0 + s eta_dot / Gamma_q (docs/theory.md)."""
    p = SmcParams()
    for y, eta_dot, gq in ((0.3, -2.0, p.gamma_min), (-0.3, 2.5, p.gamma_max)):
        u1 = control_law(y, 1.0, 0.0, 0.5, 0.5, eta_dot, 0.0, p)  # c1 active, any sigma_r
        assert u1 == pytest.approx(-p.k_c0 + eta_dot / gq, rel=1e-12)
        u2 = control_law(y, -1.0, 0.0, 0.5, 0.5, 0.0, eta_dot, p)  # c2 active
        assert u2 == pytest.approx(p.k_c0 - eta_dot / gq, rel=1e-12)


# ------------------------------------------------------------------ printed typos
def _random_states(n: int, seed: int, p: SmcParams) -> List[State]:
    rng = random.Random(seed)
    out: List[State] = []
    while len(out) < n:
        st_ = (rng.uniform(-2, 2), rng.uniform(-3, 3), rng.uniform(-2, 2), rng.uniform(0.1, 2.0),
               rng.uniform(0.1, 2.0), rng.uniform(-p.eta_dot_max, p.eta_dot_max),
               rng.uniform(-p.eta_dot_max, p.eta_dot_max))
        if all(s != 0.0 for s in sigmas(st_, p)):
            out.append(st_)
    return out


def _violation_share(p: SmcParams, law: Law, mode_filter: Callable[[State], bool], n: int = 4000) -> float:
    """Share of random states (of the given mode) for which some (Psi, Gamma) of eq. (8) breaks (17)/(23)."""
    states = [s for s in _random_states(n, 1234, p) if mode_filter(s)]
    pts = uncertainty_points(p, [(i / 4.0, j / 4.0) for i in range(5) for j in range(5)])
    bad = sum(1 for s in states if not all(satisfied(s, law(*s, p), psi, g, p) for psi, g in pts))
    return bad / len(states)


def _tracking(p: SmcParams) -> Callable[[State], bool]:
    return lambda s: sigmas(s, p)[1] <= 0.0 and sigmas(s, p)[2] <= 0.0


def _constrained(p: SmcParams) -> Callable[[State], bool]:
    return lambda s: not _tracking(p)(s)


def test_resolved_transcription_matches_module_with_eps() -> None:
    """The transcription above (typos resolved) equals smc.control_law, also with eps > 0."""
    p = SmcParams(eps_r=0.05, eps_b=0.02, eps_c=0.01, eps_q=0.03)
    for s in _random_states(2000, 7, p):
        assert control_law(*s, p) == pytest.approx(algorithm1(*s, p), rel=1e-12, abs=1e-12)


def test_resolved_law_never_violates() -> None:
    p = SmcParams()
    assert _violation_share(p, control_law, _tracking(p)) == 0.0
    assert _violation_share(p, control_law, _constrained(p)) == 0.0


def test_typo_a_gamma_m_in_both_branches_breaks_eq17() -> None:
    """Eq. (32) as printed (Gamma_m when b < 0): (17) fails for more than 30 % of the random
    tracking states (b < 0, where Gamma = Gamma_M gives a0 |y_dot sigma_r| (Gamma/Gamma_m - 1) > 0
    on the left of (17), beating the margin)."""
    p = SmcParams()
    share = _violation_share(p, lambda *a: algorithm1(*a, typo_a=True), _tracking(p))
    assert share > 0.3


def test_typo_b_plus_q_and_gamma_m_breaks_eq23() -> None:
    """Eq. (34) as printed (+q_s, Gamma_m in both branches): (23) fails for a large share of
    constrained states (more than 40 %: the states with eta_dot < 0, where the printed law adds
    |eta_dot| (1 + Gamma/Gamma_m) > 0 to the left of (23) instead of cancelling -eta_dot)."""
    p = SmcParams()
    share = _violation_share(p, lambda *a: algorithm1(*a, typo_b_sign=True, typo_b_gamma=True), _constrained(p))
    assert share > 0.4


def test_typo_b_each_half_alone_breaks_eq23() -> None:
    """Fixing only one half of typo (b) is not enough: either half alone leaves (23) failing."""
    p = SmcParams()
    sign_only = _violation_share(p, lambda *a: algorithm1(*a, typo_b_sign=True), _constrained(p))
    gamma_only = _violation_share(p, lambda *a: algorithm1(*a, typo_b_gamma=True), _constrained(p))
    assert sign_only > 0.4
    assert gamma_only > 0.2


# ------------------------------------------------------------------ parameters
POSITIVE = ("mu_r", "mu_c", "gamma_min", "gamma_max", "eta_dot_max", "eta_min", "mu_a")
NON_NEGATIVE = ("psi_max", "eps_r", "eps_b", "eps_c", "eps_q")
NOT_A_NUMBER = (math.nan, math.inf, -math.inf, True, False, "1.0", None, [1.0])


def _rule_error(name: str, value: object, rule: str) -> str:
    """The message (a regular expression) of the check that must reject ``value`` for ``name``:
    the type check, the finiteness check, or ``rule`` (``> 0``, ``>= 0``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return rf"^{name} must be a real number"
    if not math.isfinite(value):
        return rf"^{name} must be finite"
    return rf"^{name} must be {re.escape(rule)}, got"


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("value", (0.0, -1.0, 0, *NOT_A_NUMBER))
def test_positive_fields_rejected(name: str, value: object) -> None:
    kwargs = {name: value}
    if name == "gamma_min" and isinstance(value, (int, float)) and not isinstance(value, bool):
        kwargs["gamma_max"] = 2.0
    with pytest.raises(ValueError, match=_rule_error(name, value, "> 0")):
        SmcParams(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", NON_NEGATIVE)
@pytest.mark.parametrize("value", (-1e-9, -1.0, *NOT_A_NUMBER))
def test_non_negative_fields_rejected(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=_rule_error(name, value, ">= 0")):
        SmcParams(**{name: value})  # type: ignore[arg-type]


def test_the_rule_messages_are_told_apart() -> None:
    """Negative control: gamma_max = 0 is also below the default gamma_min, so without its own
    positivity check it would still be rejected, by the ordering rule; that message must not
    pass for the positivity one."""
    with pytest.raises(ValueError) as ordering:
        SmcParams(gamma_min=2.5, gamma_max=2.0)
    assert str(ordering.value).startswith("gamma_min must be <= gamma_max")
    assert not re.search(_rule_error("gamma_max", 0.0, "> 0"), str(ordering.value))
    assert not re.search(_rule_error("mu_r", math.nan, "> 0"), "mu_r must be > 0, got nan")


@pytest.mark.parametrize("name", NON_NEGATIVE)
def test_non_negative_fields_accept_zero(name: str) -> None:
    assert getattr(SmcParams(**{name: 0.0}), name) == 0.0


def test_gamma_order() -> None:
    with pytest.raises(ValueError, match="gamma_min must be <= gamma_max"):
        SmcParams(gamma_min=2.5, gamma_max=2.0)
    assert SmcParams(gamma_min=1.0, gamma_max=1.0).gamma_max == 1.0


@pytest.mark.parametrize("a0", (60.0, 1.0, 0.0, -5.0, math.nan, math.inf, True))
def test_a0_rejected(a0: object) -> None:
    with pytest.raises(ValueError, match="a0"):
        SmcParams(a0=a0)  # type: ignore[arg-type]


def test_a0_default_and_gains() -> None:
    p = SmcParams()
    assert p.a0 == pytest.approx(6.0 / 0.1 + 0.01)  # eq. (15): 60.01 1/s
    assert p.a0 == pytest.approx(60.01, abs=1e-12)
    assert SmcParams(a0=60.01).a0 == 60.01  # the bound itself is admissible
    assert SmcParams(a0=80.0).a0 == 80.0
    assert p.k_r == pytest.approx((3.0 + SQRT2) / (0.2 * SQRT2) + 6.0 / 0.2)  # eq. (20)
    assert p.k_r == pytest.approx(45.6066, abs=1e-4)
    assert p.k_c0 == pytest.approx((2.0 + SQRT2) / (0.2 * SQRT2))  # eq. (31)
    assert min_a0(6.0, 0.1, 0.01) == pytest.approx(60.01)


def test_replace_recomputes_a0() -> None:
    p = SmcParams().replace(eta_dot_max=3.0, eps_c=0.02)
    assert p.a0 == pytest.approx(30.01)
    assert p.eps_c == 0.02
    with pytest.raises(ValueError, match="eps_r"):
        SmcParams().replace(eps_r=-1.0)


def test_default_eps_is_valid_and_positive() -> None:
    assert set(DEFAULT_EPS) == {"eps_r", "eps_b", "eps_c", "eps_q"}
    assert all(v > 0.0 for v in DEFAULT_EPS.values())
    SmcParams(**DEFAULT_EPS)


# ------------------------------------------------------------------ smoothness and exact signs
EPS = SmcParams(eps_r=0.05, eps_b=0.01, eps_c=0.01, eps_q=0.01)


@pytest.mark.parametrize("side", (1.0, -1.0))
@pytest.mark.parametrize("eta_dot", (-3.0, 0.0, 4.0))
@pytest.mark.parametrize("y", (-0.2, 0.0, 0.3))
def test_continuous_across_constraint_manifold(side: float, eta_dot: float, y: float) -> None:
    """With eps > 0, u_s,c -> u_s,r as sigma_c -> 0 (Section III): no jump at the mode switch."""
    eu, el = 0.6, 0.4
    edge = eu if side > 0 else -el

    def u(delta: float) -> float:
        return control_law(y, edge + side * delta, 0.0, eu, el, eta_dot, eta_dot, EPS)

    jumps = [abs(u(d) - u(-d)) for d in (1e-4, 1e-5, 1e-6)]
    assert jumps[2] < 1e-2
    assert jumps[1] < 0.2 * jumps[0] + 1e-9 and jumps[2] < 0.2 * jumps[1] + 1e-9  # Lipschitz-like, shrinks with delta
    assert control_law_detail(y, edge + side * 1e-6, 0.0, eu, el, eta_dot, eta_dot, EPS).mode != MODE_TRACKING


def test_exact_law_jumps_across_constraint_manifold() -> None:
    """Contrast: with eps = 0 the switch to (28) is a jump of about k_c0."""
    p = SmcParams()
    jump = abs(control_law(0.0, 0.6 + 1e-9, 0.0, 0.6, 0.4, 0.0, 0.0, p)
               - control_law(0.0, 0.6 - 1e-9, 0.0, 0.6, 0.4, 0.0, 0.0, p))
    assert jump > 10.0


def test_continuous_across_sigma_r_and_b_switch() -> None:
    """u_s,r (eq. 32) is continuous where sigma_r or y_dot sigma_r changes sign (eps_r, eps_b > 0)."""
    p = EPS
    # sigma_r = y_dot + a0 y (w = 0): cross sigma_r = 0 at fixed y_dot
    yd = 0.2
    y0 = -yd / p.a0
    d = 1e-12
    assert abs(control_law(y0 + d, yd, 0.0, 1.0, 1.0, 0.0, 0.0, p)
               - control_law(y0 - d, yd, 0.0, 1.0, 1.0, 0.0, 0.0, p)) < 1e-4
    # cross y_dot = 0 (b switches between the Gamma_m and Gamma_M branch)
    assert abs(control_law(0.01, d, 0.0, 1.0, 1.0, 0.0, 0.0, p)
               - control_law(0.01, -d, 0.0, 1.0, 1.0, 0.0, 0.0, p)) < 1e-4


def test_exact_sign_branches() -> None:
    """Algorithm 1 branch tests use exact signs: sigma_c = 0 is tracking, b >= 0 -> Gamma_m, b < 0 -> Gamma_M."""
    p = SmcParams()
    # sigma_c1 == 0 exactly: "for all c_i: sigma_c_i <= 0" -> u = u_s,r
    out = control_law_detail(0.0, 0.5, 0.0, 0.5, 0.5, 3.0, 3.0, p)
    assert out.mode == MODE_TRACKING and out.sigma_c1 == 0.0
    assert out.u == pytest.approx(-(p.k_r + p.a0 * 0.5 / p.gamma_min))  # b > 0
    out = control_law_detail(0.0, -0.5, 0.0, 0.5, 0.5, 3.0, 3.0, p)
    assert out.mode == MODE_TRACKING and out.sigma_c2 == 0.0
    # sigma_r = 0 exactly with eps = 0: sgn(0) = 0 -> u = 0
    assert control_law(-0.1 / p.a0 * 1.0, 0.1, 0.0, 1.0, 1.0, 0.0, 0.0, p) == pytest.approx(0.0, abs=1e-9)
    # b < 0: sigma_r > 0 with y_dot < 0 -> Gamma_M branch, u = -(k_r - a0 |y_dot| / Gamma_M)
    u = control_law(1.0, -0.3, 0.0, 1.0, 1.0, 0.0, 0.0, p)
    assert u == pytest.approx(-(p.k_r - p.a0 * 0.3 / p.gamma_max))
    # c1 active, eta_dot = 0 -> q = 0 >= 0 -> Gamma_m branch, term vanishes: u = -k_c0
    assert control_law(0.0, 1.0, 0.0, 0.5, 0.5, 0.0, 0.0, p) == pytest.approx(-p.k_c0)


def test_eps_branch_uses_exact_sign_of_q() -> None:
    """With eps_q > 0 the Gamma branch of eq. (34) still follows sgn(q), q = -eta_dot sgn(sigma_c) (eq. 30)."""
    p = SmcParams(eps_q=0.5)
    for eta_dot, gq in ((-2.0, p.gamma_min), (2.0, p.gamma_max)):
        sc = 0.5
        u = control_law(0.0, 0.5 + sc, 0.0, 0.5, 0.5, eta_dot, 0.0, p)
        q_s = eta_dot * sc / (abs(eta_dot * sc) + 0.5)
        assert u == pytest.approx(-(p.k_c0 - q_s * abs(eta_dot) / gq), rel=1e-12)


def test_eps_shrinks_gain_inside_boundary_layer() -> None:
    """Inside the boundary layer the law is proportional: u_s,r ~ -sigma_r / eps_r * k_r near sigma_r = 0."""
    p = SmcParams(eps_r=0.1)
    sr = 1e-4
    u = control_law(sr / p.a0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, p)
    assert u == pytest.approx(-sr / (sr + 0.1) * p.k_r, rel=1e-12)
