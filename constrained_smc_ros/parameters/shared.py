"""Parameter sets shared by the nodes: names, defaults, and conversion to core objects.

Kept free of rclpy so that it can be unit-tested; the nodes declare these names with these
defaults and hand the values back here for checking.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from constrained_smc_ros.core.checks import per_joint_values
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S
from constrained_smc_ros.core.robustness import Uncertainty
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams

#: Algorithm 1 parameters (Section IV values) and the boundary layers of docs/studies/eps_sweep.md.
SMC_DEFAULTS: Dict[str, float] = {
    "mu_r": 3.0,
    "mu_c": 2.0,
    "psi_max": 1.0,
    "gamma_min": 0.2,
    "gamma_max": 2.0,
    "eta_dot_max": 6.0,
    "eta_min": 0.1,
    "mu_a": 0.01,
    "a0": 0.0,  # 0 = etadot_M / eta_m + mu_a (eq. 15)
    **DEFAULT_EPS,
}

SMC_DESCRIPTIONS: Dict[str, str] = {
    "mu_r": "reaching rate of the tracking manifold, eq. (17), > 0",
    "mu_c": "reaching rate of the constraint manifolds, eq. (23), > 0",
    "psi_max": "Psi_M: bound of the unknown drift |Psi| (rad/s^2), eq. (8), >= 0",
    "gamma_min": "Gamma_m: lower bound of the input gain, eq. (8), > 0",
    "gamma_max": "Gamma_M: upper bound of the input gain, eq. (8), >= gamma_min",
    "eta_dot_max": "etadot_M: bound of |d eta/dt| (rad/s^2), eq. (11), > 0",
    "eta_min": "eta_m: lower bound of eta (rad/s), eq. (12), > 0",
    "mu_a": "margin of a0 (1/s), eq. (15), > 0",
    "a0": "slope of the tracking manifold (1/s), eq. (13); 0 = eta_dot_max/eta_min + mu_a",
    "eps_r": "boundary layer of sgn(sigma_r), eq. (32), >= 0",
    "eps_b": "boundary layer of sgn(y_dot sigma_r), eq. (32), >= 0",
    "eps_c": "boundary layer of sgn(sigma_c), eq. (33), >= 0",
    "eps_q": "boundary layer of sgn(eta_dot sigma_c), eq. (35), >= 0",
}

MODEL_DEFAULTS: Dict[str, float] = {
    name: getattr(TwoLinkParams(), name) for name in ("b1", "b2", "b3", "b4", "b5", "c1", "g1", "g2", "d1", "d2")
}

#: what TwoLinkParams accepts for each ``model.*`` value (docs/parameters.md)
MODEL_RULES: Dict[str, str] = {
    name: ("> 0" if name in ("b1", "b5", "d1", "d2") else "finite")
    + ("; B(q) positive definite (eq. 68)" if name in ("b1", "b2", "b3", "b4", "b5") else "")
    for name in MODEL_DEFAULTS
}


def smc_from_values(values: Mapping[str, Any]) -> SmcParams:
    """Build :class:`SmcParams` from parameter values; ``ValueError`` names the bad one."""
    kwargs = {}
    for name in SMC_DEFAULTS:
        v = values[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{name} must be a number, got {v!r}")
        kwargs[name] = float(v)
    a0 = kwargs.pop("a0")
    if not math.isfinite(a0) or a0 < 0.0:
        raise ValueError(f"a0 must be 0 (automatic) or >= eta_dot_max/eta_min + mu_a, got {a0!r}")
    return SmcParams(a0=None if a0 == 0.0 else a0, **kwargs)


def model_from_values(values: Mapping[str, Any]) -> TwoLinkParams:
    """Build :class:`TwoLinkParams` from ``model.*`` parameter values."""
    return TwoLinkParams(**{name: float(values[name]) for name in MODEL_DEFAULTS})


#: Defaults of the controller's arm parameters (the node declares these; the offline arm run starts
#: from them): rad/s, kg m^2, Hz, N m, N m s/rad, kg.
ARM_DEFAULTS: Dict[str, Any] = {
    "bound_margin": PAPER_MARGIN_RAD_S,
    "max_velocity": [math.pi],
    "armature": [0.0],
    "compensate_urdf_friction": True,
    "payload_link": "",
    "rate_hz": 1000.0,
    "effort_limits": [0.0],
    "uncertainty.derive": False,
    "uncertainty.mass_error": 0.1,
    "uncertainty.joint_friction_nm": [0.1],
    "uncertainty.joint_damping_nm_s": [0.1],
    "uncertainty.payload_kg": 0.0,
    "uncertainty.payload_link": "",
    "uncertainty.samples": 256,
    "robustness_check": "refuse",
}


def uncertainty_from_values(values: Mapping[str, Any], n: int) -> Uncertainty:
    """The ``uncertainty.*`` parameters as an :class:`~constrained_smc_ros.core.robustness.Uncertainty`."""
    try:
        return Uncertainty(
            mass_error=float(values["uncertainty.mass_error"]),
            joint_friction_nm=per_joint_values("uncertainty.joint_friction_nm",
                                               values["uncertainty.joint_friction_nm"], n, strict=False),
            joint_damping_nm_s=per_joint_values("uncertainty.joint_damping_nm_s",
                                                values["uncertainty.joint_damping_nm_s"], n, strict=False),
            payload_kg=float(values["uncertainty.payload_kg"]),
            payload_link=str(values["uncertainty.payload_link"]) or None)
    except ValueError as exc:
        if str(exc).startswith("parameter '"):
            raise
        raise ValueError(f"parameter 'uncertainty.{str(exc).split()[0]}': {exc}") from None


def velocity_ceiling(max_velocity: Sequence[float], model: Optional[RobotModel]) -> Tuple[List[float], List[str]]:
    """Per joint: ``min(max_velocity_j, the model's velocity limit_j)`` (rad/s) and which one it is
    (``max_velocity`` or ``urdf_limit``)."""
    limits = model.velocity_limits if model is not None else (math.inf,) * len(max_velocity)
    return ([min(a, b) for a, b in zip(max_velocity, limits)],
            ["urdf_limit" if b < a else "max_velocity" for a, b in zip(max_velocity, limits)])


def effort_saturation(effort_limits: Any, model: RobotModel) -> Optional[List[float]]:
    """The torque saturation (N m per joint) of the ``effort_limits`` parameter: ``"urdf"`` gives the
    model's limits, numbers all > 0 give themselves, all 0 gives ``None`` (none)."""
    if effort_limits == "urdf":
        return list(model.effort_limits)
    values = list(effort_limits)
    return values if all(x > 0.0 for x in values) else None
