"""The waypoint manager's run monitor and status document (core/run_monitor.py)."""

from __future__ import annotations

import math

from constrained_smc_ros.core.paper import PAPER_WAYPOINTS
from constrained_smc_ros.core.run_monitor import RunMonitor, start_offset, status_document
from constrained_smc_ros.core.sequencers import WaypointSequencer, make_waypoints
from constrained_smc_ros.models.two_link_equations import TwoLinkParams


def test_ratios_against_the_lower_of_bound_and_limit_and_peaks():
    m = RunMonitor(2, [1.0, math.inf])
    m.update([2.0, 2.0], [0.5, -1.0], None)
    m.update([2.0, 2.0], [0.2, 0.1], [3.0, -4.0])
    m.update([2.0, 2.0], [0.0, 0.0], [math.nan, 9.0])  # a non-finite effort is not counted
    assert m.max_ratio == [0.5, 0.5] and m.peak_velocity == [0.5, 1.0] and m.peak_torque == [3.0, 4.0]
    assert m.ratios_text() == "0.500, 0.500"


def test_start_offset_warns_beyond_the_tolerance():
    assert start_offset([0.0, 0.0], [0.01, -0.04], ["a", "b"]) is None
    assert "0.100 rad from the start waypoint at joint b" in start_offset([0.0, 0.0], [0.01, 0.1], ["a", "b"])


def test_status_document_keys():
    model = TwoLinkParams()
    seq = WaypointSequencer(make_waypoints(PAPER_WAYPOINTS, model), model, 0.005, "B")
    m = RunMonitor(2)
    doc = status_document("waiting", seq, m, joints=["joint1", "joint2"], distance=math.nan, t_s=0.0,
                          t0_stamp_s=None, waypoints_file="", rejected=0, simulator=None,
                          bounds_sent={"start": 1}, bounds_per_s=None)
    assert doc["state"] == "waiting" and doc["active"] == "B" and doc["waypoints"] == ["B", "C"]
    assert doc["distance_m"] is None and doc["waypoint_space"] == "cartesian" and doc["waypoints_file"] is None
    assert doc["completed"] is False and doc["peak_torque_nm"] is None and doc["velocity_limits_rad_s"] is None
    assert doc["max_velocity_ratio_by_joint"] == {"joint1": 0.0, "joint2": 0.0}
    assert doc["velocity_bounds_sent"] == {"start": 1} and doc["payload_at"] == "B"
