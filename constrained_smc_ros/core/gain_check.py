"""Start-up check of the gains against the two ceilings of a sampled, torque-limited controller.

:func:`check_gains` compares the input over one period ``k_r T`` (eq. 20) with the margin
``l - eta`` (eq. 66), and the estimated peak torque with the effort limits.
:func:`gains_for_model` is what the controller node and the offline runs do at start-up: derive
the channel bounds (:mod:`constrained_smc_ros.core.robustness`) if asked, then check.

Units: rad, rad/s, rad/s^2, N m, N m s/rad, s.  Plain Python and numpy; no ROS.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from constrained_smc_ros.core.checks import per_joint
from constrained_smc_ros.core.robustness import (
    NominalTerms,
    PerJoint,
    Uncertainty,
    derive_channel_bounds,
    k_r_eq20,
    known_friction,
    matching_terms,
    velocity_box,
)
from constrained_smc_ros.core.smc import SmcParams
from constrained_smc_ros.models import RobotModel

#: ``k_r T / margin`` above which :func:`check_gains` reports "error" and "warn".
KT_ERROR_RATIO = 1.0
KT_WARN_RATIO = 0.75


@dataclass(frozen=True)
class GainCheck:
    """Result of the start-up check for one joint.

    Attributes:
        joint: the joint's name.
        k_r: rad/s^2, eq. (20).
        k_period_over_margin: ``k_r T / margin_j``: the input over one period against ``l - eta``.
        peak_torque_nm: estimate of the largest commanded ``|tau_j|`` over the samples, N m.
        effort_limit_nm: N m; ``inf`` = none.
        level: ``"ok"``, ``"warn"`` or ``"error"``.
        message: one line a user can act on (``""`` if ok).
    """

    joint: str
    k_r: float
    k_period_over_margin: float
    peak_torque_nm: float
    effort_limit_nm: float
    level: str
    message: str


def peak_torques(model: RobotModel, nu_max: Sequence[float], velocity_limits: Sequence[float],
                 samples: Sequence[Sequence[float]], terms: Optional[NominalTerms] = None) -> List[float]:
    """Estimate of the largest commanded ``|tau_j|``, N m: the largest over the samples of
    ``|g_j| + sum_k |M^_jk| nu_max_k + max |C qdot|_j + D_j v_j + F_j`` (the friction the model
    compensates), the velocity over the box ``|qdot_i| <= v_i``."""
    n = model.nv
    v = velocity_box(model, velocity_limits)
    t = matching_terms(model, velocity_limits, samples, terms)
    nu = np.array(per_joint("nu_max", list(nu_max), n), dtype=float)
    known_d, known_f, compensated = known_friction(model)
    friction = (known_d * v + known_f) if compensated else np.zeros(n)
    peak = np.max(t.gravity + np.abs(t.mass) @ nu + t.coriolis, axis=0) + friction
    return [float(x) for x in peak]


def check_gains(model: RobotModel, params: "SmcParams | Sequence[SmcParams]", margin_rad_s: PerJoint,
                period_s: float, velocity_limits: Sequence[float], samples: Sequence[Sequence[float]],
                effort_limits: Optional[Sequence[float]] = None,
                terms: Optional[NominalTerms] = None) -> List[GainCheck]:
    """Start-up check of the gains: ``k_r T`` under the margin ``l - eta`` ("error" above 1, "warn"
    above 0.75) and the estimated peak torque (:func:`peak_torques`, ``nu_max = k_r``) inside the
    effort limits ("warn": the controller saturates there and the guarantee holds only while the
    demand stays inside).

    Args:
        model: the nominal model.
        params: one ``SmcParams`` or one per joint.
        margin_rad_s: ``l - eta`` of eq. (66), rad/s: one value or one per joint.
        period_s: the control period ``T``, s.
        velocity_limits: rad/s per joint (finite).
        samples: configurations (rad).
        effort_limits: N m per joint (``inf`` = none); default ``model.effort_limits``.
        terms: :func:`nominal_terms` of the same velocity limits and samples (computed when ``None``).
    """
    n = model.nv
    plist = per_joint("params", params, n)
    margins = [float(m) for m in per_joint("margin_rad_s", margin_rad_s, n)]
    if not all(math.isfinite(m) and m > 0.0 for m in margins):
        raise ValueError(f"margin_rad_s must be > 0, got {margin_rad_s!r}")
    if not (isinstance(period_s, (int, float)) and math.isfinite(period_s) and period_s > 0.0):
        raise ValueError(f"period_s must be > 0, got {period_s!r}")
    limits = [float(x) for x in (model.effort_limits if effort_limits is None
                                 else per_joint("effort_limits", list(effort_limits), n))]
    k_r = [p.k_r for p in plist]
    peaks = peak_torques(model, k_r, velocity_limits, samples, terms)
    out = []
    for j, name in enumerate(model.joint_names):
        p, m, kr = plist[j], margins[j], k_r[j]
        ratio = kr * period_s / m
        notes = []
        level = "ok"
        if ratio > KT_WARN_RATIO:
            level = "error" if ratio > KT_ERROR_RATIO else "warn"
            verdict = ("the sampled law cannot hold the bound" if level == "error" else
                       f"above {KT_WARN_RATIO:g} of it, little room for a late sample")
            floor = k_r_eq20(np.zeros(1), np.array([p.gamma_min]), [p])[0]
            rate_hz = kr / (KT_WARN_RATIO * m)
            target = KT_WARN_RATIO * m / period_s
            notes.append(
                f"k_r T = {kr:.1f} rad/s^2 x {period_s * 1e3:g} ms = {kr * period_s:.4f} rad/s is {ratio:.2f} x "
                f"the margin l - eta = {m:.4f} rad/s ({verdict}): raise the rate to >= {rate_hz:.0f} Hz, "
                f"widen the margin to >= {kr * period_s / KT_WARN_RATIO:.4f} rad/s, or lower k_r below "
                f"{target:.1f} rad/s^2 (now psi_max {p.psi_max:.3g} rad/s^2, gamma_min {p.gamma_min:.3g}, "
                f"eta_dot_max {p.eta_dot_max:g} rad/s^2; psi_max 0 would give {floor:.1f}): lower the stated "
                "uncertainty, add the drive's armature, or narrow the velocity bounds")
        if peaks[j] > limits[j]:
            level = "error" if level == "error" else "warn"
            notes.append(
                f"estimated peak torque {peaks[j]:.1f} N m exceeds the effort limit {limits[j]:g} N m: the "
                "controller saturates there and the guarantee holds only while the demand stays inside; "
                "lower k_r (the stated uncertainty, eta_dot_max) or narrow the velocity bounds")
        message = f"{name}: " + "; ".join(notes) if notes else ""
        out.append(GainCheck(name, kr, ratio, peaks[j], limits[j], level, message))
    return out


def gains_for_model(model: RobotModel, params: Sequence[SmcParams], unc: Uncertainty, derive: bool,
                    margin_rad_s: PerJoint, period_s: float, velocity_limits: Sequence[float],
                    samples: Sequence[Sequence[float]], terms: Optional[NominalTerms] = None,
                    effort_limits: Optional[Sequence[float]] = None,
                    keep: Sequence[Tuple[int, str]] = (), check: str = "refuse"
                    ) -> Tuple[List[SmcParams], List[GainCheck]]:
    """What the controller node and the offline runs do at start-up, in one place.

    With ``derive``, each joint's ``psi_max``, ``gamma_min``, ``gamma_max`` come from
    :func:`derive_channel_bounds` (except the ``(joint index, field)`` pairs in ``keep``, which
    the user set); then :func:`check_gains` runs unless ``check == "off"``.

    Raises:
        ValueError: ``check == "refuse"`` and a joint's check is an error (the messages, joined).
    """
    smc = list(params)
    if derive:
        bounds = derive_channel_bounds(model, unc, velocity_limits, samples, base=smc, terms=terms)
        kept = set(keep)
        for j, b in enumerate(bounds):
            changes = {k: getattr(b, k) for k in ("psi_max", "gamma_min", "gamma_max") if (j, k) not in kept}
            smc[j] = dataclasses.replace(smc[j], **changes)
    if check not in ("refuse", "warn", "off"):
        raise ValueError(f"check must be refuse, warn or off, got {check!r}")
    checks = [] if check == "off" else check_gains(model, smc, margin_rad_s, period_s, velocity_limits, samples,
                                                    effort_limits=effort_limits, terms=terms)
    errors = [c.message for c in checks if c.level == "error"]
    if errors and check == "refuse":
        raise ValueError("robustness check (robustness_check: refuse): " + " | ".join(errors))
    return smc, checks
