"""Section ``compare``: side by side with what the field uses (issue 21), ``benchmarks/compare.py``
over every case of the paper's robot and the Panda and UR5 presets.

Methods (:mod:`benchmarks.field_baselines`): this controller (``smc``), Ruckig + computed torque
(``ruckig_ct``), a CBF-QP safety filter (``cbf_qp``, proxsuite), ros2_control's ``JointSoftLimiter``
and ``JointSaturationLimiter`` effort rules; T_TOPPRA (TOPP-RA on the joint-space path) as the time
limit.  Also: this controller with :data:`benchmarks.tune.TUNED` on the paper case, and the figure of
the monitor's cut on the Panda (``docs/figures/compare_panda_cut30.png``).  ``--quick``: the paper's
``base`` and ``cut30`` cases only, no figure.
"""

from __future__ import annotations

import os
from typing import Any, Dict, List

from benchmarks.common import RunOptions, Section
from benchmarks.compare import build_parser, compare, markdown, plot, toppra_time
from benchmarks.field_baselines.cases import Case, paper_rig
from benchmarks.field_baselines.loop import run_case
from benchmarks.field_baselines.methods import METHODS
from benchmarks.tune import TUNED, config_of

NUMBER = "compare"
KEY = "compare"
TITLE = "Side by side with Ruckig, a CBF-QP filter, ros2_control's limiters; TOPP-RA as the time limit"
FIGURE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "figures",
                      "compare_panda_cut30.png")


def _tuned_row() -> Dict[str, Any]:
    """This controller with the tuned set on the paper's base case."""
    case = Case("base")
    rig = paper_rig(cfg=config_of(TUNED))
    t_toppra = toppra_time(paper_rig(), case)
    m, _ = run_case(rig, case, METHODS["smc"])
    return {"robot": "paper", "case": "base", "method": "smc (tuned set)", **m, "t_toppra_s": t_toppra,
            "t_over_t_toppra": round(m["t_finish_s"] / t_toppra, 4) if m["t_finish_s"] else None}


def run(opts: RunOptions) -> Section:
    """Section compare: every case x method on the three robots (``--quick``: two paper cases)."""
    rows: List[Dict[str, Any]] = []
    if opts.quick:
        for flags in ([], ["--bound-cut", "0.3"]):
            rows += compare(build_parser().parse_args(["--robot", "paper", *flags]))[0]
    else:
        for robot in ("paper", "panda", "ur5"):
            record = "cut30" if robot == "panda" else None
            got, traces = compare(build_parser().parse_args(["--robot", robot, "--all-cases"]), record)
            rows += got
            if traces:
                plot(traces, got, "cut30", FIGURE, "Panda, the monitor's cut to 30 % of the speed, held 1 s")
    rows.append(_tuned_row())
    s = Section(NUMBER, KEY, TITLE)
    s.data = {"rows": rows, "figure": None if opts.quick else "docs/figures/compare_panda_cut30.png"}
    smc = {(r["robot"], r["case"]): r for r in rows if r["method"] == "smc"}
    over = [f"{rb} {c} ({r['states_over']} steps)" for (rb, c), r in smc.items() if c != "cut30" and r["states_over"]]
    L = ["`benchmarks/compare.py --all-cases` per robot (the cases and rules: `benchmarks/field_baselines/`). "
         "Over = plant steps where |qdot_j| reaches the bound in force; T_TOPPRA: TOPP-RA's time on the "
         "straight joint-space segments under the same bounds and the effort limits (nominal model). "
         "In `cut30` every method is over the bound right after the cut: there `time_over_s` is the recovery.", ""]
    for robot in dict.fromkeys(r["robot"] for r in rows):
        L += [f"**{robot}**", ""] + markdown([r for r in rows if r["robot"] == robot]) + [""]
    L.append("This controller, 0 steps over in every case but the cut: "
             + ("**yes**." if not over else f"**no**: {', '.join(over)}."))
    if not opts.quick:
        L += ["", "![monitor's cut on the Panda](../docs/figures/compare_panda_cut30.png)"]
    s.lines = L
    return s
