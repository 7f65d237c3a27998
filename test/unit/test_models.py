"""The robot-model interface: the two-link model of Appendix I and the URDF model (Pinocchio)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams
from constrained_smc_ros.models import RobotModel
from constrained_smc_ros.models.presets import PRESET_JOINTS, preset_urdf
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from constrained_smc_ros.models.urdf import UrdfModel

TABLE2_URDF = (Path(__file__).resolve().parents[2] / "config" / "two_link_table2.urdf").read_text()
PANDA_Q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
GRID = list(itertools.product(np.linspace(-3.0, 3.0, 13), repeat=2))


def table2_model(**kw) -> UrdfModel:
    return UrdfModel(TABLE2_URDF, ["joint1", "joint2"], armature=[0.0, 99.0], **kw)


def test_table2_urdf_gives_the_mass_matrix_and_gravity_of_eqs_68_70() -> None:
    urdf, paper = table2_model(), TwoLinkModel()
    for q in GRID:
        assert np.allclose(urdf.mass_matrix(q), paper.mass_matrix(q), rtol=0.0, atol=1e-9)
        assert np.allclose(urdf.gravity(q), paper.gravity(q), rtol=0.0, atol=1e-9)


def test_without_the_armature_joint2_misses_b5_minus_b3() -> None:
    m = UrdfModel(TABLE2_URDF, ["joint1", "joint2"])
    p = TwoLinkParams()
    assert m.mass_matrix([0.1, 0.2])[1][1] == pytest.approx(p.b3, abs=1e-9)


def test_table2_coriolis_is_the_textbook_form() -> None:
    """A rigid body gives C11 = h qd2 (docs/theory.md: the printed eq. 69 has qd1 there)."""
    m = table2_model()
    for (q1, q2), qd in itertools.product(GRID[::7], ([0.3, -0.7], [1.0, 2.0])):
        h = -3.0 * math.sin(q2)
        textbook = [h * (2.0 * qd[0] * qd[1] + qd[1] ** 2), -h * qd[0] ** 2]
        coriolis = np.subtract(m.bias([q1, q2], qd), m.gravity([q1, q2]))
        assert np.allclose(coriolis, textbook, atol=1e-9)


def test_computed_torque_is_m_nu_plus_bias() -> None:
    m = UrdfModel(preset_urdf("panda"), PRESET_JOINTS["panda"], armature=0.1)
    qd = [0.1, -0.2, 0.3, -0.1, 0.2, 0.4, -0.3]
    nu = [1.0, -0.5, 0.2, 0.3, -1.0, 0.7, 0.1]
    expected = np.array(m.mass_matrix(PANDA_Q)) @ nu + np.array(m.bias(PANDA_Q, qd))
    assert np.allclose(m.computed_torque(PANDA_Q, qd, nu), expected, atol=1e-9)


def test_panda_limits_and_locked_fingers() -> None:
    m = UrdfModel(preset_urdf("panda"), PRESET_JOINTS["panda"])
    assert m.nv == 7 and m.locked_joint_names == ("panda_finger_joint1", "panda_finger_joint2")
    assert m.velocity_limits == (2.175,) * 4 + (2.61,) * 3
    assert m.effort_limits == (87.0,) * 4 + (12.0,) * 3
    assert m.position_lower[3] == pytest.approx(-3.0718) and m.position_upper[3] == pytest.approx(-0.0698)
    g_closed = m.gravity(PANDA_Q)
    m.set_locked_positions({"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04})
    assert m.locked_positions["panda_finger_joint1"] == 0.04
    # the fingers' masses stay where they are along the hand's axis: gravity changes only a little
    assert np.allclose(m.gravity(PANDA_Q), g_closed, atol=1e-2)


def test_armature_adds_to_the_diagonal_only() -> None:
    a = UrdfModel(preset_urdf("ur5"), PRESET_JOINTS["ur5"])
    b = UrdfModel(preset_urdf("ur5"), PRESET_JOINTS["ur5"], armature=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    q = [0.1, -1.2, 1.4, -0.5, 0.3, 0.2]
    assert np.allclose(np.subtract(b.mass_matrix(q), a.mass_matrix(q)), np.diag([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))


def test_payload_force_is_compensated_as_j_transpose_f() -> None:
    m = UrdfModel(preset_urdf("panda"), PRESET_JOINTS["panda"])
    f = (0.0, 0.0, -2.0 * 9.81)
    g0 = np.array(m.gravity(PANDA_Q))
    jac = np.array(m.payload_jacobian(PANDA_Q, "panda_link8"))
    m.set_payload("panda_link8", f)
    assert np.allclose(m.gravity(PANDA_Q), g0 - jac.T @ np.array(f), atol=1e-9)
    assert np.allclose(m.bias(PANDA_Q, [0.0] * 7), m.gravity(PANDA_Q), atol=1e-9)
    # the Jacobian's column k is the link's velocity for joint k: finite differences of its position
    eps = 1e-7
    pos = m.data.oMf[m.model.getFrameId("panda_link8")].translation.copy()
    for k in range(7):
        qp = list(PANDA_Q)
        qp[k] += eps
        m.payload_jacobian(qp, "panda_link8")
        moved = m.data.oMf[m.model.getFrameId("panda_link8")].translation
        assert np.allclose((moved - pos) / eps, jac[:, k], atol=1e-5)
    m.set_payload(None)
    assert np.allclose(m.gravity(PANDA_Q), g0)
    with pytest.raises(ValueError, match="not a frame"):
        m.set_payload("no_such_link", f)


def _one_joint(kind: str, extra: str = "") -> str:
    limit = '<limit lower="-1" upper="1" effort="50" velocity="2"/>' if kind != "continuous" else \
        '<limit effort="50" velocity="2"/>'
    return f"""<robot name="one"><link name="base"/>
  <joint name="j" type="{kind}"><parent link="base"/><child link="l"/><axis xyz="0 1 0"/>{limit}{extra}</joint>
  <link name="l"><inertial><origin xyz="0.5 0 0"/><mass value="2.0"/>
  <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link></robot>"""


def test_continuous_joint_is_one_angle() -> None:
    rev = UrdfModel(_one_joint("revolute"), ["j"])
    cont = UrdfModel(_one_joint("continuous"), ["j"])
    assert cont.kinds == ("continuous",) and cont.model.nq == 2 and cont.model.nv == 1
    for q in (-2.5, -0.3, 0.0, 1.2, 3.0):
        assert cont.computed_torque([q], [0.4], [1.5]) == pytest.approx(rev.computed_torque([q], [0.4], [1.5]))
        # axis +y turns +x towards -z: the link's height is -0.5 sin q, g = dV/dq
        assert cont.gravity([q]) == pytest.approx([-2.0 * 9.81 * 0.5 * math.cos(q)])
    assert cont.position_lower == (-math.inf,) and rev.position_lower == (-1.0,)


def test_prismatic_joint_along_gravity() -> None:
    urdf = _one_joint("prismatic").replace('axis xyz="0 1 0"', 'axis xyz="0 0 1"')
    m = UrdfModel(urdf, ["j"], armature=0.5)
    assert m.gravity([0.2]) == pytest.approx([2.0 * 9.81])
    assert m.mass_matrix([0.2])[0] == pytest.approx([2.5])


def test_urdf_friction_is_compensated_when_asked() -> None:
    urdf = _one_joint("revolute", '<dynamics damping="0.5" friction="0.2"/>')
    on, off = UrdfModel(urdf, ["j"]), UrdfModel(urdf, ["j"], compensate_friction=False)
    assert (on.damping, on.friction) == ((0.5,), (0.2,))
    diff = on.computed_torque([0.1], [1.0], [0.0])[0] - off.computed_torque([0.1], [1.0], [0.0])[0]
    assert diff == pytest.approx(0.5 * 1.0 + 0.2 * 1.0 / (1.0 + on.friction_eps))


@pytest.mark.parametrize("joints, match", [
    (["panda_joint1", "nope"], "not a movable joint"),
    (["panda_joint1", "panda_joint1"], "distinct"),
    ([], "distinct"),
])
def test_bad_joints_are_named(joints, match) -> None:
    with pytest.raises(ValueError, match=match):
        UrdfModel(preset_urdf("panda"), joints)


def test_bad_urdf_and_armature() -> None:
    with pytest.raises(ValueError, match="URDF"):
        UrdfModel("not xml", ["j"])
    with pytest.raises(ValueError, match="armature"):
        UrdfModel(_one_joint("revolute"), ["j"], armature=[-1.0])
    with pytest.raises(ValueError, match="armature"):
        UrdfModel(_one_joint("revolute"), ["j"], armature=[0.1, 0.2])


def test_controller_on_seven_joints_saturates_at_effort_limits() -> None:
    m = UrdfModel(preset_urdf("panda"), PRESET_JOINTS["panda"])
    limits = [5.0] * 7
    ctrl = ConstrainedController(SmcParams(**DEFAULT_EPS), m, effort_limits_nm=limits)
    far = [v + 2.0 for v in PANDA_Q]
    big = [2.0] * 7
    tau = ctrl.step(PANDA_Q, [0.0] * 7, far, big, big, [0.0] * 7, [0.0] * 7)
    assert len(tau) == 7 and all(abs(t) <= lim for t, lim in zip(tau, limits))
    assert ctrl.saturation_count == 1 and max(ctrl.peak_torque) > 5.0


def _round_trip_error(model, samples: int = 40, seed: int = 3) -> float:
    """Largest ``|forward_dynamics(q, qd, computed_torque(q, qd, nu)) - nu|`` over random states (rad/s^2)."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        q = list(rng.uniform(-2.5, 2.5, model.nv))
        qd = list(rng.uniform(-2.0, 2.0, model.nv))
        nu = list(rng.uniform(-30.0, 30.0, model.nv))
        qdd = model.forward_dynamics(q, qd, model.computed_torque(q, qd, nu))
        assert isinstance(qdd, list) and len(qdd) == model.nv
        worst = max(worst, float(np.max(np.abs(np.subtract(qdd, nu)))))
    return worst


def test_two_link_forward_dynamics_inverts_computed_torque() -> None:
    """Closed form of eq. (62) solved for qddot with eqs. (68)-(70), against the generic Cholesky solve."""
    m = TwoLinkModel()
    assert _round_trip_error(m) < 1e-9
    q, qd, tau = [0.4, -1.2], [0.7, -0.3], [250.0, -40.0]
    generic = RobotModel.forward_dynamics(m, q, qd, tau)
    assert m.forward_dynamics(q, qd, tau) == pytest.approx(generic, abs=1e-12)
    b = m.mass_matrix(q)
    assert np.allclose(np.array(b) @ m.forward_dynamics(q, qd, tau), np.subtract(tau, m.bias(q, qd)), atol=1e-9)


@pytest.mark.parametrize("which", ["panda", "panda_payload", "panda_reordered", "table2", "continuous", "ur5"])
def test_urdf_forward_dynamics_inverts_computed_torque(which: str) -> None:
    """aba with the armature, the friction compensation and the announced payload, as computed_torque has them."""
    if which.startswith("panda"):
        joints = list(PRESET_JOINTS["panda"])
        m = UrdfModel(preset_urdf("panda"), joints[::-1] if which == "panda_reordered" else joints, armature=0.1)
        assert m.damping == (0.003,) * 7  # the URDF's viscous friction is compensated (and taken off again)
        if which == "panda_payload":
            m.set_payload("panda_link8", (0.0, 0.0, -2.0 * 9.81))
    elif which == "table2":
        m = table2_model()
    elif which == "continuous":  # nq = 2 in Pinocchio, Coulomb friction compensated
        m = UrdfModel(_one_joint("continuous", '<dynamics damping="0.5" friction="0.2"/>'), ["j"], armature=0.3)
        assert m.friction == (0.2,)
    else:
        m = UrdfModel(preset_urdf("ur5"), PRESET_JOINTS["ur5"], armature=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert _round_trip_error(m) < 1e-9


def test_urdf_forward_dynamics_matches_the_table2_model() -> None:
    """The Table II URDF with armature (0, 99) accelerates as eq. (68) says, up to the Coriolis form."""
    urdf, paper = table2_model(), TwoLinkModel()
    for q in GRID[::11]:
        tau = [300.0, -120.0]
        assert urdf.forward_dynamics(q, [0.0, 0.0], tau) == pytest.approx(
            paper.forward_dynamics(q, [0.0, 0.0], tau), abs=1e-9)
