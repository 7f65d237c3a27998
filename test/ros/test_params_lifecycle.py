"""Issue 4, parameters, lifecycle and shutdown: bad values at start-up and at runtime (through
the parameter services), runtime gain changes, lifecycle transitions (lifecycle_msgs services),
SIGINT/SIGTERM.  Real node processes, one domain per test."""

from __future__ import annotations

import math
import signal
import time
from typing import List, Tuple

import pytest
from lifecycle_msgs.msg import Transition
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from sensor_msgs.msg import JointState

from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.models.two_link_equations import gravity
from controller_harness import (
    CONTROLLER,
    MODEL,
    NODE,
    SIM,
    Q,
    Robot,
    all_finite_commands,
    assert_close,
    call,
    change_state,
    close_all,
    expected_tau,
    running,
    start_controller,
    state_label,
)
from rosutil import PYTHON, REPO, NodeProcess, Probe, wait_for
from system_util import joint_state_row, start_system

pytestmark = pytest.mark.ros

MANAGER = "constrained_smc_ros.ros.manager_node"


def param(name: str, value) -> Parameter:
    v = ParameterValue()
    if isinstance(value, bool):
        v.type, v.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, int):
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    else:
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, list(value)
    return Parameter(name=name, value=v)


def set_params(robot: Robot, *pairs, atomic: bool = False):
    if atomic:
        return [call(robot, SetParametersAtomically, NODE + "/set_parameters_atomically",
                     SetParametersAtomically.Request(parameters=[param(n, v) for n, v in pairs])).result]
    return call(robot, SetParameters, NODE + "/set_parameters",
                SetParameters.Request(parameters=[param(n, v) for n, v in pairs])).results


def get_double(robot: Robot, name: str) -> float:
    return (
        call(robot, GetParameters, NODE + "/get_parameters", GetParameters.Request(names=[name])).values[0].double_value
    )


# -- start-up -------------------------------------------------------------------------------------------
STARTUP_CASES: List[Tuple[str, str, str]] = [
    (CONTROLLER, "mu_r:=-1.0", "mu_r"),
    (CONTROLLER, "mu_c:=abc", "mu_c"),
    (CONTROLLER, "gamma_min:=3.0", "gamma_min"),
    (CONTROLLER, "eta_min:=0.0", "eta_min"),
    (CONTROLLER, "a0:=10.0", "a0"),
    (CONTROLLER, "eps_c:=-0.1", "eps_c"),
    (CONTROLLER, "rate_hz:=0.0", "rate_hz"),
    (CONTROLLER, "state_timeout:=-0.5", "state_timeout"),
    (CONTROLLER, "diagnostics_period:=0.0", "diagnostics_period"),
    (CONTROLLER, "velocity_bounds_timeout:=-1.0", "velocity_bounds_timeout"),
    (CONTROLLER, "fallback_velocity_bound:=0.0", "fallback_velocity_bound"),
    (CONTROLLER, "joints:=[joint1, joint1]", "joints"),
    (CONTROLLER, "joints:=[a, b, c]", "joints"),
    (CONTROLLER, "max_velocity:=[1.0, 2.0, 3.0]", "max_velocity"),
    (CONTROLLER, "max_velocity:=[1.0, -2.0]", "max_velocity"),
    (CONTROLLER, "model:=pinocchio", "model"),
    (CONTROLLER, "armature:=[0.5]", "armature"),  # the two-link model has no armature parameter
    (CONTROLLER, "effort_limits:=urdf", "effort_limits"),  # needs model urdf
    (CONTROLLER, "gains.joint3.psi_max:=2.0", "gains.joint3.psi_max"),  # no such joint
    (CONTROLLER, "gains.joint1.mu_x:=2.0", "gains.joint1.mu_x"),  # no such parameter
    (CONTROLLER, "gains.joint2.psi_max:=-1.0", "psi_max"),
    (CONTROLLER, "effort_limits:=[50.0, 0.0]", "effort_limits"),
    (SIM, "command_timeout:=0.0", "command_timeout"),
    (SIM, "publish_rate_hz:=-5.0", "publish_rate_hz"),
    (SIM, "joints:=[j, j]", "joints"),
    (SIM, "sync:=free", "sync"),
    (SIM, "actuation_jitter_s:=-0.001", "actuation_jitter_s"),
    (SIM, "sensor_delay_s:=-1.0", "sensor_delay_s"),
    (SIM, "command_validity:=0.0", "command_validity"),
    (MANAGER, "switch_distance:=0.0", "switch_distance"),
]


def test_invalid_parameters_stop_a_node_at_start_up_with_one_error_line(node_env, tmp_path):
    """Every case in one helper process (test/support/startup_errors.py: each node's main in turn, its
    output apart); the first case of each node also as its own ``python -m`` process, for the
    exit status of the process itself."""
    first = {}
    for case in STARTUP_CASES:
        first.setdefault(case[0], case)
    cases_dir = tmp_path / "cases"
    cases_dir.mkdir()
    helper = NodeProcess(
        "startup_errors",
        [
            PYTHON,
            str(REPO / "test" / "support" / "startup_errors.py"),
            str(cases_dir),
            *[v for module, arg, _ in STARTUP_CASES for v in (module, arg)],
        ],
        node_env,
        tmp_path,
    )
    procs = [
        (case, NodeProcess.module(f"bad{i}", case[0], node_env, tmp_path, ["-p", case[1]]))
        for i, case in enumerate(first.values())
    ]
    results = []
    for case, p in procs + [(None, helper)]:
        try:
            rc = p.wait(timeout=60)
        finally:
            p.close()
        if case is not None:
            results.append((case, rc, p.output()))
    assert rc == 0, helper.output()[-3000:]
    for k, case in enumerate(STARTUP_CASES):
        results.append((case, int((cases_dir / f"{k}.rc").read_text()), (cases_dir / f"{k}.out").read_text()))
    assert len(results) == len(STARTUP_CASES) + 3
    for (module, arg, name), rc, out in results:
        errors = [ln for ln in out.splitlines() if ln.startswith("error:")]
        assert rc == 2, f"{module} {arg}: exit {rc}\n{out}"
        assert len(errors) == 1 and f"'{name}" in errors[0], f"{module} {arg}:\n{out}"
        assert "Traceback" not in out, out


# -- runtime --------------------------------------------------------------------------------------------
def test_invalid_runtime_values_are_rejected_with_the_reason(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    ctrl = start_controller(node_env, tmp_path)
    cases = [
        ("mu_r", -1.0, "mu_r"),
        ("a0", 5.0, "a0"),
        ("eps_c", -0.1, "eps_c"),
        ("gamma_min", 5.0, "gamma_min"),
        ("fallback_velocity_bound", 0.0, "fallback_velocity_bound"),
        ("bound_margin", math.nan, "bound_margin"),
        ("max_velocity", [1.0], "max_velocity"),
        ("mu_c", "fast", "mu_c"),
        ("rate_hz", 100.0, "rate_hz"),
        ("state_timeout", 0.0, "state_timeout"),
        ("diagnostics_period", 0.5, "diagnostics_period"),
    ]
    try:
        running(robot, ctrl)
        good = expected_tau()
        for name, value, word in cases:
            (res,) = set_params(robot, (name, value))
            assert not res.successful, name
            assert word in res.reason or "read-only" in res.reason, (name, res.reason)
        assert get_double(robot, "mu_r") == 3.0 and get_double(robot, "rate_hz") == 250.0
        t0 = time.monotonic()
        wait_for(lambda: len(robot.cmds(t0)) > 10, 5, "commands after the attempts", procs=[ctrl])
        for c in robot.cmds():
            assert_close(c, good)
    finally:
        close_all(robot, ctrl)


def test_valid_runtime_gain_and_eps_changes_take_effect_at_the_next_step(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    ctrl = start_controller(node_env, tmp_path)
    try:
        running(robot, ctrl)
        old, new = expected_tau(), expected_tau(smc=SmcParams(**{**DEFAULT_EPS, "eps_r": 0.2}, mu_r=5.0))
        assert abs(old[0] - new[0]) > 1.0
        assert_close(robot.cmds()[-1], old)
        (res,) = set_params(robot, ("mu_r", 5.0), ("eps_r", 0.2), atomic=True)
        t_done = time.monotonic()
        assert res.successful, res.reason
        def n_new() -> int:
            return sum(1 for c in robot.cmds(t_done) if abs(c[0] - new[0]) < 1e-9)

        wait_for(lambda: n_new() > 20, 10, "commands with the new gains", procs=[ctrl])
        after = robot.cmds(t_done)
        first = next(i for i, c in enumerate(after) if abs(c[0] - new[0]) < 1e-9)
        # commands built before the change may still be in flight when the response arrives; from
        # the first with the new gains on, every command has them (never the old ones again)
        for c in after[:first]:
            assert_close(c, old)
        for c in after[first:]:
            assert_close(c, new)
        assert get_double(robot, "mu_r") == 5.0
    finally:
        close_all(robot, ctrl)


# -- lifecycle ------------------------------------------------------------------------------------------
def test_lifecycle_configure_checks_activate_commands_deactivate_sends_a_safe_command(node_env, domain_id, tmp_path):
    robot = Robot(domain_id)
    ctrl = start_controller(node_env, tmp_path, "autostart:=false")
    hold = gravity(Q[0], Q[1], MODEL)
    try:
        assert state_label(robot) == "unconfigured"  # waits up to 10 s for the service
        # a bad value set while unconfigured is caught by configure
        (res,) = set_params(robot, ("mu_r", -2.0))
        assert res.successful  # not checked until configure
        assert not change_state(robot, Transition.TRANSITION_CONFIGURE)
        assert state_label(robot) == "unconfigured"
        wait_for(lambda: "parameter 'mu_r'" in ctrl.output(), 5, "configure error line", procs=[ctrl])
        (res,) = set_params(robot, ("mu_r", 3.0))
        assert change_state(robot, Transition.TRANSITION_CONFIGURE)
        assert state_label(robot) == "inactive"
        # inactive means no commands: the probe hears the configured publisher, for 500 periods
        robot.probe.wait_matched("effort_controller/commands", procs=[ctrl])
        time.sleep(0.5)  # the observation window of the negative check (no event marks it)
        assert robot.cmds() == []
        assert change_state(robot, Transition.TRANSITION_ACTIVATE)
        assert state_label(robot) == "active"
        running(robot, ctrl)
        assert_close(robot.cmds()[-1], expected_tau())
        assert change_state(robot, Transition.TRANSITION_DEACTIVATE)
        t_off = time.monotonic()
        wait_for(lambda: abs(robot.cmds()[-1][0] - hold[0]) < 1e-9, 5, "safe command", procs=[ctrl])
        time.sleep(0.5)  # negative check: nothing after the safe command
        assert_close(robot.cmds()[-1], hold)
        assert len(robot.cmds(t_off + 0.2)) == 0
        # cleanup and configure again, then active again
        assert change_state(robot, Transition.TRANSITION_CLEANUP)
        assert change_state(robot, Transition.TRANSITION_CONFIGURE)
        assert change_state(robot, Transition.TRANSITION_ACTIVATE)
        t_on = time.monotonic()
        wait_for(lambda: len(robot.cmds(t_on)) > 5, 10, "commands after re-activation", procs=[ctrl])
        assert_close(robot.cmds()[-1], expected_tau())
        assert all_finite_commands(robot.cmds())
    finally:
        close_all(robot, ctrl)


# -- shutdown -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_exit_0_within_1_s_and_the_controller_sends_a_last_safe_command(
    node_env, domain_id, tmp_path, sig
):
    probe = Probe(domain_id)
    procs = {}
    try:
        rows = probe.collect(JointState, "joint_states", 100, joint_state_row)
        from std_msgs.msg import Float64MultiArray

        cmds = probe.collect(Float64MultiArray, "effort_controller/commands", 100, lambda m: tuple(m.data))
        procs = start_system(
            node_env,
            tmp_path,
            manager_args=["-p", "keep_running:=true"],
            before_manager=lambda ps: probe.wait_matched("joint_states", procs=ps),
        )
        plist = list(procs.values())
        wait_for(
            lambda: rows and rows[-1][0] - rows[0][0] > 1.0 and abs(rows[-1][3]) > 0.2 and len(cmds) > 100,
            40,
            "motion and commands",
            procs=plist,
        )
        times = {}
        for name in ("controller", "sim", "manager"):
            p = procs[name]
            t0 = time.monotonic()
            p.send(sig)
            rc = p.wait(timeout=10)
            times[name] = time.monotonic() - t0
            assert rc == 0, f"{name}: exit {rc}\n{p.output()[-2000:]}"
            assert "Traceback" not in p.output(), p.output()
            if name == "controller":
                # the last command is gravity compensation at one of the poses the controller saw
                def last_error() -> float:
                    with probe.lock:
                        last, states = cmds[-1], list(rows)
                    return min(
                        max(abs(a - b) for a, b in zip(last, gravity(r[1], r[2], MODEL))) for r in states[-2000:]
                    )

                wait_for(lambda: last_error() < 1e-9, 2, "a last command g(q) of a recent pose")
        print({k: round(v, 3) for k, v in times.items()})
        assert all(t < 1.0 for t in times.values()), times
    finally:
        for p in procs.values():
            p.stop(signal.SIGKILL)
            p.close()
        probe.close()
