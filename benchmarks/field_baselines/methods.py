"""The methods compared, by name: each builds its controller for a rig and a case.

* ``smc``: this controller as it ships (the rig's :class:`ConstrainedController`, built as the node
  builds it), with its delay compensation in the delayed case;
* ``ruckig_ct``: :class:`.ruckig_ct.RuckigComputedTorque` (acceleration rule over the start and the
  waypoints);
* ``cbf_qp``: :class:`.cbf_qp.CbfQpFilter`;
* ``soft_limiter``: :class:`.limiters.LimitedSetpointController` with the ``k_velocity`` of
  :func:`soft_k_velocity`;
* ``saturation_limiter``: :class:`.limiters.LimitedSetpointController` without ``k_velocity``.
"""

from __future__ import annotations

from typing import Callable, Dict, List

import numpy as np

from benchmarks.field_baselines.cases import Case, Rig, funnel_floor_rad_s
from benchmarks.field_baselines.cbf_qp import CbfQpFilter
from benchmarks.field_baselines.limiters import LimitedSetpointController
from benchmarks.field_baselines.ruckig_ct import RuckigComputedTorque, acceleration_limits


def _smc(rig: Rig, case: Case) -> object:
    return rig.smc


def _ruckig(rig: Rig, case: Case) -> object:
    acc = acceleration_limits(rig.model, rig.waypoints_q, rig.effort_limits)
    return RuckigComputedTorque(rig.model, rig.period_s, rig.effort_limits, acc)


def _cbf(rig: Rig, case: Case) -> object:
    return CbfQpFilter(rig.model, rig.effort_limits)


def soft_k_velocity(rig: Rig) -> List[float]:
    """``k_velocity_j = min(E_j / b, m_j / period)`` (N m s/rad): the full effort until the velocity is
    within ``b`` (the funnel's floor, rad/s) of the bound, but no more than the deadbeat gain of the
    sampled loop.  ``m_j = min_q 1 / (M(q)^-1)_jj`` is joint ``j``'s inertia with the other joints free
    (kg m^2, over the start and the waypoints): ``k period / m_j = 1`` removes an excess velocity in one
    period on the nominal model; above 2 the band itself oscillates."""
    b = funnel_floor_rad_s(rig)
    inertia = [float("inf")] * rig.n
    for q in rig.waypoints_q:
        minv = np.linalg.inv(np.asarray(rig.model.mass_matrix(q)))
        inertia = [min(m, 1.0 / minv[j, j]) for j, m in enumerate(inertia)]
    return [float(min(e / b, m / rig.period_s)) for e, m in zip(rig.effort_limits, inertia)]


def _soft(rig: Rig, case: Case) -> object:
    return LimitedSetpointController(rig.model, rig.effort_limits, soft_k_velocity(rig))


def _saturation(rig: Rig, case: Case) -> object:
    return LimitedSetpointController(rig.model, rig.effort_limits, None)


METHODS: Dict[str, Callable[[Rig, Case], object]] = {
    "smc": _smc,
    "ruckig_ct": _ruckig,
    "cbf_qp": _cbf,
    "soft_limiter": _soft,
    "saturation_limiter": _saturation,
}
#: the methods that predict over an actuation delay
PREDICTS = frozenset({"smc"})
