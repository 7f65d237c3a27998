"""Plot a run: ``python -m constrained_smc_ros.plot_run BAG --out fig.png [--modes modes.png] [--urdf FILE]``.

``BAG`` is a rosbag2 directory (or ``.mcap`` file) written by ``run_recorder``; with ``--offline``
the paper's scenario is simulated instead (no ROS).  The figure follows the run: the paper's
two-link run (two joints, Cartesian waypoints) gives Fig. 2; any other arm gives the joints
figure, one panel per joint with its velocity inside the funnel, the manifolds, and the joint's
velocity limit from ``--urdf FILE`` (else from the ``robot_description`` recorded in the bag, if
any).  The format follows the extension of the output file (png, svg, pdf).  ``--save-bag DIR``
with ``--offline`` also writes the offline run as a bag with the topics of a ROS run, to open in
Foxglove or PlotJuggler.
"""

from __future__ import annotations

import argparse
import sys
from typing import Dict, List, Optional

from rosbags.rosbag2 import ReaderError

from constrained_smc_ros.analysis import plotting
from constrained_smc_ros.analysis.trace import Trace


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    ap = argparse.ArgumentParser(prog="python -m constrained_smc_ros.plot_run", description=__doc__.split("\n")[0])
    ap.add_argument("bag", nargs="?", help="rosbag2 directory or .mcap file of a run")
    ap.add_argument("--offline", action="store_true", help="simulate the paper's scenario instead of reading a bag")
    ap.add_argument("--out", default="fig2.png",
                    help="figure file (.png, .svg, .pdf): Fig. 2 for the paper's two-link run, the joints figure "
                         "otherwise; default fig2.png")
    ap.add_argument("--modes", metavar="FILE", help="also write the sliding-variable / mode figure")
    ap.add_argument("--grid", choices=("joint_states", "controller_state"), default="joint_states",
                    help="bag only: one sample per joint_states (default) or per controller_state message")
    ap.add_argument("--window", choices=("run", "all"), default="run",
                    help="bag only: 'run' = from 'running' to the last waypoint (default), 'all' = whole bag")
    ap.add_argument("--namespace", default=None, help="bag only: robot namespace if the bag holds several")
    ap.add_argument("--save-bag", metavar="DIR", help="offline only: also write the run as an MCAP bag")
    ap.add_argument("--urdf", metavar="FILE",
                    help="joints figure: draw each joint's <limit velocity> from this URDF (default: the bag's "
                         "robot_description, if recorded)")
    ap.add_argument("--title", default=None, help="figure title (default: the source)")
    return ap


def load(args: argparse.Namespace) -> Trace:
    """The trace the arguments name (offline run or bag)."""
    if args.offline:
        from sim_node.loops.paper import ScenarioConfig, run_scenario

        _, trace = run_scenario(ScenarioConfig(record=True))
        assert trace is not None
        if args.save_bag:
            from constrained_smc_ros.analysis.bag_writer import write_trace_bag

            write_trace_bag(trace, args.save_bag)
        return trace
    from constrained_smc_ros.analysis.bag_reader import read_trace

    return read_trace(args.bag, grid=args.grid, window=args.window, namespace=args.namespace)


def velocity_limits(args: argparse.Namespace) -> Optional[Dict[str, float]]:
    """``{joint: rad/s}`` from ``--urdf``, else from the bag's ``robot_description``, else None."""
    if args.urdf:
        return plotting.velocity_limits_from_urdf(args.urdf)
    if args.bag:
        from constrained_smc_ros.analysis.bag_reader import robot_description

        urdf = robot_description(args.bag, namespace=args.namespace)
        if urdf:
            return plotting.velocity_limits_from_urdf(urdf)
    return None


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point: 0 on success, 2 on bad arguments or an unreadable bag."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if bool(args.bag) == bool(args.offline):
        ap.error("give either BAG or --offline")
    if args.save_bag and not args.offline:
        ap.error("--save-bag needs --offline")
    for path in [args.out] + ([args.modes] if args.modes else []):
        if not path.lower().endswith(tuple(plotting.FORMATS)):
            ap.error(f"{path!r}: the extension must be one of {sorted(plotting.FORMATS)}")
    try:
        trace = load(args)
        limits = None if trace.is_paper_two_link else velocity_limits(args)
    except (OSError, ValueError, ReaderError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    title = args.title if args.title is not None else ("offline scenario" if args.offline else str(args.bag))
    if trace.is_paper_two_link:
        if args.urdf:
            print("note: --urdf is not used for the paper's two-link run (Fig. 2)", file=sys.stderr)
        plotting.plot_fig2(trace, args.out, title=title)
        figure = "Fig. 2"
    else:
        plotting.plot_joints(trace, args.out, velocity_limits=limits, title=title)
        shown = sum(1 for j in trace.joint_names if limits and j in limits)
        figure = f"joints figure ({trace.n_joints} joints, {shown} velocity limits)"
    written = [args.out]
    if args.modes:
        plotting.plot_modes(trace, args.modes, title=title)
        written.append(args.modes)
    events = ", ".join(f"{k} {v:.3f} s" for k, v in plotting.event_times(trace).items()) or "none"
    print(f"{len(trace)} samples, t = {trace.t[0]:.3f} .. {trace.t[-1]:.3f} s; events: {events}; "
          f"{figure}; wrote {', '.join(written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
