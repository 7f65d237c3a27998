"""Section 1, ``control_law``: cost of Algorithm 1 and of the controller step, 2 and 7 joints.

Microseconds per :func:`constrained_smc_ros.core.smc.control_law` call (eqs. 32-36) in each mode (tracking,
upper constraint c1 active, lower c2 active), per ``ConstrainedController.step`` on the two-link
model (two laws plus computed torque, eq. 62) and on the Panda's URDF model (seven laws plus
Pinocchio's RNEA): batches of calls timed with ``time.perf_counter_ns``, median and p99 over the
batches (us), the empty loop's cost per iteration shown apart.  Targets: <= 5 us per call,
<= 20 us per 7-joint step.
"""

from __future__ import annotations

import statistics
import time
from typing import Any, Callable, Dict, List, Tuple

from benchmarks.common import RunOptions, Section, load_avg, percentile
from benchmarks.scenario import panda_model
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams, control_law
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams

NUMBER = 1
KEY = "control_law"
PY = "Python loop, "  # row prefix: the steps run with use_compiled=False
TITLE = "Cost of the control law"


def _time_batches(call: Callable[[int], None], batch: int, repeats: int) -> List[float]:
    """ns per call for ``repeats`` batches of ``batch`` calls (``call(n)`` makes n calls)."""
    out = []
    clock = time.perf_counter_ns
    call(batch)  # warm up
    for _ in range(repeats):
        t0 = clock()
        call(batch)
        out.append((clock() - t0) / batch)
    return out


def run(opts: RunOptions) -> Section:
    """Section 1: us per ``control_law`` call and per ``ConstrainedController.step`` (2 and 7 joints)."""
    batch, repeats = (200, 30) if opts.quick else (1000, 300)
    p = SmcParams(**DEFAULT_EPS)
    # Representative inputs: tracking (sigma_c <= 0), upper constraint c1 active, lower c2 active.
    cases = {
        "tracking": (0.2, 0.05, 1.0, 0.5, 0.5, 0.0, 0.0),
        "c1 active": (0.2, 0.6, 1.0, 0.5, 0.5, -0.3, -0.3),
        "c2 active": (0.2, -0.6, -1.0, 0.5, 0.5, -0.3, -0.3),
    }
    rows: Dict[str, Dict[str, float]] = {}

    def empty(n: int) -> None:
        for _ in range(n):
            pass

    overhead = statistics.median(_time_batches(empty, batch, repeats))
    for name, (y, yd, w, eu, el, eud, eld) in cases.items():
        def calls(n: int, y: float = y, yd: float = yd, w: float = w, eu: float = eu, el: float = el,
                  eud: float = eud, eld: float = eld) -> None:
            f = control_law
            for _ in range(n):
                f(y, yd, w, eu, el, eud, eld, p)

        ns = _time_batches(calls, batch, repeats)
        rows["control_law, " + name] = {"median_us": statistics.median(ns) / 1e3, "p99_us": percentile(ns, 0.99) / 1e3}

    two = ConstrainedController(p, TwoLinkModel(TwoLinkParams()))
    seven = ConstrainedController(p, panda_model())
    seven_py = ConstrainedController(p, panda_model(), use_compiled=False)
    two_py = ConstrainedController(p, TwoLinkModel(TwoLinkParams()), use_compiled=False)
    q7 = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    half = [0.5] * 7
    zero = [0.0] * 7
    steps = {
        "tracking": (two, ((0.1, -0.5), (0.05, -0.02), (0.2, -0.4), (0.5, 0.5), (0.5, 0.5), (0.0, 0.0),
                           (0.0, 0.0))),
        "both joints constrained": (two, ((0.1, -0.5), (0.6, -0.6), (1.0, -1.5), (0.5, 0.5), (0.5, 0.5),
                                          (-0.3, 0.2), (-0.3, 0.2))),
        "7 joints (Panda, RNEA), tracking": (seven, (q7, [0.05] * 7, [v + 0.2 for v in q7], half, half, zero,
                                                     zero)),
        "7 joints (Panda, RNEA), all constrained": (seven, (q7, [0.6, -0.6] * 3 + [0.6],
                                                            [v + 1.0 for v in q7], half, half, [-0.3] * 7,
                                                            [0.2] * 7)),
    }
    # The same steps with the Python reference loop (what runs where the C loop was not built).
    steps[PY + "both joints constrained"] = (two_py, steps["both joints constrained"][1])
    steps[PY + "7 joints (Panda, RNEA), all constrained"] = (seven_py,
                                                            steps["7 joints (Panda, RNEA), all constrained"][1])
    for name, (ctrl, args) in steps.items():
        def calls2(n: int, args: Tuple[Any, ...] = args, ctrl: ConstrainedController = ctrl) -> None:
            f = ctrl.step
            q, qd, w, up, lo, upd, lod = args
            for _ in range(n):
                f(q, qd, w, up, lo, upd, lod)

        ns = _time_batches(calls2, batch, repeats)
        rows["controller step, " + name] = {"median_us": statistics.median(ns) / 1e3,
                                            "p99_us": percentile(ns, 0.99) / 1e3}
    worst_law = max(v["median_us"] for k, v in rows.items() if k.startswith("control_law"))
    worst_7 = max(v["median_us"] for k, v in rows.items() if "7 joints" in k and PY not in k)
    py_7 = rows["controller step, " + PY + "7 joints (Panda, RNEA), all constrained"]["median_us"]
    s = Section(NUMBER, KEY, TITLE)
    s.data = {"batch": batch, "repeats": repeats, "loop_overhead_us": overhead / 1e3, "rows": rows,
              "target_us": 5.0, "target_met": worst_law <= 5.0, "target_7_joint_step_us": 20.0,
              "target_7_joint_met": worst_7 <= 20.0, "load_avg_1min": load_avg()}
    s.lines = [
        f"{repeats} batches of {batch} calls timed with `time.perf_counter_ns`; per-call time = batch "
        f"time / {batch} (loop included; an empty loop costs {overhead / 1e3:.3f} us per iteration). "
        "Median and p99 over the batches.",
        "",
        "| call | median (us) | p99 (us) |",
        "|---|---|---|",
    ]
    s.lines += [f"| {k} | {v['median_us']:.3f} | {v['p99_us']:.3f} |" for k, v in rows.items()]
    s.lines += ["", f"Target <= 5 us per `control_law` call: **{'met' if s.data['target_met'] else 'not met'}** "
                f"(slowest mode {worst_law:.3f} us). The controller step is one law per joint plus computed "
                f"torque (62). Target <= 20 us per 7-joint step: "
                f"**{'met' if s.data['target_7_joint_met'] else 'not met'}** ({worst_7:.3f} us, "
                f"{worst_7 / rows['controller step, both joints constrained']['median_us']:.2f} times the two-link "
                "step of this run). The steps run the compiled loop (`constrained_smc_ros/core/compiled.py`); the rows "
                "\"Python loop\" run its Python reference (bit for bit the same torques): "
                f"{py_7 / worst_7:.2f} times the compiled 7-joint step."]
    return s
