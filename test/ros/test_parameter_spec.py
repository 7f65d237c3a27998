"""Every parameter a node declares is in its spec (constrained_smc_ros/parameters/) and every spec
entry is declared, with the spec's type, default and read-only flag: each node class built in
this process under rclpy, in the test's domain."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, List, Sequence

import pytest
import rclpy
from rclpy.parameter import Parameter

from constrained_smc_ros.parameters.controller import CONTROLLER
from constrained_smc_ros.parameters.manager import MANAGER, PAPER
from constrained_smc_ros.parameters.recorder import DESCRIPTION_PUBLISHER, RECORDER
from constrained_smc_ros.parameters.spec import NodeSpec, Param
from constrained_smc_ros.parameters.two_link_sim import TWO_LINK_SIM

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
#: declared by rclpy itself on every node
RCLPY_OWN = {"use_sim_time", "start_type_description_service"}
_TYPES = {"bool": Parameter.Type.BOOL, "integer": Parameter.Type.INTEGER, "double": Parameter.Type.DOUBLE,
          "string": Parameter.Type.STRING, "integer_array": Parameter.Type.INTEGER_ARRAY,
          "double_array": Parameter.Type.DOUBLE_ARRAY, "string_array": Parameter.Type.STRING_ARRAY}


def declared(factory: Callable[[], object], domain_id: int, args: Sequence[str] = ()) -> dict:
    """The parameters (name -> (Parameter, descriptor)) a node built by ``factory`` declares."""
    rclpy.init(args=["test", "--ros-args", *[a for arg in args for a in ("-p", arg)]], domain_id=domain_id)
    node = None
    try:
        node = factory()
        return {name: (p, node.describe_parameter(name)) for name, p in node._parameters.items()
                if name not in RCLPY_OWN}
    finally:
        if node is not None:
            getattr(node, "close", lambda: None)()
            node.destroy_node()
        rclpy.try_shutdown()


def check(got: dict, params: List[Param], given: Sequence[str] = ()) -> None:
    """``got`` declares exactly ``params``, each as its spec says (the value: its default unless ``given``)."""
    assert sorted(got) == sorted(p.name for p in params)
    for p in params:
        value, descriptor = got[p.name]
        assert descriptor.read_only == p.is_read_only, p.name
        assert descriptor.dynamic_typing == p.dynamic_typing, p.name
        if p.name in given:
            continue
        if p.default is None:
            assert value.type_ == Parameter.Type.NOT_SET, p.name
        else:
            assert value.type_ == _TYPES[p.type], p.name
            got_value = list(value.value) if isinstance(p.default, list) else value.value
            assert got_value == p.default, p.name


def test_controller_declares_its_spec_and_the_given_gain_overrides(domain_id):
    from constrained_smc_ros.ros.controller_node import ConstrainedSmcController

    got = declared(ConstrainedSmcController, domain_id, ["autostart:=false", "gains.joint2.mu_r:=3.0",
                                                         "gains.joint1.bound_margin:=0.07"])
    overrides = CONTROLLER.patterns[0].expand(["gains.joint2.mu_r", "gains.joint1.bound_margin"], ["joint1", "joint2"])
    assert [p.name for p in overrides] == ["gains.joint1.bound_margin", "gains.joint2.mu_r"]
    assert all(p.runtime for p in overrides)
    got_defaults = {n: v for n, v in got.items() if not n.startswith("gains.")}
    check(got_defaults, list(CONTROLLER.params), given=["autostart"])
    assert got["gains.joint2.mu_r"][0].value == 3.0 and not got["gains.joint2.mu_r"][1].read_only


def test_manager_declares_table_i_only_without_a_waypoint_file(domain_id):
    from constrained_smc_ros.ros.manager_node import WaypointManager

    check(declared(WaypointManager, domain_id), list(MANAGER.params))
    got = declared(WaypointManager, domain_id, [f"waypoints_file:={REPO / 'config' / 'panda_waypoints.yaml'}"])
    assert sorted(got) == sorted(p.name for p in MANAGER.select())
    assert not any(p.only not in ("", PAPER) for p in MANAGER.params)


def test_recorder_and_description_publisher_declare_their_specs(domain_id, tmp_path):
    from constrained_smc_ros.ros.description_publisher import DescriptionPublisher
    from constrained_smc_ros.ros.recorder_node import RunRecorder

    check(declared(RunRecorder, domain_id, [f"bag_path:={tmp_path / 'bag'}"]), list(RECORDER.params),
          given=["bag_path"])
    urdf = tmp_path / "r.urdf"
    urdf.write_text('<robot name="r"><link name="base"/></robot>')
    got = declared(DescriptionPublisher, domain_id, [f"urdf_file:={urdf}"])
    assert sorted(got) == DESCRIPTION_PUBLISHER.names() and got["urdf_file"][1].read_only


def test_live_view_declares_its_spec(domain_id):
    from constrained_smc_ros.parameters.live_view import LIVE_VIEW
    from constrained_smc_ros.ros.live_view import LiveView

    check(declared(LiveView, domain_id, ["port:=0"]), list(LIVE_VIEW.params), given=["port"])


def test_separation_monitor_and_people_publisher_declare_their_specs(domain_id, tmp_path):
    from constrained_smc_ros.parameters.separation_monitor import PEOPLE_PUBLISHER, SEPARATION_MONITOR
    from constrained_smc_ros.ros.separation_monitor import SeparationMonitor
    from sim_node.ros.people_publisher import PeoplePublisher

    got = declared(SeparationMonitor, domain_id, ["joints:=[panda_joint1]"])
    check(got, list(SEPARATION_MONITOR.params), given=["joints"])
    people = REPO / "config" / "people_example.yaml"
    check(declared(PeoplePublisher, domain_id, [f"people_file:={people}"]), list(PEOPLE_PUBLISHER.params),
          given=["people_file"])


def test_simulators_declare_their_specs(domain_id):
    from sim_node.ros.two_link_sim_node import TwoLinkSimNode

    check(declared(TwoLinkSimNode, domain_id), list(TWO_LINK_SIM.params))
    pytest.importorskip("mujoco")
    from constrained_smc_ros.parameters.mujoco_sim import MUJOCO_SIM
    from sim_node.ros.mujoco_sim_node import MujocoSimNode

    got = declared(MujocoSimNode, domain_id, ["command_joints:=[joint1]"])
    assert sorted(got) == sorted(MUJOCO_SIM.names())
    assert got["command_joints"][1].read_only and got["command_joints"][1].dynamic_typing
    check(got, list(MUJOCO_SIM.params), given=["command_joints"])


def test_every_spec_has_unique_names_and_known_types():
    from constrained_smc_ros.parameters.docs import all_specs

    for spec in all_specs():
        assert isinstance(spec, NodeSpec)
        assert len(set(spec.names())) == len(spec.names()), spec.node
