"""Where the guarantee ends: the start-up check (``constrained_smc_ros.core.robustness``) on the preset arms.

For the Panda (7 arm joints, fingers locked) and the UR5 of example-robot-data, each with the
drives' armature (0.1 kg m^2 per joint, as MuJoCo Menagerie's Panda and UR5e models) and with the
bare URDF (armature 0), at 1 kHz with the paper's margin (4 deg/s) and gains (mu_r 3, mu_c 2,
eta_dot_max 6 rad/s^2, eta_min 0.1 rad/s, mu_a 0.01), the channel bounds are derived from a stated
uncertainty over ``--samples`` configurations and the URDF velocity limits, and the table gives:

* the largest joint friction bound (N m, Coulomb, every joint) and the largest unannounced payload
  (kg, at the tool end) for which ``check_gains`` gives no "error" on any joint, once with the
  rest of the reference mismatch (mass error 10 %, friction 0.1 N m, damping 0.1 N m s/rad, payload
  announced) and once alone (every other term zero);
* the largest mass error with the rest of the reference mismatch;
* ``k_r T / margin`` per joint at the reference mismatch, and the joints whose estimated peak torque
  exceeds the URDF effort limit there (a "warn").

A bound is found by bisection to 0.1 % (the check is monotone in each stated term); "none" means
an error already at zero, "> X" no error up to X.  ROS-free; about 40 s on one core.

Usage: ``.venv/bin/python benchmarks/robustness_limits.py [--samples 4096] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import sysconfig
import time
from pathlib import Path
from typing import Callable, List, Optional, Tuple

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from constrained_smc_ros.core.gain_check import GainCheck, check_gains  # noqa: E402
from constrained_smc_ros.core.paper import PAPER_MARGIN_RAD_S  # noqa: E402
from constrained_smc_ros.core.robustness import (  # noqa: E402
    NominalTerms,
    Uncertainty,
    derive_channel_bounds,
    nominal_terms,
    params_from_uncertainty,
    sample_configurations,
)
from constrained_smc_ros.core.smc import SmcParams  # noqa: E402
from constrained_smc_ros.models.urdf import UrdfModel  # noqa: E402

ROBOT_DIR = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
ROBOTS = {
    "Panda": ("panda_description/urdf/panda.urdf", [f"panda_joint{i}" for i in range(1, 8)]),
    "UR5": ("ur_description/urdf/ur5_robot.urdf", ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                                   "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]),
}
ARMATURES = (0.1, 0.0)  # kg m^2 per joint
PERIOD_S = 1e-3
PAPER_GAINS = SmcParams()  # mu_r 3, mu_c 2, eta_dot_max 6, eta_min 0.1, mu_a 0.01
ISSUE = Uncertainty(mass_error=0.1, joint_friction_nm=0.1, joint_damping_nm_s=0.1, payload_kg=0.0)
NOTHING = Uncertainty(mass_error=0.0, joint_friction_nm=0.0, joint_damping_nm_s=0.0, payload_kg=0.0)


def gains_check(model: UrdfModel, unc: Uncertainty, v: List[float], samples: List[List[float]],
                terms: NominalTerms) -> Optional[List[GainCheck]]:
    """The start-up check of the gains derived from ``unc`` at velocity limits ``v`` (rad/s);
    ``None`` if no bounds exist (the cross-coupling fixed point diverges or the mass error is too
    large for the model)."""
    try:
        bounds = derive_channel_bounds(model, unc, v, samples, base=PAPER_GAINS, terms=terms)
    except ValueError:
        return None
    params = params_from_uncertainty(PAPER_GAINS, bounds)
    return check_gains(model, params, PAPER_MARGIN_RAD_S, PERIOD_S, v, samples, terms=terms)


def no_error(checks: Optional[List[GainCheck]]) -> bool:
    return checks is not None and all(c.level != "error" for c in checks)


def largest(ok: Callable[[float], bool], upper: float, rel: float = 1e-3) -> Tuple[str, float]:
    """The largest ``x`` in ``[0, upper]`` with ``ok(x)`` (``ok`` monotone), as text and number."""
    if not ok(0.0):
        return "none", 0.0
    if ok(upper):
        return f"> {upper:g}", math.inf
    lo, hi = 0.0, upper
    while hi - lo > rel * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return f"{lo:.3g}", lo


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=4096, help="configurations per arm (default 4096)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-velocity", type=float, default=math.inf,
                        help="rad/s, a ceiling on the URDF velocity limits (default none)")
    args = parser.parse_args()
    start = time.perf_counter()
    rows = []
    for robot, (path, joints) in ROBOTS.items():
        xml = (ROBOT_DIR / path).read_text()
        for armature in ARMATURES:
            model = UrdfModel(xml, joints, armature=armature)
            v = [min(x, args.max_velocity) for x in model.velocity_limits]
            samples = sample_configurations(model, args.samples, seed=args.seed)
            terms = nominal_terms(model, v, samples)

            def limit(base: Uncertainty, name: str, upper: float) -> str:
                return largest(lambda x: no_error(gains_check(model, dataclasses.replace(base, **{name: x}),
                                                              v, samples, terms)), upper)[0]

            friction = limit(ISSUE, "joint_friction_nm", 100.0)
            payload = limit(ISSUE, "payload_kg", 100.0)
            mass = limit(ISSUE, "mass_error", 0.99)
            friction_alone = limit(NOTHING, "joint_friction_nm", 100.0)
            payload_alone = limit(NOTHING, "payload_kg", 100.0)
            checks = gains_check(model, ISSUE, v, samples, terms)
            if checks is None:
                ratios, effort = "no bounds (fixed point diverges)", ""
            else:
                ratios = " ".join(f"{c.k_period_over_margin:.2f}" for c in checks)
                over = [f"{j + 1} ({c.peak_torque_nm:.0f}/{c.effort_limit_nm:g})" for j, c in enumerate(checks)
                        if c.peak_torque_nm > c.effort_limit_nm]
                effort = ", ".join(over) if over else "none"
            rows.append((robot, f"{armature:g}", friction, payload, mass, friction_alone, payload_alone, ratios,
                         effort))
    ceiling = "" if math.isinf(args.max_velocity) else f" capped at {args.max_velocity:g} rad/s"
    print(f"1 kHz, margin 4 deg/s, paper's gains; {args.samples} configurations (seed {args.seed}), URDF "
          f"velocity limits{ceiling}; 'with the rest' = the issue's mismatch (mass 10 %, friction 0.1 N m, damping "
          "0.1 N m s/rad, payload announced) for the other terms\n")
    print("| robot | armature (kg m^2) | friction N m, with the rest | payload kg, with the rest | "
          "mass error, with the rest | friction N m, alone | payload kg, alone | "
          "k_r T / margin per joint at the issue's mismatch | peak torque over the effort limit there: "
          "joint (N m estimate/limit) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
