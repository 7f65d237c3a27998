"""The Foxglove layout of the live view (``config/foxglove_layout.json``), built with the SDK's
``foxglove.layouts``: the 3D panel with the arm (the URDF from ``/robot_description``, its joints
from ``/joint_states``), one plot per joint of qdot against its bounds (dashed) and eta, the
torques, and the diagnostics.  It names only channels the live view advertises
(:mod:`constrained_smc_ros.formats.live_telemetry`).

    python -m constrained_smc_ros.formats.foxglove_layout                 # the paper's 2 joints
    python -m constrained_smc_ros.formats.foxglove_layout --joints 7 --out panda_layout.json

No ROS in this module.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import List, Optional

import foxglove.layouts as fl

from constrained_smc_ros.formats.live_telemetry import DESCRIPTION_TOPIC, TELEMETRY_TOPIC, channel_topic

LAYOUT = Path(__file__).resolve().parents[2] / "config" / "foxglove_layout.json"
_JOINT_STATES = channel_topic("", "joint_states")
_DESCRIPTION = channel_topic("", DESCRIPTION_TOPIC[0])


def _joint_plot(k: int) -> fl.PlotPanel:
    """qdot of joint ``k`` (0-based) between its bounds, with the manifolds eta (rad/s)."""
    row = f"{TELEMETRY_TOPIC}.joints[{k}]"
    series = [fl.PlotSeries(value=f"{row}.qdot", label="qdot", color="#1f77b4"),
              fl.PlotSeries(value=f"{row}.bound_upper", label="bound upper", color="#d62728", line_style="dashed"),
              fl.PlotSeries(value=f"{row}.bound_lower", label="bound lower", color="#d62728", line_style="dashed"),
              fl.PlotSeries(value=f"{row}.eta_upper", label="eta upper", color="#2ca02c"),
              fl.PlotSeries(value=f"{row}.eta_lower", label="eta lower", color="#2ca02c")]
    return fl.PlotPanel(title=f"joint {k + 1}: qdot, bounds, eta (rad/s)",
                        config=fl.PlotConfig(paths=series, show_legend=True, following_view_width=15.0))


def layout(joints: int = 2) -> fl.Layout:
    """The layout for ``joints`` controlled joints."""
    three_d = fl.ThreeDeePanel(title="arm", config=fl.ThreeDeeConfig(
        topics={_DESCRIPTION: fl.BaseRendererUrdfTopicSettings(
            visible=True, control_mode="jointStates", joint_states_topic=_JOINT_STATES)}))
    torques = fl.PlotPanel(title="torques (N m)", config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{TELEMETRY_TOPIC}.joints[{k}].tau", label=f"tau {k + 1}") for k in range(joints)],
        show_legend=True, following_view_width=15.0))
    diagnostics = fl.DiagnosticsSummaryPanel(title="diagnostics", config=fl.DiagnosticsSummaryConfig(
        topic_to_render="/diagnostics", sort_by_level=True))
    plots = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=_joint_plot(k)) for k in range(joints)])
    right = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=torques),
                                                         fl.SplitItem(content=diagnostics)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(proportion=2, content=plots),
        fl.SplitItem(proportion=1, content=right)]))


def render(joints: int = 2) -> str:
    """The layout as indented JSON text (a trailing newline)."""
    return json.dumps(json.loads(layout(joints).to_json()), indent=2) + "\n"


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--joints", type=int, default=2, help="controlled joints (default 2: the paper's arm)")
    parser.add_argument("--out", type=Path, default=LAYOUT)
    args = parser.parse_args(argv)
    args.out.write_text(render(args.joints))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
