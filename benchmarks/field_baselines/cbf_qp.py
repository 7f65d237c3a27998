"""``cbf_qp``: the nominal set-point torque filtered by a control-barrier-function QP (proxsuite).

Barriers per joint ``j``: ``h_u = l_u(t) - qdot_j >= 0`` and ``h_l = l_l(t) + qdot_j >= 0``; the filter
asks ``hdot >= -alpha h`` on the nominal model, ``qddot = M(q)^-1 (tau - b(q, qdot))``
(``b = C qdot + g``, :meth:`RobotModel.bias`), using the bounds' known rates ``l_u_dot``, ``l_l_dot``
(the funnel's derivative, eq. 61):

    -alpha h_l - l_l_dot  <=  (M^-1 (tau - b))_j  <=  alpha h_u + l_u_dot.

The QP, in the scaled torque ``x_j = tau_j / E_j`` (``E`` the effort limits, so every joint weighs
alike and the box is ``|x_j| <= 1``): ``min ||x - x_nom||^2`` subject to the 2N barrier rows through
``C = M^-1 diag(E)`` (the mass matrix couples the joints) and the box; solved every control period
by ``proxsuite.proxqp.dense.QP`` (warm-started from the previous solution).  Where barriers and box
cannot all hold, the solver's answer is clamped to the box (``infeasible`` counts those periods).

``alpha = 20 1/s``: the tracking loop's bandwidth (``sqrt(kp)`` of :mod:`.tracking`), so ``h`` may
close no faster than the PD itself settles, and ``alpha * period = 0.02`` keeps the sampled barrier
well inside its continuous-time behaviour.  The guarantee holds on the nominal model only.
"""

from __future__ import annotations

from typing import List, Sequence

import numpy as np
from proxsuite import proxqp

from benchmarks.field_baselines.tracking import setpoint_torque
from constrained_smc_ros.models.base import RobotModel

ALPHA = 20.0  # 1/s


class CbfQpFilter:
    """The set-point PD in computed torque, filtered by the CBF QP of the module docstring.

    Args:
        model: the nominal model.  effort_limits_nm: ``E`` per joint (finite).  alpha: 1/s.
    """

    def __init__(self, model: RobotModel, effort_limits_nm: Sequence[float], alpha: float = ALPHA) -> None:
        n = model.nv
        self.model = model
        self.effort = np.array([float(v) for v in effort_limits_nm])
        if not np.all(np.isfinite(self.effort)):
            raise ValueError(f"cbf_qp needs finite effort limits, got {list(effort_limits_nm)}")
        self.alpha = float(alpha)
        self.qp = proxqp.dense.QP(n, 0, n, box_constraints=True)
        self.qp.settings.eps_abs = 1e-7
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._h = np.eye(n)
        self._box = np.ones(n)
        self._initialized = False
        self.solves = 0
        self.infeasible = 0

    def step(self, q: Sequence[float], q_dot: Sequence[float], w: Sequence[float], upper: Sequence[float],
             lower: Sequence[float], upper_dot: Sequence[float], lower_dot: Sequence[float]) -> List[float]:
        model, e, a = self.model, self.effort, self.alpha
        x_nom = np.asarray(setpoint_torque(model, q, q_dot, w)) / e
        minv = np.linalg.inv(np.asarray(model.mass_matrix(q)))
        drift = minv @ np.asarray(model.bias(q, q_dot))
        v = np.asarray(q_dot, dtype=float)
        hi = a * (np.asarray(upper) - v) + np.asarray(upper_dot) + drift
        lo = -a * (np.asarray(lower) + v) - np.asarray(lower_dot) + drift
        mid = 0.5 * (hi + lo)
        lo = np.minimum(lo, mid)  # a bound falling faster than alpha (l_u + l_l): the barrier rows meet
        hi = np.maximum(hi, mid)
        c = minv * e  # M^-1 diag(E)
        qp = self.qp
        if not self._initialized:
            qp.init(self._h, -x_nom, None, None, c, lo, hi, -self._box, self._box)
            self._initialized = True
        else:
            qp.update(g=-x_nom, C=c, l=lo, u=hi)
        qp.solve()
        self.solves += 1
        x = qp.results.x
        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            self.infeasible += 1
        return [float(v) for v in np.clip(x, -1.0, 1.0) * e]
