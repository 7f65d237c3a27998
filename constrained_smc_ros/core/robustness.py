"""Robustness a user can state: channel bounds (eq. 8) from uncertainty in the user's units.

Under computed torque (eq. 62, general form) with the nominal ``M^``, ``C^``, ``g^`` and the
friction the model knows, each joint is a channel ``qdd_j = Psi_j + Gamma_jj nu_j`` of Algorithm 1.
:func:`derive_channel_bounds` turns a stated :class:`Uncertainty` (a relative error of the link
masses and inertias, an unknown Coulomb and viscous friction per joint in N m and N m s/rad, an
unannounced payload in kg) into per-joint ``Psi_M``, ``Gamma_m``, ``Gamma_M``, maximised over
sampled configurations and the whole velocity box.  The start-up check of the resulting gains is
:mod:`constrained_smc_ros.core.gain_check`.  The derivation is in ``docs/theory.md`` ("Robustness
a user can state"), and the limits of the preset arms in ``docs/robustness.md``.

Units: rad, rad/s, rad/s^2, N m, N m s/rad, kg, kg m^2, s.  Plain Python and numpy; no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np

from constrained_smc_ros.core.checks import non_negative, per_joint
from constrained_smc_ros.core.paper import GRAVITY_M_S2
from constrained_smc_ros.core.smc import SmcParams
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.models.two_link import TwoLinkModel

_SQRT2 = math.sqrt(2.0)
_FIXED_POINT_ITERATIONS = 200
_FIXED_POINT_RTOL = 1e-9

PerJoint = Union[float, Sequence[float]]


@dataclass(frozen=True)
class Uncertainty:
    """What the user states, in their own units (all >= 0).

    Attributes:
        mass_error: ``eps``, the bound of the relative error ``delta`` of the links' masses and
            inertias (0.1 = 10 %), ``< 1``.  One ``delta`` scales every link (the MuJoCo plant's
            mass scale); the joints' armature is taken as known exactly.
        joint_friction_nm: Coulomb friction the model does not know, N m: one value or one per joint.
        joint_damping_nm_s: viscous friction the model does not know, N m s/rad: one value or one per joint.
        payload_kg: an unannounced mass the tool may carry, kg (its weight; its inertia is not included).
        payload_link: where it hangs; ``None`` is the model's tool end
            (``RobotModel.payload_jacobian(q, None)``).
    """

    mass_error: float = 0.1
    joint_friction_nm: PerJoint = 0.1
    joint_damping_nm_s: PerJoint = 0.1
    payload_kg: float = 0.0
    payload_link: Optional[str] = None

    def __post_init__(self) -> None:
        eps = non_negative("mass_error", self.mass_error)
        if eps >= 1.0:
            raise ValueError(f"mass_error must be < 1 (a relative error), got {self.mass_error!r}")
        for name in ("joint_friction_nm", "joint_damping_nm_s"):
            value = getattr(self, name)
            values = value if isinstance(value, (list, tuple)) else (value,)
            if not values:
                raise ValueError(f"{name} must be one value or one per joint, got {value!r}")
            for v in values:
                non_negative(name, v)
        non_negative("payload_kg", self.payload_kg)
        if self.payload_link is not None and not (isinstance(self.payload_link, str) and self.payload_link):
            raise ValueError(f"payload_link must be a link name or None, got {self.payload_link!r}")


@dataclass(frozen=True)
class ChannelBounds:
    """Eq. (8) for one joint's channel ``qdd_j = Psi_j + Gamma_j nu_j``.

    Attributes:
        psi_max: ``Psi_M``, rad/s^2.
        gamma_min: ``Gamma_m`` (dimensionless).
        gamma_max: ``Gamma_M`` (dimensionless).
    """

    psi_max: float
    gamma_min: float
    gamma_max: float


# -- sampling ------------------------------------------------------------------------------------

def sample_configurations(model: RobotModel, n: int = 64, seed: int = 0,
                          include: Sequence[Sequence[float]] = ()) -> List[List[float]]:
    """``n`` configurations drawn uniformly inside the model's position limits (rad; joints
    without limits: ``[-pi, pi]``), then the configurations of ``include``.

    Raises:
        ValueError: ``n < 0``, or an included configuration of the wrong length or not finite.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"n must be an integer >= 0, got {n!r}")
    nv = model.nv
    lo = np.array(model.position_lower, dtype=float)
    up = np.array(model.position_upper, dtype=float)
    bounded = np.isfinite(lo) & np.isfinite(up)
    lo = np.where(bounded, lo, -math.pi)
    up = np.where(bounded, up, math.pi)
    rng = np.random.default_rng(seed)
    out = [list(map(float, lo + (up - lo) * rng.random(nv))) for _ in range(n)]
    for k, q in enumerate(include):
        values = [float(v) for v in q]
        if len(values) != nv or not all(math.isfinite(v) for v in values):
            raise ValueError(f"include[{k}] must be {nv} finite positions (rad), got {list(q)!r}")
        out.append(values)
    return out


# -- what the nominal model gives at one configuration -------------------------------------------

def velocity_box(model: RobotModel, velocity_limits: Sequence[float]) -> np.ndarray:
    """The velocity limits as a per-joint array, rad/s; ``ValueError`` unless finite and >= 0."""
    v = np.array(per_joint("velocity_limits", list(velocity_limits), model.nv), dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v < 0.0):
        raise ValueError("velocity_limits must be finite and >= 0 (rad/s) for every joint: the Coriolis "
                         f"and damping terms grow with speed, got {list(velocity_limits)!r}")
    return v


def _armature(model: RobotModel) -> np.ndarray:
    """The armature the model adds to ``M`` (kg m^2); the two-link model lumps it into Table II: 0."""
    return np.array(getattr(model, "armature", (0.0,) * model.nv), dtype=float)


def known_friction(model: RobotModel) -> Tuple[np.ndarray, np.ndarray, bool]:
    """``(damping N m s/rad, Coulomb N m, compensated)`` of the model's description (URDF)."""
    n = model.nv
    damping = np.array(getattr(model, "damping", (0.0,) * n), dtype=float)
    coulomb = np.array(getattr(model, "friction", (0.0,) * n), dtype=float)
    return damping, coulomb, bool(getattr(model, "compensate_friction", False))


def _gravity_vector(model: RobotModel) -> Optional[np.ndarray]:
    """The model's gravity, m/s^2 (world frame), or ``None`` when the model does not say it."""
    pin_model = getattr(model, "model", None)
    grav = getattr(pin_model, "gravity", None)
    if grav is not None:
        return np.array(grav.linear, dtype=float)
    if isinstance(model, TwoLinkModel):
        return np.array((0.0, -GRAVITY_M_S2, 0.0))  # eq. (70): gravity along -y
    return None


def coriolis_bound(model: RobotModel, q: Sequence[float], velocity_limits: Sequence[float]) -> np.ndarray:
    """``max |C(q, qdot) qdot|_j`` over the whole box ``|qdot_i| <= v_i``, N m (a bound, per joint).

    ``C qdot`` is a quadratic form in ``qdot``; with ``c(x) = (tau(x) + tau(-x)) / 2 - tau(0)``
    (``tau(x)`` = computed torque at ``qdot = x``, ``nu = 0``: the odd friction terms cancel) its
    coefficients are ``A_i = c(v_i e_i)`` and ``B_ik = c(v_i e_i + v_k e_k) - A_i - A_k``, and
    ``|C qdot| <= sum_i |A_i| + sum_{i<k} |B_ik|`` for every ``qdot`` in the box.
    """
    n = model.nv
    v = velocity_box(model, velocity_limits)
    qv = list(q)
    zero = [0.0] * n
    tau0 = np.array(model.computed_torque(qv, zero, zero))

    def c(x: np.ndarray) -> np.ndarray:
        plus = np.array(model.computed_torque(qv, list(x), zero))
        minus = np.array(model.computed_torque(qv, list(-x), zero))
        return 0.5 * (plus + minus) - tau0

    basis = [v[i] * np.eye(n)[i] for i in range(n)]
    diag = [c(b) for b in basis]
    total = np.sum(np.abs(diag), axis=0)
    for i in range(n):
        for k in range(i + 1, n):
            total = total + np.abs(c(basis[i] + basis[k]) - diag[i] - diag[k])
    return total


@dataclass(frozen=True)
class NominalTerms:
    """What the nominal model gives at the samples, stacked (first axis: the sample), computed once
    by :func:`nominal_terms` and shared by :func:`derive_channel_bounds` and
    :func:`~constrained_smc_ros.core.gain_check.check_gains`.

    Attributes:
        velocity_limits: rad/s per joint, the box the Coriolis bound covers.
        payload_link: the link of ``payload_arm`` (``None``: the tool end).
        mass: ``M^(q)``, kg m^2, shape ``(S, n, n)``.
        link_share: ``l_j = (M^ - A)_jj / M^_jj`` in ``[0, 1]`` (``A``: the armature), ``(S, n)``.
        inv_abs: ``|M^(q)^-1|`` elementwise, 1/(kg m^2), ``(S, n, n)``.
        neumann: ``P = |I - M^-1 A|`` elementwise, ``(S, n, n)``.
        gravity: ``|g^(q)|``, N m, ``(S, n)``.
        coriolis: ``max |C^(q, qdot) qdot|`` over the velocity box (:func:`coriolis_bound`), N m, ``(S, n)``.
        payload_arm: ``|J(q)^T u_g|``, m: joint torque per newton of weight at the payload link,
            ``(S, n)``; ``None`` if the model has no payload Jacobian.
    """

    velocity_limits: Tuple[float, ...]
    payload_link: Optional[str]
    mass: np.ndarray
    link_share: np.ndarray
    inv_abs: np.ndarray
    neumann: np.ndarray
    gravity: np.ndarray
    coriolis: np.ndarray
    payload_arm: Optional[np.ndarray]


def nominal_terms(model: RobotModel, velocity_limits: Sequence[float], samples: Sequence[Sequence[float]],
                  payload_link: Optional[str] = None) -> NominalTerms:
    """The nominal quantities of :class:`NominalTerms` at every sample (configurations in rad)."""
    n = model.nv
    v = velocity_box(model, velocity_limits)
    if not samples:
        raise ValueError("samples must hold at least one configuration")
    a = _armature(model)
    grav = _gravity_vector(model)
    mass, gravity, coriolis, arms = [], [], [], []
    has_arm = True
    for q in samples:
        q = [float(x) for x in q]
        if len(q) != n or not all(math.isfinite(x) for x in q):
            raise ValueError(f"every sample must hold {n} finite positions (rad), got {q!r}")
        mass.append(np.array(model.mass_matrix(q), dtype=float))
        gravity.append(np.abs(np.array(model.gravity(q), dtype=float)))
        coriolis.append(coriolis_bound(model, q, v))
        if has_arm:
            try:
                jac = np.array(model.payload_jacobian(q, payload_link), dtype=float)
            except NotImplementedError:
                has_arm = False
                continue
            if grav is not None and np.linalg.norm(grav) > 0.0:
                arms.append(np.abs(grav @ jac) / np.linalg.norm(grav))
            else:  # a weight of unknown direction: the column norms
                arms.append(np.linalg.norm(jac, axis=0))
    mass_arr = np.array(mass)
    inv = np.linalg.inv(mass_arr)
    diag = np.diagonal(mass_arr, axis1=1, axis2=2)
    return NominalTerms(
        velocity_limits=tuple(float(x) for x in v), payload_link=payload_link, mass=mass_arr,
        link_share=np.clip(1.0 - a[None, :] / diag, 0.0, 1.0), inv_abs=np.abs(inv),
        neumann=np.abs(np.eye(n)[None, :, :] - inv * a[None, None, :]), gravity=np.array(gravity),
        coriolis=np.array(coriolis), payload_arm=np.array(arms) if has_arm else None)


def matching_terms(model: RobotModel, velocity_limits: Sequence[float], samples: Sequence[Sequence[float]],
                    terms: Optional[NominalTerms], payload_link: Optional[str] = None,
                    check_link: bool = False) -> NominalTerms:
    """``terms``, checked against the call's velocity limits and samples (and payload link when
    ``check_link``), or computed when ``None``."""
    if terms is None:
        return nominal_terms(model, velocity_limits, samples, payload_link)
    v = tuple(float(x) for x in velocity_box(model, velocity_limits))
    if (terms.velocity_limits != v or len(terms.mass) != len(samples)
            or (check_link and terms.payload_link != payload_link)):
        raise ValueError("terms were computed for other velocity limits, payload link or samples")
    return terms


def k_r_eq20(psi: np.ndarray, gamma_min: np.ndarray, params: Sequence[SmcParams]) -> np.ndarray:
    """Eq. (20) per joint with ``Psi_M = psi`` (rad/s^2) and ``Gamma_m = gamma_min``, rad/s^2."""
    return np.array([(p.mu_r + s * _SQRT2) / (g * _SQRT2) + p.eta_dot_max / g
                     for s, g, p in zip(psi, gamma_min, params)])


def derive_channel_bounds(model: RobotModel, unc: Uncertainty, velocity_limits: Sequence[float],
                          samples: Sequence[Sequence[float]], nu_max: Optional[Sequence[float]] = None,
                          base: "SmcParams | Sequence[SmcParams] | None" = None,
                          terms: Optional[NominalTerms] = None) -> List[ChannelBounds]:
    """Per-joint ``Psi_M`` and ``Gamma`` bounds of the channels ``y_ddot_j = Psi_j + Gamma_j nu_j``
    under computed torque (``docs/theory.md``, "Robustness a user can state").

    ``Gamma_j`` lies in ``[1/(1 + eps l_j), 1/(1 - eps l_j)]``, ``l_j`` the largest link share of
    ``M^_jj`` over the samples.  ``Psi_M,j`` is the largest over the samples of
    ``sum_k N_jk R_k + sum_{k != j} |Gamma_jk|_max nu_max_k``, where ``N >= |M^-1|`` for every mass
    error, ``R_k = eps (|g_k| + max |C qdot|_k) + F_k + D_k v_k + m_p g |J_k|``, and the velocity
    ranges over the whole box ``|qdot_i| <= v_i``.

    Args:
        model: the nominal model (with the armature it knows).
        unc: the stated uncertainty.
        velocity_limits: rad/s per joint (finite): the speeds the controller allows.
        samples: configurations (rad), e.g. from :func:`sample_configurations`.
        nu_max: rad/s^2 per joint, the largest ``|nu_k|`` of the other channels; default: ``k_r``
            of the resulting gains (eq. 20), found by a fixed-point iteration.
        base: the gains whose ``k_r`` the default ``nu_max`` uses (``mu_r``, ``eta_dot_max``):
            one ``SmcParams`` or one per joint; default ``SmcParams()`` (the paper's).
        terms: :func:`nominal_terms` of the same velocity limits, samples and ``unc.payload_link``
            (computed here when ``None``).

    Raises:
        ValueError: no samples, a vector of the wrong length, infinite velocity limits, a payload
            on a model without a payload Jacobian, a mass error too large for the bound of the true
            ``M^-1``, or a fixed point that does not converge (the cross-coupling grows faster than
            the gains: mass error too large).
    """
    n = model.nv
    eps = float(unc.mass_error)
    v = velocity_box(model, velocity_limits)
    t = matching_terms(model, velocity_limits, samples, terms, unc.payload_link, unc.payload_kg > 0.0)
    friction = np.array(per_joint("joint_friction_nm", unc.joint_friction_nm, n), dtype=float)
    damping = np.array(per_joint("joint_damping_nm_s", unc.joint_damping_nm_s, n), dtype=float)
    known_d, known_f, compensated = known_friction(model)
    # What the model compensates is known, up to the smooth sign of its Coulomb term (|residual|
    # <= F_known); what it does not compensate is as unknown as the stated friction.
    friction = friction + known_f
    if not compensated:
        damping = damping + known_d
    r = eps * (t.gravity + t.coriolis) + friction + damping * v  # (S, n), N m
    if unc.payload_kg > 0.0:
        if t.payload_arm is None:
            raise ValueError(f"{type(model).__name__} has no payload Jacobian: payload_kg must be 0")
        gvec = _gravity_vector(model)
        weight = unc.payload_kg * (float(np.linalg.norm(gvec)) if gvec is not None else GRAVITY_M_S2)
        r = r + weight * t.payload_arm
    gamma_min = 1.0 / (1.0 + eps * t.link_share.max(axis=0))
    gamma_max = 1.0 / (1.0 - eps * t.link_share.max(axis=0))
    if eps > 0.0:
        rho = np.abs(np.linalg.eigvals(eps * t.neumann)).max(axis=1)
        worst = int(np.argmax(rho))
        if rho[worst] >= 1.0:
            raise ValueError(
                f"mass_error {eps} is too large for this model: the bound of the true M^-1 needs "
                f"mass_error * rho(|I - M^-1 A|) < 1, and rho = {rho[worst] / eps:.3g} at sample {worst}")
    bound_inv = np.linalg.solve(np.eye(n)[None, :, :] - eps * t.neumann, t.inv_abs)  # N >= |M(delta)^-1|
    drift = np.einsum("sjk,sk->sj", bound_inv, r)  # (S, n), rad/s^2
    armature = _armature(model)
    coupling = (eps / (1.0 - eps)) * bound_inv * armature[None, None, :]  # |Gamma_jk|, j != k
    coupling[:, np.arange(n), np.arange(n)] = 0.0

    def psi_for(nu: np.ndarray) -> np.ndarray:
        return np.max(drift + coupling @ nu, axis=0)

    if nu_max is not None:
        nu = np.array(per_joint("nu_max", list(nu_max), n), dtype=float)
        if not np.all(np.isfinite(nu)) or np.any(nu < 0.0):
            raise ValueError(f"nu_max must be finite and >= 0 (rad/s^2), got {list(nu_max)!r}")
        psi = psi_for(nu)
    else:
        params = per_joint("base", SmcParams() if base is None else base, n)
        psi = np.max(drift, axis=0)
        nu = k_r_eq20(psi, gamma_min, params)
        for _ in range(_FIXED_POINT_ITERATIONS):
            psi = psi_for(nu)
            nu_next = k_r_eq20(psi, gamma_min, params)
            done = np.all(np.abs(nu_next - nu) <= _FIXED_POINT_RTOL * (1.0 + np.abs(nu)))
            nu = nu_next
            if done:
                break
        else:
            raise ValueError(
                f"the cross-coupling bound does not converge (k_r reached {nu.max():.3g} rad/s^2 after "
                f"{_FIXED_POINT_ITERATIONS} iterations): mass_error {eps} is too large for this arm's "
                "armature; lower the stated mass error or pass nu_max")
    return [ChannelBounds(float(p), float(lo), float(hi)) for p, lo, hi in zip(psi, gamma_min, gamma_max)]


def params_from_uncertainty(base: SmcParams, bounds: Sequence[ChannelBounds]) -> List[SmcParams]:
    """One ``SmcParams`` per joint: ``base`` with ``psi_max``, ``gamma_min``, ``gamma_max`` replaced
    (``a0`` and the boundary layers kept)."""
    return [SmcParams(mu_r=base.mu_r, mu_c=base.mu_c, psi_max=b.psi_max, gamma_min=b.gamma_min,
                      gamma_max=b.gamma_max, eta_dot_max=base.eta_dot_max, eta_min=base.eta_min,
                      mu_a=base.mu_a, a0=base.a0, eps_r=base.eps_r, eps_b=base.eps_b, eps_c=base.eps_c,
                      eps_q=base.eps_q) for b in bounds]
