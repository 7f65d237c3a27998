"""Plot a run: ``python -m constrained_smc_ros.plot_run BAG --out fig2.png [--modes modes.png]``.

``BAG`` is a rosbag2 directory (or ``.mcap`` file) written by ``run_recorder``; with ``--offline``
the paper's scenario is simulated instead (no ROS).  The format follows the extension of the
output file (png, svg, pdf).  ``--save-bag DIR`` with ``--offline`` also writes the offline run as a
bag with the topics of a ROS run, to open in Foxglove or PlotJuggler.
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional

from rosbags.rosbag2 import ReaderError

from . import plotting
from .trace import Trace


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    ap = argparse.ArgumentParser(prog="python -m constrained_smc_ros.plot_run", description=__doc__.split("\n")[0])
    ap.add_argument("bag", nargs="?", help="rosbag2 directory or .mcap file of a run")
    ap.add_argument("--offline", action="store_true", help="simulate the paper's scenario instead of reading a bag")
    ap.add_argument("--out", default="fig2.png", help="Fig. 2 output file (.png, .svg, .pdf); default fig2.png")
    ap.add_argument("--modes", metavar="FILE", help="also write the sliding-variable / mode figure")
    ap.add_argument("--grid", choices=("joint_states", "controller_state"), default="joint_states",
                    help="bag only: one sample per joint_states (default) or per controller_state message")
    ap.add_argument("--window", choices=("run", "all"), default="run",
                    help="bag only: 'run' = from 'running' to the last waypoint (default), 'all' = whole bag")
    ap.add_argument("--namespace", default=None, help="bag only: robot namespace if the bag holds several")
    ap.add_argument("--save-bag", metavar="DIR", help="offline only: also write the run as an MCAP bag")
    ap.add_argument("--title", default=None, help="figure title (default: the source)")
    return ap


def load(args: argparse.Namespace) -> Trace:
    """The trace the arguments name (offline run or bag)."""
    if args.offline:
        from sim_node.offline import ScenarioConfig, run_scenario

        _, trace = run_scenario(ScenarioConfig(record=True))
        assert trace is not None
        if args.save_bag:
            from .bag_io import write_trace_bag

            write_trace_bag(trace, args.save_bag)
        return trace
    from .bag_io import read_trace

    return read_trace(args.bag, grid=args.grid, window=args.window, namespace=args.namespace)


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
    except (OSError, ValueError, ReaderError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    title = args.title if args.title is not None else ("offline scenario" if args.offline else str(args.bag))
    plotting.plot_fig2(trace, args.out, title=title)
    written = [args.out]
    if args.modes:
        plotting.plot_modes(trace, args.modes, title=title)
        written.append(args.modes)
    events = ", ".join(f"{k} {v:.3f} s" for k, v in plotting.event_times(trace).items()) or "none"
    print(f"{len(trace)} samples, t = {trace.t[0]:.3f} .. {trace.t[-1]:.3f} s; events: {events}; "
          f"wrote {', '.join(written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
