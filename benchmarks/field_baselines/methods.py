"""The methods compared, by name: each builds its controller for a rig and a case.

* ``smc``: this controller as it ships (the rig's :class:`ConstrainedController`, built as the node
  builds it), with its delay compensation in the delayed case;
* ``ruckig_ct``: :class:`.ruckig_ct.RuckigComputedTorque` (acceleration rule over the start and the
  waypoints);
* ``cbf_qp``: :class:`.cbf_qp.CbfQpFilter`;
* ``soft_limiter``: :class:`.limiters.LimitedSetpointController` with ``k_velocity_j = E_j / b``;
* ``saturation_limiter``: :class:`.limiters.LimitedSetpointController` without ``k_velocity``.
"""

from __future__ import annotations

from typing import Callable, Dict, List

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
    """``k_velocity_j = E_j / b`` (N m s/rad), ``b`` the funnel's floor (rad/s)."""
    b = funnel_floor_rad_s(rig)
    return [e / b for e in rig.effort_limits]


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
