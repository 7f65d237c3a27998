"""Tests of the joint-space waypoint file: its check and its reading
(constrained_smc_ros.formats.waypoint_file)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from constrained_smc_ros.core.sequencers import Payload
from constrained_smc_ros.formats.waypoint_file import load_joint_waypoints, parse_joint_waypoints
from constrained_smc_ros.models.presets import robots_dir

JOINTS3 = ["a1", "a2", "a3"]


def doc3(**changes) -> dict:
    """A valid 3-joint file as parsed YAML, with top-level keys replaced (None: removed)."""
    d = {
        "joints": list(JOINTS3),
        "start": [0.0, 0.5, -0.5],
        "tolerance_rad": 0.01,
        "funnel": {"a": 26.26, "b": 10.0},
        "waypoints": [
            {"name": "B", "positions": [0.5, 0.0, 0.0], "payload": {"link": "tool", "mass_kg": 2.0}},
            {"name": "C", "positions": [0.0, -0.5, 0.5]},
        ],
    }
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    return d


def test_parse_a_valid_file() -> None:
    task = parse_joint_waypoints(doc3(), "f.yaml")
    assert task.joints == tuple(JOINTS3) and task.start == (0.0, 0.5, -0.5)
    assert task.tolerance_rad == 0.01 and (task.funnel_a, task.funnel_b) == (26.26, 10.0)
    assert [g.name for g in task.goals] == ["B", "C"] and task.goals[1].q == (0.0, -0.5, 0.5)
    assert task.payload == Payload("B", (0.0, 0.0, -2.0 * 9.81), "tool", 2.0)
    assert task.source == "f.yaml"
    assert parse_joint_waypoints(doc3(funnel={"a": 0, "b": 1})).funnel_a == 0.0  # ints, a = 0: constant bound


WP = doc3()["waypoints"]


@pytest.mark.parametrize("changes, match", [
    ({"joints": None}, r"missing key 'joints' in the file"),
    ({"funnel": {"a": 1.0}}, r"missing key 'funnel.b' in 'funnel'"),
    ({"waypoints": [{"name": "B"}]}, r"missing key 'waypoints\[0\].positions'"),
    ({"extra": 1}, r"key '<top level>' has unknown keys \['extra'\]"),
    ({"funnel": {"a": 1.0, "b": 2.0, "c": 3.0}}, r"'funnel' has unknown keys \['c'\]"),
    ({"waypoints": [{**WP[1], "speed": 1}]}, r"'waypoints\[0\]' has unknown keys \['speed'\]"),
    ({"waypoints": [{**WP[1], "payload": {"link": "x", "mass_kg": 1.0, "at": 1}}]},
     r"'waypoints\[0\].payload' has unknown keys \['at'\]"),
    ({"start": [0.0, 0.0]}, r"'start' must have 3 values"),
    ({"waypoints": [{"name": "B", "positions": [0.0] * 4}]}, r"'waypoints\[0\].positions' must have 3 values"),
    ({"start": [0.0, math.nan, 0.0]}, r"'start\[1\]' must be finite"),
    ({"waypoints": [{"name": "B", "positions": [0.0, math.inf, 0.0]}]},
     r"'waypoints\[0\].positions\[1\]' must be finite"),
    ({"start": [0.0, "x", 0.0]}, r"'start\[1\]' must be a number"),
    ({"start": [0.0, True, 0.0]}, r"'start\[1\]' must be a number"),
    ({"tolerance_rad": "1e-2"}, r"'tolerance_rad' must be a number.*write 1.0e-2"),
    ({"tolerance_rad": 0.0}, r"'tolerance_rad' must be > 0"),
    ({"tolerance_rad": -0.01}, r"'tolerance_rad' must be > 0"),
    ({"funnel": {"a": -1.0, "b": 10.0}}, r"'funnel.a' must be >= 0"),
    ({"funnel": {"a": 1.0, "b": 0.0}}, r"'funnel.b' must be > 0"),
    ({"funnel": [1.0, 2.0]}, r"'funnel' must be a mapping"),
    ({"waypoints": [WP[1], {**WP[1]}]}, r"'waypoints\[1\].name' repeats the waypoint name 'C'"),
    ({"waypoints": [WP[0], {**WP[1], "payload": {"link": "x", "mass_kg": 1.0}}]},
     r"'waypoints\[1\].payload' is a second payload \(the first is at 'B'\)"),
    ({"waypoints": [{**WP[1], "payload": {"link": "x", "mass_kg": 0.0}}]},
     r"'waypoints\[0\].payload.mass_kg' must be > 0"),
    ({"waypoints": [{**WP[1], "payload": {"link": "", "mass_kg": 1.0}}]},
     r"'waypoints\[0\].payload.link' must be a non-empty"),
    ({"waypoints": []}, r"'waypoints' must be a non-empty list"),
    ({"waypoints": [{"name": "start", "positions": [0.0] * 3}]}, r"'waypoints\[0\].name' must not be 'start'"),
    ({"joints": ["a1", "a1", "a3"]}, r"'joints' names joints more than once: \['a1'\]"),
    ({"joints": []}, r"'joints' must be a non-empty list"),
    ({"joints": ["a1", 2, "a3"]}, r"'joints\[1\]' must be a non-empty string"),
])
def test_parse_errors_name_the_file_and_the_key(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match) as exc:
        parse_joint_waypoints(doc3(**changes), "my/file.yaml")
    assert str(exc.value).startswith("my/file.yaml: ")


def test_parse_rejects_a_non_mapping() -> None:
    with pytest.raises(ValueError, match="f.yaml: key '<top level>' must be a mapping"):
        parse_joint_waypoints([1, 2], "f.yaml")


def test_load_file_errors(tmp_path) -> None:
    with pytest.raises(ValueError, match="missing.yaml: cannot read the waypoint file"):
        load_joint_waypoints(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: [a, b\n")
    with pytest.raises(ValueError, match="bad.yaml: not valid YAML"):
        load_joint_waypoints(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ValueError, match="empty.yaml: key '<top level>' must be a mapping"):
        load_joint_waypoints(empty)
    nan = tmp_path / "nan.yaml"
    nan.write_text("joints: [a]\nstart: [.nan]\ntolerance_rad: 0.01\nfunnel: {a: 1.0, b: 1.0}\n"
                   "waypoints: [{name: B, positions: [0.0]}]\n")
    with pytest.raises(ValueError, match=r"nan.yaml: key 'start\[0\]' must be finite"):
        load_joint_waypoints(nan)


URDF_DIR = robots_dir()


@pytest.mark.parametrize("name, urdf, n, link, mass", [
    ("panda_waypoints.yaml", "panda_description/urdf/panda.urdf", 7, "panda_link8", 2.0),
    ("ur5_waypoints.yaml", "ur_description/urdf/ur5_robot.urdf", 6, "tool0", 3.0),
])
def test_preset_files_fit_their_urdf(name: str, urdf: str, n: int, link: str, mass: float) -> None:
    """Each preset: the paper's funnel and 1 cm tolerance, joints of the URDF within their limits
    with a margin, every joint moving 0.3 to 1 rad per segment, the payload at B on a URDF link."""
    task = load_joint_waypoints(Path(__file__).resolve().parents[2] / "config" / name)
    assert len(task.joints) == n and (task.funnel_a, task.funnel_b, task.tolerance_rad) == (26.26, 10.0, 0.01)
    assert task.payload == Payload("B", (0.0, 0.0, -mass * 9.81), link, mass)
    assert 2 <= len(task.goals) <= 3 and task.goals[0].name == "B"
    path = URDF_DIR / urdf
    root = ET.parse(path).getroot()
    limits = {j.get("name"): (float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
              for j in root.findall("joint") if j.find("limit") is not None}
    assert link in {ln.get("name") for ln in root.findall("link")}
    points = [task.start] + [g.q for g in task.goals]
    for p in points:
        for joint, q in zip(task.joints, p):
            lo, hi = limits[joint]
            assert lo + 0.3 <= q <= hi - 0.3, (joint, q, lo, hi)
    for a, b in zip(points, points[1:]):
        assert all(0.3 - 1e-9 <= abs(y - x) <= 1.0 + 1e-9 for x, y in zip(a, b)), (a, b)
