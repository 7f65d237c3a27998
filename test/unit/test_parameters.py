"""The parameter specs (constrained_smc_ros/parameters/): checks, the controller's and the
manager's checked configuration, the runtime-change check, and docs/parameters.md."""

from __future__ import annotations

import math

import pytest

from constrained_smc_ros.parameters import docs
from constrained_smc_ros.parameters.checks import (
    NON_NEGATIVE,
    POSITIVE,
    ParameterError,
    check_joints,
    check_per_joint,
    choice,
)
from constrained_smc_ros.parameters.controller import CONTROLLER, GAINS, PER_JOINT, ControllerConfig, controller_config
from constrained_smc_ros.parameters.manager import (
    MANAGER,
    PAPER,
    check_velocity_limits,
    manager_config,
    manager_position_range,
    manager_sequencer,
)
from constrained_smc_ros.parameters.shared import SMC_DEFAULTS
from constrained_smc_ros.parameters.spec import NodeSpec, Param


def defaults(spec: NodeSpec, only=None) -> dict:
    return {p.name: p.default for p in spec.params if only is None or p.only in only}


def test_checks_name_the_parameter_and_convert():
    assert POSITIVE("rate_hz", 500) == 500.0 and isinstance(POSITIVE("rate_hz", 500), float)
    assert NON_NEGATIVE("t", 0) == 0.0
    for check, bad in ((POSITIVE, 0.0), (POSITIVE, math.nan), (POSITIVE, "x"), (NON_NEGATIVE, -1e-9)):
        with pytest.raises(ParameterError, match="parameter 'p'"):
            check("p", bad)
    trigger = choice("'timer' or 'state'", "timer", "state")
    assert trigger("trigger", "state") == "state"
    with pytest.raises(ParameterError, match="parameter 'trigger' must be 'timer' or 'state', got 'x'"):
        trigger("trigger", "x")
    with pytest.raises(ParameterError, match="duplicate"):
        check_joints("joints", ["a", "a"])
    assert check_per_joint("max_velocity", [2.0], 3) == [2.0, 2.0, 2.0]


def test_param_descriptor_rules():
    assert Param("x", "double", 1.0, "d").dynamic_typing and Param("x", "double", 1.0, "d").is_read_only
    assert not Param("n", "integer", 1, "d").dynamic_typing
    assert not Param("x", "double", 1.0, "d", runtime=True).is_read_only
    assert not Param("x", "double", 1.0, "d", read_only=False, dynamic=False).dynamic_typing
    with pytest.raises(ValueError):
        Param("x", "float", 1.0, "d")
    with pytest.raises(ValueError):
        Param("x", "double", 1.0, "d", runtime=True, read_only=True)
    with pytest.raises(ValueError, match="twice"):
        NodeSpec("n", "m", (Param("x", "bool", True, "d"), Param("x", "bool", True, "d")))


def test_controller_defaults_give_the_paper_configuration():
    cfg = controller_config(defaults(CONTROLLER))
    assert isinstance(cfg, ControllerConfig)
    assert cfg.kind == "two_link" and cfg.joints == ("joint1", "joint2") and cfg.rate == 1000.0
    assert len(cfg.smc) == 2 and cfg.smc[0].mu_r == SMC_DEFAULTS["mu_r"]
    assert cfg.timer_period == 1e-3 and cfg.stale_steps == 50 and not cfg.trigger_state
    assert cfg.limits == (0.0, 0.0) and cfg.required == ("velocity_bounds",)
    assert cfg.validity_cap == pytest.approx(0.0 + 1e-3 + 0.001)
    with pytest.raises(Exception):
        cfg.rate = 2.0  # frozen


def test_controller_state_trigger_runs_the_watchdog_at_5_ms():
    cfg = controller_config({**defaults(CONTROLLER), "trigger": "state"})
    assert cfg.trigger_state and cfg.timer_period == 0.005 and cfg.stale_steps == 10


@pytest.mark.parametrize("name,value,word", [
    ("mu_r", -1.0, "mu_r"), ("mu_c", "abc", "mu_c"), ("gamma_min", 3.0, "gamma_min"), ("a0", 10.0, "a0"),
    ("rate_hz", 0.0, "rate_hz"), ("state_timeout", -0.5, "state_timeout"), ("joints", ["a", "b", "c"], "joints"),
    ("max_velocity", [1.0, -2.0], "max_velocity"), ("model", "pinocchio", "model"), ("armature", [0.5], "armature"),
    ("effort_limits", "urdf", "effort_limits"), ("effort_limits", [50.0, 0.0], "effort_limits"),
    ("trigger", "sometimes", "trigger"), ("state_publish_divider", 0, "state_publish_divider"),
    ("required_bound_sources", ["bounds"], "required_bound_sources"), ("actuation_delay", 0.5, "actuation_delay"),
    ("actuation_delay_min", 0.01, "actuation_delay_min"), ("uncertainty.samples", 0, "uncertainty.samples"),
    ("robustness_check", "maybe", "robustness_check"), ("model.b1", -1.0, "model.b1"),
])
def test_controller_config_names_the_bad_parameter(name, value, word):
    with pytest.raises(ParameterError) as err:
        controller_config({**defaults(CONTROLLER), name: value})
    assert f"'{word}" in str(err.value)


def test_gain_overrides_are_per_joint_and_named():
    over = GAINS.expand(["gains.joint2.psi_max", "other.x"], ["joint1", "joint2"])
    assert [(p.name, p.default, p.runtime) for p in over] == [("gains.joint2.psi_max", 1.0, True)]
    with pytest.raises(ParameterError, match=r"parameter 'gains.joint3.psi_max': per-joint overrides"):
        GAINS.expand(["gains.joint3.psi_max"], ["joint1", "joint2"])
    with pytest.raises(ParameterError, match="gains.joint1.mu_x"):
        GAINS.expand(["gains.joint1.mu_x"], ["joint1", "joint2"])
    values = {**defaults(CONTROLLER), "gains.joint2.psi_max": 2.5, "gains.joint1.bound_margin": 0.1}
    cfg = controller_config(values, ["gains.joint2.psi_max", "gains.joint1.bound_margin"])
    assert [p.psi_max for p in cfg.smc] == [1.0, 2.5] and cfg.margin[0] == 0.1
    assert cfg.overridden == {("joint2", "psi_max"), ("joint1", "bound_margin")}
    with pytest.raises(ParameterError, match=r"parameter 'psi_max' \(joint joint2\)"):
        controller_config({**values, "gains.joint2.psi_max": -1.0}, ["gains.joint2.psi_max"])


def test_runtime_changes_only_of_runtime_parameters():
    runtime = {p.name for p in CONTROLLER.params if p.runtime}
    assert runtime == set(PER_JOINT) | {"max_velocity", "fallback_velocity_bound"}
    assert CONTROLLER.runtime_problem(["mu_r", "max_velocity"]) is None
    assert CONTROLLER.runtime_problem(["gains.joint1.mu_r"], ["gains.joint1.mu_r"]) is None
    assert CONTROLLER.runtime_problem(["rate_hz", "mu_r"]) == "parameter(s) ['rate_hz'] can only be set at start-up"
    assert all(not p.runtime and p.is_read_only for p in CONTROLLER.params if p.name not in runtime)


def test_manager_config_table_i_and_file():
    cfg = manager_config(defaults(MANAGER))
    joints, seq = manager_sequencer(cfg)
    assert joints == ["joint1", "joint2"] and [w.name for w in seq.waypoints] == ["A", "B", "C"]
    with pytest.raises(ParameterError, match="'switch_distance'"):
        manager_config({**defaults(MANAGER), "switch_distance": 0.0})
    with pytest.raises(ParameterError, match="'waypoint_names'"):
        manager_config({**defaults(MANAGER), "waypoint_names": ["A"]})
    with pytest.raises(ParameterError, match="'bounds_"):
        manager_config({**defaults(MANAGER), "bounds_latency_s": 0.1})
    cfg = manager_config({**defaults(MANAGER, ("",)), "waypoints_file": "config/panda_waypoints.yaml"})
    assert cfg.paper is None
    joints, seq = manager_sequencer(cfg)
    assert len(joints) == 7
    with pytest.raises(ParameterError, match="'joints'"):
        manager_sequencer(manager_config({**defaults(MANAGER, ("",)), "waypoints_file": "config/panda_waypoints.yaml",
                                          "joints": ["a"]}))
    assert {p.only for p in MANAGER.params} == {"", PAPER}


def test_velocity_limits_zero_is_none():
    assert check_velocity_limits(None, 2) is None and check_velocity_limits([], 2) is None
    assert check_velocity_limits([1, 0], 2) == [1.0, math.inf]
    with pytest.raises(ParameterError, match="'velocity_limits'"):
        check_velocity_limits([1.0], 2)


def test_docs_parameters_md_is_the_generated_text():
    assert docs.DOC.read_text() == docs.render(), "run: python -m constrained_smc_ros.parameters.docs"
    text = docs.render()
    for spec in docs.all_specs():
        assert f"## {spec.node}" in text
        for p in spec.params:
            assert f"| `{p.name}` |" in text


def test_docs_check_reports_a_difference(tmp_path, capsys):
    path = tmp_path / "parameters.md"
    assert docs.main(["--path", str(path)]) == 0 and docs.main(["--check", "--path", str(path)]) == 0
    path.write_text(path.read_text().replace("| `rate_hz` |", "| `rate` |"))
    assert docs.main(["--check", "--path", str(path)]) == 1
    assert "differs" in capsys.readouterr().out


def test_simulator_recorder_and_description_configs():
    from constrained_smc_ros.parameters.recorder import (
        DESCRIPTION_PUBLISHER,
        RECORDER,
        description_urdf_file,
        recorder_config,
    )
    from constrained_smc_ros.parameters.two_link_sim import TWO_LINK_SIM_PARAMS, two_link_sim_config

    own = {p.name: p.default for p in TWO_LINK_SIM_PARAMS}
    cfg = two_link_sim_config(own)
    assert cfg.joints == ("joint1", "joint2") and cfg.plant_step == 1e-4 and cfg.payload_sign == 1.0
    assert cfg.friction_viscous == 0.2 and cfg.friction_static == 0.4
    for name, value in (("plant_step", 2e-4), ("payload_sign", 2.0), ("friction.f_v", -1.0), ("joints", ["j", "j"]),
                        ("initial_positions", [0.0]), ("model.b1", 0.0)):
        with pytest.raises(ParameterError, match=f"'{name}"):
            two_link_sim_config({**own, name: value})
    rec = recorder_config({p.name: p.default for p in RECORDER.params})
    assert rec.bag_path == "" and rec.stats_period_s == 1.0 and rec.wait_for_topics == ()
    with pytest.raises(ParameterError, match="'urdf_file' is required"):
        description_urdf_file({p.name: p.default for p in DESCRIPTION_PUBLISHER.params})


def test_mujoco_sim_config_checks_what_needs_no_model():
    pytest.importorskip("mujoco")
    from constrained_smc_ros.parameters.mujoco_sim import MUJOCO_SIM_PARAMS, mujoco_sim_config

    own = {**{p.name: p.default for p in MUJOCO_SIM_PARAMS}, "command_joints": ["a", "b"]}
    cfg = mujoco_sim_config(own)
    assert cfg.command_joints == ("a", "b") and cfg.q0 == () and cfg.timestep == 1e-3
    assert mujoco_sim_config({**own, "command_joints": "a", "initial_positions": [0.5]}).q0 == (0.5,)
    for changes, word in (({"command_joints": None}, "command_joints"), ({"initial_positions": [1.0]}, "initial_"),
                          ({"initial_positions": ["x", 1]}, "initial_"),
                          ({"robot_description": "<robot/>", "mjcf_file": "m.xml"}, "robot_description")):
        with pytest.raises(ParameterError, match=f"'{word}"):
            mujoco_sim_config({**own, **changes})


def test_manager_position_ranges_refuse_goals_outside_and_track_margins():
    from constrained_smc_ros.core.run_monitor import RunMonitor, status_document

    file = {**defaults(MANAGER, ("",)), "waypoints_file": "config/panda_waypoints.yaml"}
    lower = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
    upper = [2.8973, 1.7628, 2.8973, -1.9, 2.8973, 3.7525, 0.0]  # joint4 up to -1.9 (B: -1.8); joint7: none
    cfg = manager_config({**file, "position_lower": lower, "position_upper": upper})
    joints, seq = manager_sequencer(cfg)
    with pytest.raises(ParameterError, match=r"'waypoints_file': waypoint B: panda_joint4 = -1.8 rad is outside "
                                             r"its range \[-3.0718, -1.9\] rad less the margin 0.005 rad"):
        manager_position_range(cfg, joints, seq)
    upper[3] = -0.0698
    upper[6] = lower[6]  # lower >= upper: no range for joint7
    cfg = manager_config({**file, "position_lower": lower, "position_upper": upper})
    rng = manager_position_range(cfg, joints, seq)
    assert rng.limited == (0, 1, 2, 3, 4, 5)
    monitor = RunMonitor(7)
    monitor.watch_positions(rng)
    monitor.update_positions(seq.waypoints[1].q)
    monitor.update_positions([0.0, 0.0, 0.0, -0.1, 0.0, 0.0, 5.0])
    doc = status_document("done", seq, monitor, joints=joints, distance=0.0, t_s=1.0, t0_stamp_s=0.0,
                          waypoints_file="f", rejected=0, simulator=None, bounds_sent={}, bounds_per_s=None)
    assert doc["min_position_margin_rad"][3] == pytest.approx(0.0302) and doc["min_position_margin_rad"][6] is None
    assert doc["min_position_margin_rad"][0] == pytest.approx(2.2973)
    assert manager_position_range(manager_config(file), joints, seq) is None
    with pytest.raises(ParameterError, match="go together"):
        manager_config({**file, "position_lower": lower})
    with pytest.raises(ParameterError, match="7 finite positions"):
        manager_position_range(manager_config({**file, "position_lower": lower[:6], "position_upper": upper}),
                               joints, seq)
