"""The run tests' bag check (system_util.assert_bag_holds_every_state) against bags made here: it
passes a complete bag, and fails on one state lost and on one state twice (its negative controls)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from system_util import assert_bag_holds_every_state

TS = get_typestore(Stores.ROS2_JAZZY)
T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 1_000_000


def _joint_state(stamp_ns: int):
    m = TS.types
    header = m["std_msgs/msg/Header"](stamp=m["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                                             nanosec=stamp_ns % 10**9),
                                      frame_id="")
    return m["sensor_msgs/msg/JointState"](header=header, name=["joint1", "joint2"],
                                           position=np.zeros(2), velocity=np.zeros(2), effort=np.zeros(2))


def _write(bag: Path, n: int, drop: Optional[int] = None, twice: Optional[int] = None,
           resent: Optional[int] = None) -> None:
    """``n`` joint states 1 ms apart and a sim_status every 100 of them, as the simulator counts
    them; the bag leaves out state ``drop`` or holds state ``twice`` twice; state ``resent`` is
    one the simulator sent twice (a paused world's republish) and counts so."""
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        js = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TS)
        st = w.add_connection("/sim_status", "std_msgs/msg/String", typestore=TS)
        t = T0_NS
        sent = again = 0
        for k in range(n):
            stamp = T0_NS + k * PERIOD_NS
            sent += 2 if k == resent else 1
            again += 1 if k == resent else 0
            copies: List[int] = [] if k == drop else [stamp] * (2 if k in (twice, resent) else 1)
            for s in copies:
                t += 1000
                w.write(js, t, TS.serialize_cdr(_joint_state(s), "sensor_msgs/msg/JointState"))
            if (k + 1) % 100 == 0:
                doc = {"joint_states_published": sent, "joint_states_republished": again,
                       "last_joint_state_stamp_ns": stamp}
                t += 1000
                w.write(st, t, TS.serialize_cdr(TS.types["std_msgs/msg/String"](data=json.dumps(doc)),
                                                "std_msgs/msg/String"))


def test_a_complete_bag_passes(tmp_path: Path) -> None:
    _write(tmp_path / "bag", 1000)
    # between the first status after the first state (state 100) and the last one (state 1000)
    assert assert_bag_holds_every_state(tmp_path / "bag") == 900


def test_a_lost_state_fails(tmp_path: Path) -> None:
    _write(tmp_path / "bag", 1000, drop=500)
    with pytest.raises(AssertionError, match="published 900 states between its statuses, the bag holds 899"):
        assert_bag_holds_every_state(tmp_path / "bag")


def test_a_state_recorded_twice_fails(tmp_path: Path) -> None:
    _write(tmp_path / "bag", 1000, twice=500)
    with pytest.raises(AssertionError, match="published 900 states between its statuses, the bag holds 901"):
        assert_bag_holds_every_state(tmp_path / "bag")


def test_a_state_the_simulator_sent_again_passes(tmp_path: Path) -> None:
    _write(tmp_path / "bag", 1000, resent=500)
    assert assert_bag_holds_every_state(tmp_path / "bag") == 901
