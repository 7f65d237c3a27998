"""The live view's pure parts: the telemetry record, the rate gate, the ros2msg schemas, the mesh
URIs and their files, the layout file and the paper robot's visual URDF."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.formats import foxglove_layout
from constrained_smc_ros.formats.live_telemetry import RateGate, channel_topic, ros2msg_schema, telemetry
from constrained_smc_ros.formats.urdf_assets import UrdfAssets, mesh_uris, resolve
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from constrained_smc_ros.parameters.checks import ParameterError
from constrained_smc_ros.parameters.live_view import LIVE_VIEW, live_view_config

REPO = Path(__file__).resolve().parents[2]


def _row(**values) -> list:
    return [float(values.get(f, 0.0)) for f in STATE_FIELDS]


def test_telemetry_gives_signed_bounds_and_manifolds_and_the_law_per_joint():
    state = _row(mode=1, l_upper=0.8, l_lower=0.5, eta_upper=0.7, eta_lower=0.4, tau=12.5) + _row(mode=2, tau=-3.0)
    rec = telemetry(state, len(STATE_FIELDS), ["a", "b"], [0.1, 0.2], [0.3, None], 5.25)
    assert rec["stamp_s"] == 5.25
    a, b = rec["joints"]
    assert a == {"name": "a", "q": 0.1, "qdot": 0.3, "bound_upper": 0.8, "bound_lower": -0.5, "eta_upper": 0.7,
                 "eta_lower": -0.4, "law": "c1", "tau": 12.5}
    assert (b["name"], b["law"], b["tau"], b["qdot"]) == ("b", "c2", -3.0, None)


def test_telemetry_names_unknown_rows_and_modes():
    rec = telemetry(_row(mode=7), len(STATE_FIELDS), [], [], [], 0.0)
    assert rec["joints"][0]["name"] == "joint1" and rec["joints"][0]["law"] == "unknown"
    assert rec["joints"][0]["q"] is None


def test_rate_gate_passes_one_event_per_period_and_counts_the_dropped():
    gate = RateGate(50.0)
    passed = [t for t in (k * 0.001 for k in range(1000)) if gate(t)]
    assert len(passed) == 50 and gate.dropped == 950
    every = RateGate(0.0)
    assert all(every(0.0) for _ in range(5))


def test_ros2msg_schema_holds_the_nested_definitions():
    text = ros2msg_schema("sensor_msgs/msg/JointState").decode()
    assert text.startswith("std_msgs/Header header\nstring[] name\n")
    assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
    assert channel_topic("/ns", "joint_states") == "/ns/joint_states"
    assert channel_topic("", "joint_states") == "/joint_states"
    assert channel_topic("/ns", "/diagnostics") == "/diagnostics"


def test_assets_serve_only_the_meshes_the_urdf_names(tmp_path):
    mesh = tmp_path / "pkg" / "meshes" / "a.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_bytes(b"solid a")
    (tmp_path / "secret").write_text("no")
    urdf = ('<robot name="r"><link name="l"><visual><geometry><mesh filename="package://pkg/meshes/a.stl"/>'
            '</geometry></visual></link></robot>')
    assert mesh_uris(urdf) == {"package://pkg/meshes/a.stl"}
    assets = UrdfAssets([tmp_path])
    assert assets("package://pkg/meshes/a.stl") is None  # no URDF yet
    assets.set_urdf(urdf)
    assert assets("package://pkg/meshes/a.stl") == b"solid a" and assets.served == 1
    assert assets("package://secret") is None
    assert resolve("package://pkg/../secret", [tmp_path]) is None
    assert resolve(f"file://{mesh}", []) == mesh


def test_live_view_config_checks_port_and_rates():
    values = {p.name: p.default for p in LIVE_VIEW.params}
    cfg = live_view_config(values)
    assert (cfg.host, cfg.port, cfg.rates_hz["joint_states"], cfg.package_roots) == ("localhost", 8765, 50.0, ())
    with pytest.raises(ParameterError, match="port"):
        live_view_config(dict(values, port=70000))
    with pytest.raises(ParameterError, match="telemetry_rate_hz"):
        live_view_config(dict(values, telemetry_rate_hz=-1.0))


def test_layout_file_is_the_generated_one():
    assert (REPO / "config" / "foxglove_layout.json").read_text() == foxglove_layout.render(2), (
        "run python -m constrained_smc_ros.formats.foxglove_layout")
    assert foxglove_layout.render(7).count(".tau") == 7


def test_visual_urdf_of_the_paper_robot_has_the_link_lengths_of_table_ii():
    p = TwoLinkParams()
    root = ET.parse(REPO / "config" / "two_link_visual.urdf").getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert joints["joint2"].find("origin").get("xyz") == f"{p.d1:g} 0 0"
    assert joints["payload_joint"].find("origin").get("xyz") == f"{p.d2:g} 0 0"
    lengths = [float(c.get("length")) for link in root.findall("link") if link.get("name") in ("link1", "link2")
               for c in link.iter("cylinder")]
    assert p.d1 in lengths and p.d2 in lengths
    assert root.find("link[@name='payload']/visual/geometry/sphere") is not None
