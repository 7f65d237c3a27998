"""Where the guarantee ends, in simulation: the friction and the payload at which each preset arm
first breaks a bound or misses a waypoint, against what the start-up check predicts.

Each run is ``python -m sim_node.offline_arm --robot panda|ur5``, called in-process: the Pinocchio
nominal model against the MuJoCo plant at 1 kHz, with the preset's parameter file
(``config/<robot>.yaml``) and waypoint file. The preset's plant mismatch stays as it is: mass scale
1.1, damping 0.1 N m s/rad. One true mismatch is raised at a time:

* **friction**: the plant's dry friction, ``mismatch.friction_loss`` on every commanded joint, in N m;
* **payload**: the mass picked up at B, at the waypoint file's link, in kg. The manager does not
  announce it (``--unannounced-payload --payload-kg M``).

For each mismatch the controller is told one of these (``told`` column):

* ``preset``: what the preset states, ``uncertainty.joint_friction_nm`` 0.1 and
  ``uncertainty.payload_kg`` 0;
* ``truth``: the stated value equals the true one, and the start-up check
  (``robustness_check: refuse``) may refuse;
* ``truth, check off``: the same with ``robustness_check: warn``, to see where the simulation fails
  beyond the check;
* ``truth, check off, no effort limit``: the same with ``effort_limits`` off, so that no torque
  saturates.

A run fails when some ``|qdot_j|`` reaches ``min(l_j, URDF limit_j)`` (max ratio >= 1) or when a
waypoint is not reached within 60 s (the nominal run takes about 10 s). Every grid value is run, and
the step to the first one that does not hold is bisected to 10 %. The runs are deterministic.

The start-up check's own limits are bisected to 1 % without simulating, with the preset's other
stated terms: the largest stated value it accepts (every ``k_r T / margin`` <= 1) and the largest
without a ``k_r T`` warning (<= 0.75), with the preset's 256 samples plus the start pose, and the
first also with 4096 samples. The largest accepted value (256 samples, rounded down to 3 digits) is
then simulated told the truth (listed as the last run of the ``truth`` sweep): a failure there, or
any failure told the truth below it, means the check accepted what the simulation breaks.

Usage: ``.venv/bin/python benchmarks/guarantee_limits.py [--robots panda ur5] [--jobs 2]``
(about 8 min with 2 processes).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
import sys
import time
from dataclasses import dataclass
from multiprocessing import Pool
from typing import Dict, List, Optional, Sequence, Tuple

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from constrained_smc_ros.core.gain_check import KT_ERROR_RATIO, KT_WARN_RATIO, gains_for_model  # noqa: E402
from constrained_smc_ros.core.robustness import Uncertainty, nominal_terms, sample_configurations  # noqa: E402
from sim_node.loops.arm import (  # noqa: E402
    ArmScenario,
    build_controller,
    build_parser,
    build_plant,
    run_arm,
    scenario_from_args,  # noqa: E402
)

ROBOTS = ("panda", "ur5")
GRIDS = {"friction": (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0),  # N m
         "payload": (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)}  # kg
UNITS = {"friction": "N m", "payload": "kg"}
STATED = {"friction": "uncertainty.joint_friction_nm", "payload": "uncertainty.payload_kg"}
TOLD = ("preset", "truth", "truth, check off", "truth, check off, no effort limit")
BISECT_REL = 0.10
CHECK_REL = 0.01
CHECK_SAMPLES = (256, 4096)


@dataclass(frozen=True)
class Outcome:
    """One run: ``status`` is ``holds``, ``bound`` (max ratio >= 1), ``not reached``, ``bound, not
    reached`` or ``refused`` (the start-up check)."""

    value: float
    status: str
    ratio: float = math.nan
    joint: int = 0  # 1-based, the joint of the largest ratio (or the first refused joint)
    saturation_steps: int = 0
    t_last_s: Optional[float] = None  # arrival at the last waypoint
    missing: Tuple[str, ...] = ()  # waypoints not reached
    kt_ratio: float = math.nan  # largest k_r T / margin of the check (for "refused": the first refused joint's)

    @property
    def holds(self) -> bool:
        return self.status == "holds"


def scenario(robot: str, quantity: str, value: float, told: str) -> ArmScenario:
    """The preset with one true mismatch raised to ``value`` and the controller told ``told``."""
    argv = ["--robot", robot]
    if quantity == "friction":
        argv += ["--joint-friction-nm", repr(value)]
    else:
        argv += ["--payload-kg", repr(value), "--unannounced-payload"]
    sc = scenario_from_args(build_parser().parse_args(argv))
    if told != "preset":
        sc.controller[STATED[quantity]] = [value] if quantity == "friction" else value
    if "check off" in told:
        sc.controller["robustness_check"] = "warn"
    if "no effort limit" in told:
        sc.controller["effort_limits"] = [0.0]
    return sc


def run_one(robot: str, quantity: str, value: float, told: str) -> Outcome:
    sc = scenario(robot, quantity, value, told)
    try:
        m, _ = run_arm(sc)
    except ValueError as exc:  # the start-up check refuses (robustness_check: refuse)
        text = str(exc)
        joints = list(sc.task.joints)
        name = re.search(r"refuse\): (\S+):", text)
        ratio = re.search(r"is ([0-9.]+) x the margin", text)
        return Outcome(value, "refused", joint=joints.index(name.group(1)) + 1 if name else 0,
                       kt_ratio=float(ratio.group(1)) if ratio else math.nan)
    ratios = list(m["max_velocity_ratio"])
    worst = max(range(len(ratios)), key=ratios.__getitem__)
    missing = tuple(w for w in m["waypoints"] if w not in m["reached"])
    parts = (["bound"] if ratios[worst] >= 1.0 else []) + (["not reached"] if missing else [])
    last = m["waypoints"][-1]
    return Outcome(value, ", ".join(parts) if parts else "holds", ratios[worst], worst + 1,
                   int(m["saturation_steps"]), m["t_waypoints"].get(last), missing,
                   max(c["k_period_over_margin"] for c in m["robustness"].values()))


def sweep(task: Tuple[str, str, str]) -> Tuple[Tuple[str, str, str], List[Outcome]]:
    """The whole grid, then a bisection to ``BISECT_REL`` of the step to the first value that does
    not hold; every run in the order made."""
    robot, quantity, told = task
    runs = [run_one(robot, quantity, value, told) for value in GRIDS[quantity]]
    lo, hi = 0.0, None
    for r in runs:
        if not r.holds:
            hi = r.value
            break
        lo = r.value
    while hi is not None and hi > (1.0 + BISECT_REL) * lo and hi > 1e-3:
        mid = float(f"{(math.sqrt(lo * hi) if lo > 0.0 else 0.5 * hi):.3g}")
        if not lo < mid < hi:
            break
        runs.append(run_one(robot, quantity, mid, told))
        lo, hi = (mid, hi) if runs[-1].holds else (lo, mid)
    return task, runs


def at_limit(task: Tuple[str, str, float]) -> Tuple[Tuple[str, str, float], Outcome]:
    """One run told the truth at ``value`` (the check's largest accepted value)."""
    robot, quantity, value = task
    return task, run_one(robot, quantity, value, "truth")


def edge(runs: Sequence[Outcome]) -> Tuple[Optional[Outcome], Optional[Outcome]]:
    """The largest value below the first failure, and the first failure (the smallest value that
    does not hold)."""
    bad = [r for r in runs if not r.holds]
    first = min(bad, key=lambda r: r.value) if bad else None
    good = [r for r in runs if r.holds and (first is None or r.value < first.value)]
    return max(good, key=lambda r: r.value) if good else None, first


def check_limits(task: Tuple[str, int]) -> Tuple[Tuple[str, int], Dict[Tuple[str, str], float]]:
    """What the start-up check says about the preset as a stated friction or unannounced payload
    grows (the preset's other stated terms; ``samples`` configurations plus the start pose): the
    largest value it accepts (``"refuse"``: every ``k_r T / margin`` <= 1) and the largest without
    a ``k_r T`` warning (``"warn"``: <= 0.75), to ``CHECK_REL``.  The check of ``build_controller``,
    with the nominal terms computed once."""
    robot, samples = task
    sc = scenario(robot, "friction", 0.1, "preset")
    p = sc.controller
    p.update({"robustness_check": "off", "uncertainty.samples": 0})
    plant = build_plant(sc)
    locked = {name: q for name, q in zip(plant.joint_names, plant.positions()) if name not in sc.task.joints}
    model, ctrl, ceiling, _ = build_controller(sc, locked)
    configs = sample_configurations(model, samples, include=[list(sc.task.start)])
    terms = nominal_terms(model, ceiling, configs, None)
    n = model.nv

    def each(key: str) -> List[float]:
        values = [float(v) for v in p[key]]
        return values * n if len(values) == 1 else values

    base = Uncertainty(mass_error=float(p["uncertainty.mass_error"]),
                       joint_friction_nm=each("uncertainty.joint_friction_nm"),
                       joint_damping_nm_s=each("uncertainty.joint_damping_nm_s"),
                       payload_kg=float(p["uncertainty.payload_kg"]))

    def kt_ratio(**change: float) -> float:
        try:
            _, checks = gains_for_model(model, ctrl.params, dataclasses.replace(base, **change), True,
                                        float(p["bound_margin"]), 1.0 / float(p["rate_hz"]), ceiling, configs,
                                        terms, list(model.effort_limits), (), "warn")
        except ValueError as exc:  # no bounds at all: the cross-coupling diverges
            if "converge" not in str(exc):
                raise
            return math.inf
        return max(c.k_period_over_margin for c in checks)

    out = {}
    for quantity, name in (("friction", "joint_friction_nm"), ("payload", "payload_kg")):
        for level, ceiling_ratio in (("refuse", KT_ERROR_RATIO), ("warn", KT_WARN_RATIO)):
            lo, hi = 0.0, 100.0
            if kt_ratio(**{name: lo}) > ceiling_ratio:
                out[(quantity, level)] = 0.0
                continue
            while hi - lo > CHECK_REL * hi:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if kt_ratio(**{name: mid}) <= ceiling_ratio else (lo, mid)
            out[(quantity, level)] = lo
    return task, out


def fmt(x: float) -> str:
    return f"{x:.3g}"


def floor3(x: float) -> float:
    """``x`` rounded down to 3 significant digits."""
    if x <= 0.0:
        return 0.0
    scale = 10.0 ** (math.floor(math.log10(x)) - 2)
    return round(math.floor(x / scale + 1e-9) * scale, 12)


def describe(r: Optional[Outcome]) -> str:
    if r is None:
        return "-"
    if r.status == "refused":
        return f"refused: joint {r.joint}, k_r T / margin {r.kt_ratio:.2f}"
    text = f"max ratio {r.ratio:.3f} (joint {r.joint})"
    if r.missing:
        text += f", {'/'.join(r.missing)} not reached in 60 s"
    elif r.t_last_s is not None:
        text += f", last waypoint at {r.t_last_s:.1f} s"
    if r.saturation_steps:
        text += f", {r.saturation_steps} saturated steps"
    if math.isfinite(r.kt_ratio):
        text += f", check's k_r T / margin {r.kt_ratio:.2f}"
    return text


def main(argv: Optional[List[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", nargs="+", choices=ROBOTS, default=list(ROBOTS))
    parser.add_argument("--jobs", type=int, default=2, choices=(1, 2), help="processes (at most 2)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    tasks = [(robot, quantity, told) for robot in args.robots for quantity in GRIDS for told in TOLD]
    with Pool(args.jobs) as pool:
        limits = dict(pool.map(check_limits, [(robot, n) for robot in args.robots for n in CHECK_SAMPLES]))
        edges = [(robot, quantity, floor3(limits[(robot, CHECK_SAMPLES[0])][(quantity, "refuse")]))
                 for robot in args.robots for quantity in GRIDS]
        edge_runs = pool.map_async(at_limit, edges)
        results = dict(pool.imap(sweep, tasks))
        at_edge = dict(edge_runs.get())
        baseline = dict(pool.map(at_limit, [(robot, "friction", 0.1) for robot in args.robots]))
    for (robot, quantity, _), run in at_edge.items():  # a run told the truth like the sweep's
        results[(robot, quantity, "truth")].append(run)
    print("Preset runs (mass scale 1.1, damping 0.1 N m s/rad, friction 0.1 N m, 2.0 kg (Panda) / "
          "3.0 kg (UR5) announced at B): " + "; ".join(f"{task[0]}: {describe(r)}" for task, r in baseline.items())
          + "\n")
    print("| robot | true mismatch raised | controller told | holds up to | first fails at | there | "
          "bound first broken at |")
    print("|---|---|---|---|---|---|---|")
    for robot, quantity, told in tasks:
        runs = results[(robot, quantity, told)]
        good, bad = edge(runs)
        unit = UNITS[quantity]
        broken = [r.value for r in runs if "bound" in r.status]
        held = f"{fmt(good.value)} {unit} ({describe(good)})" if good else "nothing tried"
        failed = f"{fmt(bad.value)} {unit}" if bad else f"> {fmt(GRIDS[quantity][-1])} {unit}"
        bound = (f"{fmt(min(broken))} {unit}" if broken else
                 "never" + (" (then refused)" if bad and bad.status == "refused" else
                            f" up to {fmt(GRIDS[quantity][-1])} {unit}"))
        print(f"| {robot} | {quantity} | {told} | {held} | {failed} | {describe(bad)} | {bound} |")
    print("\n| robot | stated | check warns (k_r T > 0.75 margin) above | check accepts up to (256 samples + start: "
          "the preset's) | (4096 samples + start) | sim at that largest accepted value, told the truth | "
          "sim, told the truth, first fails at | sim, told the preset's, first fails at | check conservative? |")
    print("|---|---|---|---|---|---|---|---|---|")
    for robot in args.robots:
        for quantity in GRIDS:
            unit = UNITS[quantity]
            accepted = limits[(robot, CHECK_SAMPLES[0])][(quantity, "refuse")]
            edge_run = at_edge[(robot, quantity, floor3(accepted))]
            _, truth = edge(results[(robot, quantity, "truth")])
            _, preset = edge(results[(robot, quantity, "preset")])
            _, off = edge(results[(robot, quantity, "truth, check off")])
            if truth is None or truth.status == "refused":
                verdict = "yes" + (f": it refuses, the sim fails from {fmt(off.value)} {unit}" if off else "")
            else:
                verdict = (f"**no**: {truth.status} ({truth.ratio:.3f}, joint {truth.joint}, {truth.saturation_steps} "
                           f"saturated steps) at {fmt(truth.value)} {unit}, which it accepts")
            print(f"| {robot} | {quantity} | {fmt(limits[(robot, CHECK_SAMPLES[0])][(quantity, 'warn')])} {unit} | "
                  f"{fmt(accepted)} {unit} | {fmt(limits[(robot, CHECK_SAMPLES[1])][(quantity, 'refuse')])} {unit} | "
                  f"{fmt(edge_run.value)} {unit}: {describe(edge_run)} | "
                  f"{fmt(truth.value) + ' ' + unit + ' (' + truth.status + ')' if truth else '-'} | "
                  f"{fmt(preset.value) + ' ' + unit + ' (' + preset.status + ')' if preset else '-'} | {verdict} |")
    print("\nEvery run, in order (value: status, max ratio):\n")
    for task in tasks:
        print(f"* {' / '.join(task)}: " + ", ".join(
            f"{fmt(r.value)}: {r.status}" + (f" {r.ratio:.3f}" if math.isfinite(r.ratio) else "")
            for r in results[task]))
    print(f"\n({time.perf_counter() - start:.0f} s, {args.jobs} processes)")


if __name__ == "__main__":
    main()
