"""Side by side with what the field uses: this controller, Ruckig + computed torque, a CBF-QP safety
filter, ros2_control's soft and saturation limiters, on the same plant, with TOPP-RA as the time limit.

Run ``.venv/bin/python benchmarks/compare.py --robot paper|panda|ur5`` (or ``--urdf FILE --waypoints FILE``)
with the mismatch flags of ``sim_node.offline_arm``, ``--bound-cut FRACTION``, ``--asymmetric FRACTION``,
``--delay-ms MS``, ``--unannounced-payload``, ``--methods LIST`` (default all) or ``--all-cases``
(:func:`benchmarks.field_baselines.cases.standard_cases`); ``--json`` prints a list of rows (case,
method and the metrics of :mod:`benchmarks.field_baselines.loop`, plus ``t_toppra_s`` and
``t_over_t_toppra``) as the last line.  With an unannounced payload on an arm, the row
``smc (uncertainty.payload_kg)`` is this controller told that the payload may go unannounced (or
``refused``: the reason its robustness check gives for not starting).  ``--plot FILE`` draws each
method's most loaded joint against its bound (one panel per method; the most loaded joint: the
largest peak ``|tau_j| / E_j`` under ``smc``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Dict, List, Optional, Sequence, Tuple

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np  # noqa: E402

from benchmarks.field_baselines.cases import CUT_AT_S, Case, Rig, arm_argv, arm_rig, paper_rig, standard_cases  # noqa: E402
from benchmarks.field_baselines.loop import RunTrace, run_case  # noqa: E402
from benchmarks.field_baselines.methods import METHODS, PREDICTS  # noqa: E402
from benchmarks.field_baselines.toppra_limit import path_time  # noqa: E402

ROBOTS = ("paper", "panda", "ur5")


#: the extra row of an unannounced payload: this controller told (``uncertainty.payload_kg``) that
#: the task's payload may go unannounced, so that its gains cover it
DECLARED = "smc (uncertainty.payload_kg)"


def make_rig(args: argparse.Namespace, declare_payload: bool = False) -> Rig:
    """A fresh rig of the command line's robot."""
    if args.robot == "paper":
        return paper_rig(args.duration_s)
    argv = arm_argv(args.robot, args.urdf, args.waypoints, args.mass_scale, args.joint_friction_nm,
                    args.joint_damping, args.payload_kg)
    return arm_rig(argv, args.duration_s, args.robot or "urdf", declare_payload)


def toppra_time(rig: Rig, case: Case) -> Optional[float]:
    """T_TOPPRA of the case (:mod:`benchmarks.field_baselines.toppra_limit`) on the rig's nominal model,
    the payload in it from its waypoint on where the case announces it."""
    model = rig.model

    def inv_dyn_of_segment(i: int):
        carries = rig.payload_after is not None and i >= rig.payload_after and not case.unannounced
        rig.payload_announced(carries)
        return lambda q, v, a: np.asarray(model.computed_torque(list(q), list(v), list(a)))

    try:
        t = path_time(inv_dyn_of_segment, rig.waypoints_q, rig.funnel_a, rig.funnel_b, rig.ceiling,
                      rig.effort_limits, case.lower_fraction)
    finally:
        rig.payload_announced(False)
    return round(t, 6)


def cases_of(args: argparse.Namespace) -> List[Case]:
    """``--all-cases``, or the one case the flags describe."""
    robot = args.robot or "urdf"
    if args.all_cases:
        return standard_cases(robot)
    parts = []
    if args.bound_cut is not None:
        parts.append(f"cut{round(args.bound_cut * 100)}")
    if args.asymmetric is not None:
        parts.append("asymmetric")
    if args.unannounced_payload:
        parts.append("unannounced")
    if args.delay_ms:
        parts.append(f"delay{args.delay_ms:g}ms")
    return [Case("+".join(parts) or "base", bound_cut=args.bound_cut, cut_at_s=args.cut_at_s,
                 lower_fraction=args.asymmetric if args.asymmetric is not None else 1.0,
                 unannounced=bool(args.unannounced_payload), delay_ms=float(args.delay_ms or 0.0))]


def compare(args: argparse.Namespace, record_case: Optional[str] = None
            ) -> Tuple[List[Dict[str, object]], Dict[str, RunTrace]]:
    """Every case x method of the command line: the rows, and the traces of ``record_case``."""
    rows: List[Dict[str, object]] = []
    traces: Dict[str, RunTrace] = {}
    methods = args.methods.split(",") if args.methods else list(METHODS)
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    for case in cases_of(args):
        t_toppra = toppra_time(make_rig(args), case)
        runs = list(methods)
        if case.unannounced and "smc" in methods and args.robot != "paper":
            runs.insert(runs.index("smc") + 1, DECLARED)
        for m in runs:
            try:
                rig = make_rig(args, declare_payload=m == DECLARED)
            except ValueError as exc:  # the controller refuses gains that cannot hold the bound
                if m != DECLARED:
                    raise
                rows.append({"robot": args.robot or "urdf", "case": case.name, "method": m, "refused": str(exc)})
                continue
            record = case.name == record_case and m != DECLARED
            method = "smc" if m == DECLARED else m
            metrics, trace = run_case(rig, case, METHODS[method], predict=method in PREDICTS, record=record)
            if trace is not None:
                traces[m] = trace
            t_fin = metrics["t_finish_s"]
            rows.append({"robot": rig.robot, "case": case.name, "method": m, **metrics, "t_toppra_s": t_toppra,
                         "effort_limits_nm": list(rig.effort_limits),
                         "t_over_t_toppra": round(t_fin / t_toppra, 4) if t_fin is not None and t_toppra else None})
    return rows, traces


COLUMNS = ("states_over", "time_over_s", "max_velocity_ratio", "t_finish_s", "t_over_t_toppra",
           "peak_torque_ratio", "torque_variation_per_s", "us_per_cycle_median", "us_per_cycle_p99")


def markdown(rows: Sequence[Dict[str, object]]) -> List[str]:
    """The rows as a Markdown table (T_TOPPRA in the case column)."""
    out = ["| case (T_TOPPRA s) | method | holds the bound | " + " | ".join(COLUMNS) + " |",
           "|---|---|---|" + "---:|" * len(COLUMNS)]
    for r in rows:
        if "refused" in r:
            out.append(f"| {r['case']} | {r['method']} | refused to start: {r['refused'][:160]} ... |")
            continue
        cells = ["not reached" if c == "t_finish_s" and r[c] is None else "-" if r[c] is None else str(r[c])
                 for c in COLUMNS]
        holds = "yes" if r["states_over"] == 0 else "no"
        out.append(f"| {r['case']} ({r['t_toppra_s']}) | {r['method']} | {holds} | " + " | ".join(cells) + " |")
    return out


def plot(traces: Dict[str, RunTrace], rows: Sequence[Dict[str, object]], case: str, path: str,
         title: str) -> None:
    """One panel per method: the most loaded joint's velocity and its bounds in force."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    smc = next(r for r in rows if r["case"] == case and r["method"] == "smc") if "smc" in traces else \
        next(r for r in rows if r["case"] == case)
    j = int(np.argmax([p / e for p, e in zip(smc["peak_torque_nm"], smc["effort_limits_nm"])]))
    methods = list(traces)
    fig, axes = plt.subplots(len(methods), 1, figsize=(8, 2.0 * len(methods)), sharex=True, squeeze=False)
    for ax, m in zip(axes[:, 0], methods):
        tr = traces[m]
        row = next(r for r in rows if r["case"] == case and r["method"] == m)
        t = np.asarray(tr.t)
        ax.plot(t, [v[j] for v in tr.qd], lw=0.9, label=f"qdot_{j + 1}")
        ax.plot(t, [u[j] for u in tr.upper], "k--", lw=0.7, label="bound")
        ax.plot(t, [-lo[j] for lo in tr.lower], "k--", lw=0.7)
        ax.set_ylabel("rad/s")
        ax.set_title(f"{m}: {row['states_over']} steps over, max ratio {row['max_velocity_ratio']}", fontsize=9)
    axes[-1, 0].set_xlabel("t (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    ap = argparse.ArgumentParser(prog="benchmarks/compare.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", choices=ROBOTS, help="the paper's two-link robot or an arm preset")
    ap.add_argument("--urdf", metavar="FILE", help="your robot's URDF (with --waypoints)")
    ap.add_argument("--waypoints", metavar="FILE", help="joint-space waypoints (YAML)")
    ap.add_argument("--mass-scale", type=float, help="true plant: every link's mass and inertia times S")
    ap.add_argument("--joint-friction-nm", type=float, help="true plant: dry friction per joint (N m)")
    ap.add_argument("--joint-damping", type=float, help="true plant: viscous friction per joint (N m s/rad)")
    ap.add_argument("--payload-kg", type=float, help="the waypoint file's payload mass instead (kg)")
    ap.add_argument("--unannounced-payload", action="store_true", help="the model is not told the payload")
    ap.add_argument("--bound-cut", type=float, metavar="FRACTION", help="a monitor's cut to FRACTION of the "
                    "current speed, held 1 s")
    ap.add_argument("--cut-at-s", type=float, help=f"when the cut comes (default {CUT_AT_S})")
    ap.add_argument("--asymmetric", type=float, metavar="FRACTION", help="lower bound = FRACTION x upper")
    ap.add_argument("--delay-ms", type=float, default=0.0, help="actuation delay (ms)")
    ap.add_argument("--methods", help=f"comma-separated, default all: {','.join(METHODS)}")
    ap.add_argument("--all-cases", action="store_true", help="every case of the robot")
    ap.add_argument("--duration-s", type=float, default=30.0, help="cap on simulated time (s)")
    ap.add_argument("--plot", metavar="FILE", help="the figure of one case, one panel per method")
    ap.add_argument("--plot-case", metavar="NAME", help="the case of --plot (default the last one)")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON line (last line)")
    return ap


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point; exit status 0 when every run finished (whatever it measured)."""
    args = build_parser().parse_args(argv)
    if args.robot is None and args.urdf is None:
        args.robot = "paper"
    if args.robot == "paper" and (args.urdf or args.mass_scale is not None or args.unannounced_payload):
        print("error: --robot paper takes none of the arm flags (its payload is never announced)", file=sys.stderr)
        return 2
    try:
        plot_case = args.plot_case or cases_of(args)[-1].name
        rows, traces = compare(args, plot_case if args.plot else None)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(markdown(rows)))
    if args.plot:
        plot(traces, rows, plot_case, args.plot, f"{rows[0]['robot']}, case {plot_case}")
    if args.json:
        print(json.dumps(rows, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
