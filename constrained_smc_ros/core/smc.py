"""Algorithm 1: robust constrained sliding-mode control of one relative-degree-two channel.

The channel is ``y_ddot = Psi + Gamma * u`` (eq. 6) with unknown ``|Psi| <= Psi_M`` and
``0 < Gamma_m <= Gamma <= Gamma_M`` (eq. 8).  The tracking law drives ``y`` to the set-point
``w``; when the constrained variable ``y_dot`` crosses the manifold ``eta`` placed below a bound
``l`` (eq. 9, 10), a constraint law takes over and pushes it back (eq. 33).

Units follow the channel: for a robot joint ``y`` is in rad, ``y_dot`` and ``eta`` in rad/s,
``eta_dot`` in rad/s^2 and ``u`` in rad/s^2 (the virtual input ``nu`` of eq. 62).

Three typos of the paper are resolved here in the form its own derivation gives (see
``docs/theory.md``):

(a) eq. (32) / Algorithm 1 print ``Gamma_m`` in both branches of ``u_s,r``; eqs. (18)-(19)
    need ``Gamma_M`` when ``b = sgn(y_dot sigma_r) < 0``.
(b) eq. (34) prints ``+q_s`` and ``Gamma_m`` in both branches; eqs. (27), (29), (30) give
    ``k_s = p_s - q_s |eta_dot| / Gamma_m`` if ``q >= 0`` and ``... / Gamma_M`` if ``q < 0``
    (the Algorithm 1 text).
(c) Algorithm 1 uses ``u_r`` inside ``p_s`` but computes only ``u_s,r``: ``u_s,r`` is used.

No ROS and no I/O in this module; everything is plain Python floats for speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Optional, Tuple

from constrained_smc_ros.core.checks import non_negative, positive

#: Active law: tracking (eq. 32), upper constraint c1 (eq. 33, s = +1), lower constraint c2 (s = -1).
MODE_TRACKING = 0
MODE_C1 = 1
MODE_C2 = 2
MODE_NAMES = ("tracking", "c1", "c2")

_SQRT2 = math.sqrt(2.0)

#: Boundary layers of the smooth sign approximations used by the offline run, the nodes and
#: config/two_link.yaml; chosen by the sweep in docs/studies/eps_sweep.md (the paper gives none).
DEFAULT_EPS = {"eps_r": 0.05, "eps_b": 0.1, "eps_c": 0.005, "eps_q": 0.1}


def min_a0(eta_dot_max: float, eta_min: float, mu_a: float) -> float:
    """Smallest admissible tracking-manifold slope ``a0 = etadot_M / eta_m + mu_a`` (eqs. 15, 42), 1/s."""
    return eta_dot_max / eta_min + mu_a


@dataclass(frozen=True)
class SmcParams:
    """Parameters of Algorithm 1 for one channel, validated on construction.

    Attributes:
        mu_r: reaching rate of the tracking manifold (eq. 17), > 0.
        mu_c: reaching rate of the constraint manifolds (eq. 23), > 0.
        psi_max: ``Psi_M``, bound of the unknown drift ``|Psi|`` (eq. 8), >= 0, channel units/s^2.
        gamma_min: ``Gamma_m``, lower bound of the unknown input gain (eq. 8), > 0.
        gamma_max: ``Gamma_M``, upper bound of the input gain, >= ``gamma_min``.
        eta_dot_max: ``etadot_M``, bound of ``|eta_dot|`` (eq. 11), > 0, rad/s^2 for a joint.
        eta_min: ``eta_m``, lower bound of ``eta`` (eq. 12), > 0, rad/s for a joint.
        mu_a: margin of ``a0`` (eq. 15), > 0, 1/s.
        a0: slope of the tracking manifold (eq. 13), 1/s; ``None`` gives ``etadot_M/eta_m + mu_a``.
        eps_r, eps_b, eps_c, eps_q: boundary-layer widths of the smooth sign approximations
            ``sgn(a) ~ a / (|a| + eps)`` (eqs. 32-36), >= 0; all zero gives the exact law.
    """

    mu_r: float = 3.0
    mu_c: float = 2.0
    psi_max: float = 1.0
    gamma_min: float = 0.2
    gamma_max: float = 2.0
    eta_dot_max: float = 6.0
    eta_min: float = 0.1
    mu_a: float = 0.01
    a0: Optional[float] = None
    eps_r: float = 0.0
    eps_b: float = 0.0
    eps_c: float = 0.0
    eps_q: float = 0.0
    # Derived constants, filled in __post_init__.
    k_r: float = field(init=False, repr=False, compare=False, default=0.0)
    k_c0: float = field(init=False, repr=False, compare=False, default=0.0)
    law_coefficients: Tuple[float, ...] = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self) -> None:
        for name in ("mu_r", "mu_c", "gamma_min", "gamma_max", "eta_dot_max", "eta_min", "mu_a"):
            positive(name, getattr(self, name))
        for name in ("psi_max", "eps_r", "eps_b", "eps_c", "eps_q"):
            non_negative(name, getattr(self, name))
        if self.gamma_min > self.gamma_max:
            raise ValueError(
                f"gamma_min must be <= gamma_max (eq. 8), got gamma_min={self.gamma_min!r} "
                f"> gamma_max={self.gamma_max!r}"
            )
        lowest = min_a0(self.eta_dot_max, self.eta_min, self.mu_a)
        if self.a0 is None:
            object.__setattr__(self, "a0", lowest)
        else:
            positive("a0", self.a0)
            if self.a0 < lowest * (1.0 - 1e-12):
                raise ValueError(
                    f"a0 must be >= eta_dot_max/eta_min + mu_a = {lowest!r} (eq. 15), got {self.a0!r}"
                )
        # eq. (20): k_r = (mu_r + Psi_M sqrt2) / (Gamma_m sqrt2) + etadot_M / Gamma_m
        k_r = (self.mu_r + self.psi_max * _SQRT2) / (self.gamma_min * _SQRT2) + self.eta_dot_max / self.gamma_min
        object.__setattr__(self, "k_r", k_r)
        # first term of p_c, eqs. (31), (36): (mu_c + Psi_M sqrt2) / (Gamma_m sqrt2)
        object.__setattr__(self, "k_c0", (self.mu_c + self.psi_max * _SQRT2) / (self.gamma_min * _SQRT2))
        # what law_step reads, in its order (one tuple: the hot path unpacks it once per call)
        object.__setattr__(self, "law_coefficients", (self.a0, self.gamma_min, self.gamma_max, self.eps_b,
                                                      self.eps_r, k_r, self.eps_c, self.k_c0, self.eps_q))

    def replace(self, **changes: float) -> "SmcParams":
        """A copy with some fields changed (``a0`` is recomputed unless given)."""
        values = {
            name: getattr(self, name)
            for name in ("mu_r", "mu_c", "psi_max", "gamma_min", "gamma_max", "eta_dot_max",
                         "eta_min", "mu_a", "eps_r", "eps_b", "eps_c", "eps_q")
        }
        values.update(changes)
        return SmcParams(**values)


class LawOutput(NamedTuple):
    """Result of one evaluation of Algorithm 1, for diagnostics."""

    u: float
    mode: int
    sigma_r: float
    sigma_c1: float
    sigma_c2: float


def law_step(
    y: float,
    y_dot: float,
    w: float,
    eta_upper: float,
    eta_lower: float,
    eta_upper_dot: float,
    eta_lower_dot: float,
    params: SmcParams,
) -> Tuple[float, int, float, float, float]:
    """Algorithm 1 for one channel: ``(u, mode, sigma_r, sigma_c1, sigma_c2)`` as a plain tuple (the
    controller's hot loop; :func:`control_law_detail` gives the same as a :class:`LawOutput`).

    Args:
        y: control variable ``y_r`` (rad).
        y_dot: its derivative, the constrained variable (rad/s).
        w: constant set-point (rad).
        eta_upper: ``eta_c1 > 0``, manifold below the upper bound ``l_c1`` (rad/s).
        eta_lower: ``eta_c2 > 0``, magnitude of the manifold above the lower bound ``-l_c2`` (rad/s).
        eta_upper_dot, eta_lower_dot: their time derivatives (rad/s^2).
        params: the validated parameters.
    """
    # The hot path of every controller step: one tuple unpack instead of nine attribute reads, and
    # |x| written as a comparison (no call); every operation and its order are the same as written
    # per equation below, so the result is bit for bit that of the formulas.
    a0, gamma_m, gamma_M, eps_b, eps_r, k_r, eps_c, k_c0, eps_q = params.law_coefficients
    sigma_r = y_dot - a0 * w + a0 * y  # eq. (13)
    sigma_c1 = y_dot - eta_upper  # eq. (9), s_c1 = +1
    sigma_c2 = -y_dot - eta_lower  # eq. (9), s_c2 = -1

    # u_s,r, eq. (32) with typo (a) resolved: Gamma_M in the b < 0 branch (eqs. 18-19).
    prod = y_dot * sigma_r
    if prod >= 0.0:  # b = sgn(y_dot sigma_r) >= 0: Gamma_m
        gamma_b = gamma_m
        den = prod + eps_b
    else:
        gamma_b = gamma_M
        den = eps_b - prod
    # sat_b = prod / den first: den * gamma_b can underflow to 0 for subnormal prod (eps_b = 0)
    b_term = a0 * (prod / den) * (y_dot if y_dot >= 0.0 else -y_dot) / gamma_b if den > 0.0 else 0.0
    den = (sigma_r if sigma_r >= 0.0 else -sigma_r) + eps_r
    sat_r = sigma_r / den if den > 0.0 else 0.0
    u_sr = -sat_r * (k_r + b_term)

    # At most one constraint can be active: sigma_c1 > 0 means y_dot > eta_c1 > 0, sigma_c2 > 0
    # means y_dot < -eta_c2 < 0.
    if sigma_c1 > 0.0:
        s = 1.0
        sigma_c = sigma_c1
        eta_dot = eta_upper_dot
        mode = MODE_C1
    elif sigma_c2 > 0.0:
        s = -1.0
        sigma_c = sigma_c2
        eta_dot = eta_lower_dot
        mode = MODE_C2
    else:
        return u_sr, MODE_TRACKING, sigma_r, sigma_c1, sigma_c2

    sat_c = sigma_c / (sigma_c + eps_c)  # sigma_c > 0, so |sigma_c| = sigma_c
    # eq. (36), typo (c) resolved: u_s,r in place of u_r.
    p_s = k_c0 + sat_c * s * u_sr
    # eq. (30): q = -eta_dot sgn(sigma_c) = -eta_dot, branch test with the exact sign.
    if eta_dot <= 0.0:  # q >= 0: Gamma_m
        gamma_q = gamma_m
        abs_eta_dot = -eta_dot
    else:
        gamma_q = gamma_M
        abs_eta_dot = eta_dot
    prod = eta_dot * sigma_c
    den = (prod if prod >= 0.0 else -prod) + eps_q
    q_s = prod / den if den > 0.0 else 0.0  # eq. (35)
    # eq. (34), typo (b) resolved: minus sign and Gamma_M in the q < 0 branch.
    k_s = p_s - q_s * abs_eta_dot / gamma_q
    u = u_sr - s * k_s * sat_c  # eq. (33)
    return u, mode, sigma_r, sigma_c1, sigma_c2


def control_law_detail(
    y: float,
    y_dot: float,
    w: float,
    eta_upper: float,
    eta_lower: float,
    eta_upper_dot: float,
    eta_lower_dot: float,
    params: SmcParams,
) -> LawOutput:
    """Algorithm 1 for one channel, returning the input, the active mode and the sliding variables
    as a :class:`LawOutput` (arguments and units as in :func:`law_step`)."""
    return LawOutput(*law_step(y, y_dot, w, eta_upper, eta_lower, eta_upper_dot, eta_lower_dot, params))


def control_law(
    y: float,
    y_dot: float,
    w: float,
    eta_upper: float,
    eta_lower: float,
    eta_upper_dot: float,
    eta_lower_dot: float,
    params: SmcParams,
) -> float:
    """Algorithm 1 for one channel: the input ``u`` (see :func:`control_law_detail`)."""
    return law_step(y, y_dot, w, eta_upper, eta_lower, eta_upper_dot, eta_lower_dot, params)[0]
