"""The controller node's ROS-free core: accepted inputs (core/joint_inputs.py), the build from a
configuration (core/build.py) and one control step (core/control_loop.py)."""

from __future__ import annotations

import math

import pytest

from constrained_smc_ros.core.build import build_arbiter, build_model, lock_uncontrolled
from constrained_smc_ros.core.control_loop import ControlLoop
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.core.joint_inputs import JointInputs
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.parameters.controller import CONTROLLER, controller_config
from constrained_smc_ros.parameters.shared import model_from_values

Q, QD, W = [0.3, -0.5], [0.1, 0.05], [0.5, -0.2]


def config(**changes):
    return controller_config({**{p.name: p.default for p in CONTROLLER.params}, "robustness_check": "off",
                              "delay_compensation": False, **changes})


def test_joint_inputs_pick_by_name_and_reject_with_the_reason():
    inp = JointInputs(["joint1", "joint2"])
    names = ["gripper", "joint2", "joint1"]
    idx = inp.index(names)
    assert idx == (2, 1) and inp.index(["joint1"]) is None
    assert inp.accept_state(names, [9.0, 2.0, 1.0], [0.0, 0.2, 0.1], idx, 10, 5000) == ""
    assert inp.q == [1.0, 2.0] and inp.qd == [0.1, 0.2] and inp.stamp_state == pytest.approx(10.000005)
    assert inp.tag == (10 * 1_000_000 + 5) & 0xFFFFFFFF
    assert "older" in inp.accept_state(names, [0.0] * 3, [0.0] * 3, idx, 9, 0)
    assert "non-finite" in inp.accept_state(names, [0.0, 0.0, math.nan], [0.0] * 3, idx, 11, 0)
    assert inp.accept_state(names, [math.nan, 2.0, 1.0], [0.0] * 3, idx, 11, 0) == ""  # not a controlled joint
    assert "missing ['joint2']" in inp.accept_state(["joint1"], [0.0], [0.0], None, 11, 0)
    assert "named twice" in inp.names_problem(["joint1", "joint1", "joint2"])
    assert "3 names but 2 positions" in inp.accept_state(names, [0.0] * 2, [0.0] * 3, idx, 11, 0)
    assert inp.accept_reference(["joint2", "joint1"], [2.0, 1.0], 1.0) == "" and inp.w == [1.0, 2.0]
    assert "older" in inp.accept_reference(["joint2", "joint1"], [2.0, 1.0], 0.5)
    assert "non-finite" in inp.accept_reference(["joint2", "joint1"], [math.inf, 1.0], 2.0)
    inp.reset()
    assert inp.q is None and inp.w is None and inp.index(names) == (2, 1)


def test_a_control_step_is_the_controllers_step_under_the_ceiling():
    cfg = config()
    inp = JointInputs(cfg.joints)
    loop = ControlLoop(cfg, inp)
    log = loop.install_model(build_model(cfg, ""))
    assert log[-1][0] == "info" and "model two_link" in log[-1][1]
    inp.accept_state(["joint1", "joint2"], Q, QD, (0, 1), 100, 0)
    inp.accept_reference(["joint1", "joint2"], W, 100.0)
    loop.arbiter.expect("velocity_bounds", False)
    tau = loop.step(1.0, 100.0)
    model = TwoLinkModel(model_from_values({k[6:]: p.default for p in CONTROLLER.params
                                            for k in [p.name] if k.startswith("model.")}))
    ref = ConstrainedController(list(cfg.smc), model, list(cfg.margin))
    pi = [math.pi, math.pi]
    assert tau == ref.step(Q, QD, W, pi, pi, [0.0, 0.0], [0.0, 0.0])
    assert loop.valid_us > 0 and loop.eff[0] == pi
    buf = [0.0] * (2 * len(STATE_FIELDS))
    loop.pack_state(buf, tau)
    assert buf[STATE_FIELDS.index("tau")] == tau[0] and buf[4] == math.pi
    assert loop.safe_torque() == model.gravity(Q)


def test_runtime_values_reach_the_arbiter_and_the_gains_are_rederived():
    cfg = config()
    loop = ControlLoop(cfg, JointInputs(cfg.joints))
    assert loop.runtime_config(cfg) is cfg  # no model yet
    loop.install_model(build_model(cfg, ""))
    new = loop.runtime_config(config(fallback_velocity_bound=0.3, max_velocity=[1.0, 2.0]))
    loop.apply(new)
    assert loop.arbiter.fallback == 0.3 and loop.arbiter.ceiling == [1.0, 2.0, 1.0, 2.0]
    assert loop.cfg is new and loop.psi == (1.0, 1.0)


def test_arbiter_expects_the_required_sources_and_a_payload_waits_for_the_model():
    cfg = config()
    arbiter = build_arbiter(cfg)
    assert arbiter.waiting("velocity_bounds") and not arbiter.waiting("velocity_bounds_override")
    loop = ControlLoop(cfg, JointInputs(cfg.joints))
    assert loop.set_payload((0.0, 10.0, 0.0)) is False and loop.pending_payload == (0.0, 10.0, 0.0)
    assert loop.safe_torque() is None


def test_delay_compensation_builds_a_predictor():
    cfg = config(delay_compensation=True, actuation_delay=0.002)
    loop = ControlLoop(cfg, JointInputs(cfg.joints))
    loop.install_model(build_model(cfg, ""))
    assert loop.predictor is not None and loop.predictor.actuation_delay_s == 0.002


def test_lock_uncontrolled_reports_the_locked_positions():
    class Model:
        locked_joint_names = ("finger", "wrist")

        def set_locked_positions(self, positions):
            self.locked = positions

    m = Model()
    level, text = lock_uncontrolled(m, ["finger", "joint1"], [0.01, 1.0])
    assert level == "info" and m.locked == {"finger": 0.01} and "locked at 0: ['wrist']" in text


def test_state_watchdog_counts_ticks_since_the_last_state():
    from constrained_smc_ros.core.joint_inputs import StateWatchdog

    w = StateWatchdog()
    assert [w.tick(2) for _ in range(4)] == [None, None, True, None] and w.stale
    w.fed()
    assert w.stale and w.tick(2) is False and not w.stale  # back at the next tick
    w.steps = 5
    w.stale = True
    w.fed()
    assert w.resume() and not w.resume()
