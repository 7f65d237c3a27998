"""Issue 11 item 5: the controller and the robot on two hosts.

Two network namespaces joined by a veth pair stand for two machines: the simulated robot on one
(``sync: realtime``, it never waits for the controller), the controller, the manager and a
recorder on the other.  DDS goes over UDP between them (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: no
shared memory across machines), and discovery is set up as across machines: the same
``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and the other host in
``ROS_STATIC_PEERS`` (it works without multicast too).  Both namespaces share this machine's
clock, as two hosts synchronised by PTP or chrony would.  Skipped where network namespaces
cannot be created (not root, no iproute2).
"""

from __future__ import annotations

import math
import statistics

import pytest

from constrained_smc_ros.analysis.bag_reader import diagnostic_values
from netns_util import netns_unavailable, two_hosts
from rosutil import NodeProcess, ros_env
from system_util import bag_joint_states, fifo_allowed, funnel_ratios, read_summary

pytestmark = pytest.mark.ros

WHY_NOT = netns_unavailable()


def _host_env(domain_id: int, log_dir, peer) -> dict:
    return ros_env(domain_id, log_dir, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                        "ROS_STATIC_PEERS": peer.address,
                                        "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"})


@pytest.mark.skipif(WHY_NOT is not None, reason=f"two hosts need network namespaces: {WHY_NOT}")
def test_paper_scenario_across_two_hosts_in_realtime(domain_id, tmp_path):
    summary = tmp_path / "summary.json"
    bag = tmp_path / "bag"
    procs = []
    with two_hosts(domain_id) as (robot, pc):
        robot_env = _host_env(domain_id, tmp_path, pc)
        pc_env = _host_env(domain_id, tmp_path, robot)
        try:
            procs.append(NodeProcess.module("recorder", "constrained_smc_ros.ros.recorder_node", pc_env, tmp_path,
                                            ["-p", f"bag_path:={bag}",
                                             "-p", "wait_for_topics:=[joint_states, /diagnostics]"],
                                            prefix=pc.exec_prefix()))
            # the controller and the drive at SCHED_FIFO 10 where allowed, as the launch scripts run them
            rt = ["chrt", "-f", "10"] if fifo_allowed() else []
            procs.append(NodeProcess.module("sim", "sim_node.ros.two_link_sim_node", robot_env, tmp_path,
                                            ["-p", "sync:=realtime"], prefix=[*robot.exec_prefix(), *rt]))
            procs.append(NodeProcess.module("controller", "constrained_smc_ros.ros.controller_node", pc_env, tmp_path,
                                            # across the link ~1 ms of transport; the validity's
                                            # cap 2 ms above the default: fewer expiries on a loaded
                                            # host (the hold itself keeps the bound)
                                            ["-p", "delay_compensation:=true", "-p", "actuation_delay:=0.001",
                                             "-p", "command_validity_margin:=0.003"],
                                            prefix=[*pc.exec_prefix(), *rt]))
            manager = NodeProcess.module("manager", "constrained_smc_ros.ros.manager_node", pc_env, tmp_path,
                                         ["-p", f"summary_path:={summary}", "-p", "min_subscribers:=2"],
                                         prefix=pc.exec_prefix())
            procs.append(manager)
            rc = manager.wait(timeout=150)
            assert rc == 0, manager.output()[-3000:]
        finally:
            for p in reversed(procs):
                p.stop()
                p.close()
    s = read_summary(summary)
    # every waypoint reached across the link, and every recorded joint state under the funnel
    assert set(s["reached"]) == {"B", "C"} and s["state"] == "done" and s["completed"], s
    rows = bag_joint_states(bag)
    ratios, reached, _ = funnel_ratios(rows)
    assert len(rows) > 5000 and reached == ["B", "C"], (len(rows), reached)
    assert max(ratios) < 1.0, f"max |qdot_j|/l_j = {ratios} over {len(rows)} recorded states"
    assert s["simulator"]["sync"] == "realtime", s["simulator"]
    diags = [v for _, v in diagnostic_values(bag) if v.get("delay_compensation") == "true"]
    medians = [float(v["state_stamp_age_median_ms"]) for v in diags if v.get("state_stamp_age_median_ms") != "nan"]
    worst = [float(v["state_stamp_age_max_ms"]) for v in diags if v.get("state_stamp_age_max_ms") != "nan"]
    assert medians and all(math.isfinite(x) for x in medians + worst)
    # the controller measures a positive age by the stamps of the other host (the clocks agree)
    assert statistics.median(medians) > 0.05 and min(medians) >= 0.0, medians
    print(f"two hosts: B {s['reached']['B']} s, C {s['reached']['C']} s, max |qdot|/l {[round(r, 4) for r in ratios]}, "
          f"expiries {s['simulator']['command_expiries']}; "
          f"state age by stamp at the controller: median of the 1 s medians {statistics.median(medians):.3f} ms, "
          f"max {max(worst):.3f} ms")
