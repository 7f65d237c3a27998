"""Bound-step study: recovery after a downward step of the velocity bound.

ROS-free closed loop of the core classes the nodes run: :class:`sim_node.plants.two_link.TwoLinkPlant`
(true plant with friction), :class:`ConstrainedController` (Algorithm 1 in computed
torque, paper parameters), :class:`BoundArbiter` (the controller node's bound merging, with the
bound published on ``velocity_bounds_override`` in the N layout, as a user would).

Procedure per step size: from WP-A, both joints are driven toward a set-point 6 rad away under
a constant bound ``l_0`` until they have ridden the constraint manifold ``eta = l_0 - margin``
for ``RIDE_S``; then the bound steps down to ``l_1``.  Measured, at plant-step resolution:

* ``t_adm``: time until ``|qdot_j| <= l_1`` (the velocity is admissible again);
* ``t_sigma``: time until ``sigma_c = qdot_j - eta_1 <= 0`` (the quantity of Theorem III.4);

compared with ``tau_f = sqrt(2) Delta / mu_c`` (proof of Theorem III.4), ``Delta = sigma_c`` right
after the step.  Reported for the slower joint.  Two laws: the exact law (all eps = 0, the
setting of Theorem III.4) and the deployed law with ``smc.DEFAULT_EPS``; with boundary layers the
velocity settles at a small positive ``sigma_c`` inside the boundary layer of ``sgn(sigma_c)``
and never reaches ``sigma_c <= 0`` (``t_sigma`` = "never", the settled offset is shown).

Run: ``.venv/bin/python benchmarks/bound_step.py [--quick] [--json FILE]`` (Markdown on stdout).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from constrained_smc_ros.core.bounds import BoundArbiter  # noqa: E402
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S, PAPER_WAYPOINTS  # noqa: E402
from constrained_smc_ros.core.sequencers import make_waypoints  # noqa: E402
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams  # noqa: E402
from constrained_smc_ros.models.two_link import TwoLinkModel  # noqa: E402
from constrained_smc_ros.models.two_link_equations import TwoLinkParams  # noqa: E402
from sim_node.plants.two_link import FrictionParams, TwoLinkPlant  # noqa: E402

#: bound before the step (rad/s).  With the paper gains and Gamma = 1 the tracking law alone
#: cruises at about 2 (k_r - |Psi|) / a0 = 1.52 rad/s far from the set-point (the b-term of
#: eq. (32) with Gamma_M), so a bound must be below that for the velocity to ride eta.
L0 = 1.4
STEPS = (1.2, 1.0, 0.7, 0.5, 0.2, 0.15)
RIDE_S = 0.3  # time on the manifold before the step
AFTER_S = 1.5  # observation time after the step
SOURCE = "velocity_bounds_override"


@dataclass(frozen=True)
class Loop:
    name: str
    rate_hz: float
    plant_step_s: float


LOOPS = (Loop("10 kHz / 0.01 ms", 10000.0, 1e-5), Loop("1 kHz / 0.1 ms", 1000.0, 1e-4))
LAWS = {"exact (eps = 0)": SmcParams(), "DEFAULT_EPS": SmcParams(**DEFAULT_EPS)}


def run_step(l1: float, loop: Loop, params: SmcParams, l0: float = L0, with_rates: bool = True) -> Dict[str, object]:
    """One bound step ``l0 -> l1``; returns the measurements of the slower joint.

    ``with_rates``: the messages carry zero rates (4N layout, a pure step); otherwise they are
    N-layout messages and the arbiter estimates the rate of the step from the previous message.
    """
    def msg(v: float) -> List[float]:
        return [v, v, v, v, 0.0, 0.0, 0.0, 0.0] if with_rates else [v, v]

    model = TwoLinkParams()
    q0 = make_waypoints(PAPER_WAYPOINTS, model)[0].q
    plant = TwoLinkPlant(q0, model, FrictionParams())
    plant.brake_engaged = False
    ctrl = ConstrainedController(params, TwoLinkModel(model), PAPER_MARGIN_RAD_S)
    arb = BoundArbiter(2, [math.pi, math.pi], params.eta_dot_max, {SOURCE: 0.0}, fallback=0.2)
    w = (q0[0] + 6.0, q0[1] + 6.0)
    n_sub = int(round(1.0 / (loop.rate_hz * loop.plant_step_s)))
    h = loop.plant_step_s
    period = 1.0 / loop.rate_hz
    t = 0.0
    arb.update(SOURCE, t, msg(l0))
    riding_since: Optional[float] = None
    k = 0
    # phase 1: ride the manifold of l0
    while True:
        up, lo, upd, lod = arb.effective(t)
        tau = ctrl.step((plant.q1, plant.q2), (plant.qd1, plant.qd2), w, up, lo, upd, lod)
        plant.advance(tau[0], tau[1], h, n_sub)
        k += 1
        t = k * period
        # on the manifold: within 0.02 rad/s of eta (the exact law chatters across it)
        on = all(abs(v - e) < 0.02 for v, e in zip((plant.qd1, plant.qd2), (ctrl.last_eta[0], ctrl.last_eta[2])))
        if on and riding_since is None:
            riding_since = t
        elif not on:
            riding_since = None
        if riding_since is not None and t - riding_since >= RIDE_S:
            break
        if t > 5.0:
            raise RuntimeError(f"velocity never rode the manifold of l = {l0} rad/s")
    t_step = t
    arb.update(SOURCE, t_step, msg(l1))
    up, lo, upd, lod = arb.effective(t_step)
    ctrl.step((plant.q1, plant.q2), (plant.qd1, plant.qd2), w, up, lo, upd, lod)  # eta of the new bound
    eta1 = (ctrl.last_eta[0], ctrl.last_eta[2])
    eta_dot = upd[0]
    clamped = abs(eta1[0] - (l1 - PAPER_MARGIN_RAD_S)) > 1e-12
    qd = [plant.qd1, plant.qd2]
    delta = [qd[j] - eta1[j] for j in (0, 1)]
    t_adm: List[Optional[float]] = [None, None]
    t_sig: List[Optional[float]] = [None, None]
    sig_min = [math.inf, math.inf]
    peak = [0.0, 0.0]
    # phase 2: after the step, sampled at every plant step
    while t - t_step < AFTER_S:
        up, lo, upd, lod = arb.effective(t)
        tau = ctrl.step((plant.q1, plant.q2), (plant.qd1, plant.qd2), w, up, lo, upd, lod)
        for i in range(n_sub):
            plant.step(tau[0], tau[1], h)
            ts = t + (i + 1) * h - t_step
            for j, v in enumerate((plant.qd1, plant.qd2)):
                if t_adm[j] is None and abs(v) <= l1:
                    t_adm[j] = ts
                s = v - eta1[j]
                if t_sig[j] is None and s <= 0.0:
                    t_sig[j] = ts
                if ts > 0.5 * AFTER_S:
                    sig_min[j] = min(sig_min[j], s)
                    peak[j] = max(peak[j], abs(v) / l1)
        k += 1
        t = k * period
    slow = max((0, 1), key=lambda j: (t_sig[j] if t_sig[j] is not None else math.inf, t_adm[j] or math.inf))
    tau_f = math.sqrt(2.0) * delta[slow] / params.mu_c
    return {
        "l0": l0,
        "l1": l1,
        "t_step": t_step,
        "eta_dot": eta_dot,
        "eta1": eta1[slow],
        "clamped": clamped,
        "joint": slow + 1,
        "delta": delta[slow],
        "tau_f": tau_f,
        "t_adm": t_adm[slow],
        "t_sigma": t_sig[slow],
        "settled_sigma": sig_min[slow],
        "late_max_ratio": peak[slow],
        "decel_estimate": delta[slow] / params.k_c0,  # Gamma = 1, Psi ~ 0: sigma_c falls at k_c0
    }


def _ms(v: Optional[float]) -> str:
    return "never" if v is None else f"{v * 1e3:.1f}"


def study(quick: bool = False) -> List[Dict[str, object]]:
    """Pure steps (zero rates) for every loop and law; then the 1 kHz deployed law with N-layout
    messages, whose step the arbiter turns into an estimated rate (what a user's bare
    ``[l, l]`` on ``velocity_bounds_override`` gives)."""
    steps = (1.0, 0.5, 0.2) if quick else STEPS
    variants = [(loop, law, True) for loop in (LOOPS[1:] if quick else LOOPS) for law in LAWS]
    variants.append((LOOPS[1], "DEFAULT_EPS", False))
    rows = []
    for loop, law, with_rates in variants:
        for l1 in steps:
            r = run_step(l1, loop, LAWS[law], with_rates=with_rates)
            r.update(loop=loop.name, law=law, message="4N, rates 0" if with_rates else "N, rate estimated")
            rows.append(r)
    return rows


def markdown(rows: Sequence[Dict[str, object]]) -> str:
    out = [
        "| loop | law | message | l: before -> after (rad/s) | eta after | eta_dot used (rad/s^2) | "
        "Delta (rad/s) | tau_f (ms) | t adm. (ms) | t sigma_c<=0 (ms) | t / tau_f (t sigma_c, else t adm.) | "
        "Delta / k_c0 (ms) | "
        "settled sigma_c (rad/s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        t_ref = r["t_sigma"] if r["t_sigma"] is not None else r["t_adm"]
        ratio = "-" if t_ref is None else f"{t_ref / r['tau_f']:.3f}"
        eta = f"{r['eta1']:.3f}" + (" (clamped)" if r["clamped"] else "")
        out.append(
            f"| {r['loop']} | {r['law']} | {r['message']} | {r['l0']:.2f} -> {r['l1']:.2f} | {eta} | "
            f"{r['eta_dot']:.2f} | {r['delta']:.3f} | "
            f"{r['tau_f'] * 1e3:.0f} | {_ms(r['t_adm'])} | {_ms(r['t_sigma'])} | {ratio} | "
            f"{r['decel_estimate'] * 1e3:.1f} | {r['settled_sigma']:+.4f} |"
        )
    return "\n".join(out)


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 kHz loop and three step sizes only")
    ap.add_argument("--json", help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    rows = study(args.quick)
    print(markdown(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
