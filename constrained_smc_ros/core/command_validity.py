"""How long a torque command may act before some joint's velocity could reach its bound.

A free-running drive applies a command until the next one acts.  If the next one is late (a
descheduled controller, a stalled network), the command keeps acting past the period it was
computed for.  Algorithm 1's sampled guarantee needs the velocity change over one hold, about
``k T``, to stay inside the margin ``l - eta`` (eq. 66): a law that accelerates at ``k_r`` just
below its manifold and is held two periods instead of one crosses ``l`` when ``2 k_r T`` exceeds
the margin (the paper's ``k_r`` of about 47 rad/s^2 gives 0.094 rad/s over 2 ms, against a 0.07
rad/s margin).  So each command carries a validity (``docs/timing.md``), and the drive brakes
when it is over.  This module computes the part of that validity the bound itself allows.

Model over the hold, per joint ``j``.  The hold counts from the earliest instant the command can
act (its send + the least actuation delay), and starts from the nearer of two velocities to each
bound: the sampled one and the predicted one (the state at the instant the law's prediction is
for), so that the old command's action until the new one takes effect is covered whichever way
it goes.  Not covered: a drive that braked meanwhile (its previous command expired) takes the
velocity from the sampled one toward zero, which the predictor does not know of
(docs/studies/delay_compensation.md has the measurements of this rule and its alternatives):

* under computed torque (eq. 62) the joint accelerates at ``nu_j + d_j`` with ``|d_j| <= Psi_j``
  (the channel's disturbance bound ``psi_max``, which covers the model error of a held torque
  over a few milliseconds too);
* the predicted state is itself off by up to ``Psi_j H`` (the prediction's drift over the
  horizon ``H``, ``docs/theory.md``);
* the bounds move at their rates: ``l_c1(t) = l_c1 + ldot_c1 t``, ``l_c2(t) = l_c2 + ldot_c2 t``.

Then ``v_j(t) < l_c1(t)`` for ``t < (l_c1 - v_j - Psi_j H) / (nu_j + Psi_j - ldot_c1)`` when that
closing rate is positive (never reached otherwise), and likewise ``-v_j(t) < l_c2(t)`` with the
rate ``-nu_j + Psi_j - ldot_c2``.  The hold is the smallest of these times over the joints and
both bounds, at most ``cap_s``, at least 0.  While the law tracks below its manifold the
headroom is at least the margin, so the hold is at least ``margin / (k_r + Psi + eta_dot_max)``:
1.3 ms at the paper's gains, more than one 1 ms period, and a command that arrives on time is
not cut.

No ROS and no I/O in this module.  Units: rad/s, rad/s^2, s.
"""

from __future__ import annotations

from typing import Optional, Sequence


def command_hold_s(
    velocity: Sequence[float],
    nu: Sequence[float],
    upper: Sequence[float],
    lower: Sequence[float],
    upper_dot: Sequence[float],
    lower_dot: Sequence[float],
    psi: Sequence[float],
    horizon_s: float,
    cap_s: float,
    velocity_alt: Optional[Sequence[float]] = None,
) -> float:
    """The longest time (s, in ``[0, cap_s]``) a command may act past the instant it was computed
    for while no joint's velocity can reach its bound (module docstring).

    Args:
        velocity: the joint velocities the law used, rad/s.
        nu: the virtual inputs (commanded accelerations under eq. 62), rad/s^2.
        upper, lower: the bound magnitudes ``l_c1``, ``l_c2`` per joint, rad/s.
        upper_dot, lower_dot: their time derivatives, rad/s^2.
        psi: the disturbance bound ``Psi_M`` per joint, rad/s^2 (>= 0).
        horizon_s: the prediction horizon behind ``velocity``, s (0: the sampled state).
        cap_s: the longest hold allowed whatever the headroom, s.
        velocity_alt: another velocity the joints may have at the hold's start (rad/s): each
            bound's headroom is then taken from the nearer of the two.
    """
    hold = cap_s
    alt = velocity if velocity_alt is None else velocity_alt
    for v, w, a, lu, ll, du, dl, p in zip(velocity, alt, nu, upper, lower, upper_dot, lower_dot, psi):
        slack = p * horizon_s
        rate = a + p - du  # how fast v closes on +l_c1
        if rate > 0.0:
            t = (lu - (v if v > w else w) - slack) / rate
            if t < hold:
                hold = t
        rate = p - a - dl  # how fast -v closes on l_c2
        if rate > 0.0:
            t = (ll + (v if v < w else w) - slack) / rate
            if t < hold:
                hold = t
    return hold if hold > 0.0 else 0.0
