"""Tests of the MuJoCo true plant (sim_node.plants.mujoco_arm): the same rigid-body model as Pinocchio
on the URDF, the mismatch terms, the payload's joint torques J^T w, the brake, joints by name."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from arm_models import PANDA, PANDA_ARM, PANDA_Q0, UR5, UR5_ARM, pin_model, pin_q, pin_v_index
from sim_node.plants.mujoco_arm import MAX_TIMESTEP_S, Mismatch, MujocoPlant, PlantConfigError  # noqa: E402


def random_pose(plant: MujocoPlant, rng) -> np.ndarray:
    """Random positions of every joint (joint_names order) within the joint ranges."""
    m = plant.model
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -np.pi)
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], np.pi)
    return rng.uniform(lo, hi)


def mj_terms(plant: MujocoPlant, q_all: np.ndarray):
    """M(q) and g(q) of the plant's MuJoCo model at q (every joint), in joint_names order."""
    m = plant.model
    d = mujoco.MjData(m)
    d.qpos[m.jnt_qposadr] = q_all
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    v = m.jnt_dofadr
    return full[np.ix_(v, v)], d.qfrc_bias[v].copy()


@pytest.mark.parametrize("urdf, arm, link", [(PANDA, PANDA_ARM, "panda_link8"), (UR5, UR5_ARM, "tool0")],
                         ids=["panda", "ur5"])
def test_mass_matrix_gravity_and_damping_agree_with_pinocchio(urdf, arm, link):
    """With no mismatch, MuJoCo's M(q) and g(q) equal Pinocchio's on the same URDF (every joint,
    matched by name: the fingers too), and the URDF's <dynamics damping friction> are kept."""
    plant = MujocoPlant.from_urdf(urdf, arm, payload_link=link)
    model, data = pin_model(urdf)
    iv = pin_v_index(model, plant.joint_names)
    rng = np.random.default_rng(1)
    worst_m = worst_g = 0.0
    for _ in range(30):
        q_all = random_pose(plant, rng)
        mm, gm = mj_terms(plant, q_all)
        q = pin_q(model, plant.joint_names, q_all)
        mp = pin.crba(model, data, q)[np.ix_(iv, iv)]
        gp = pin.computeGeneralizedGravity(model, data, q)[iv]
        worst_m = max(worst_m, np.abs(mm - mp).max())
        worst_g = max(worst_g, np.abs(gm - gp).max())
    print(f"max |M_mujoco - M_pin| {worst_m:.1e}, max |g_mujoco - g_pin| {worst_g:.1e}")
    assert worst_m < 1e-12 and worst_g < 1e-11
    dof = plant.model.jnt_dofadr[[plant.joint_names.index(j) for j in arm]]
    assert np.array_equal(plant.model.dof_damping[dof], model.damping[pin_v_index(model, arm)])
    assert np.array_equal(plant.model.dof_frictionloss[dof], model.friction[pin_v_index(model, arm)])
    assert np.all(plant.model.dof_armature == 0.0)


def test_every_joint_is_published_and_the_others_are_held():
    plant = MujocoPlant.from_urdf(PANDA, PANDA_ARM, PANDA_Q0)
    assert plant.joint_names == PANDA_ARM + ["panda_finger_joint1", "panda_finger_joint2"]
    assert plant.held_joints == ["panda_finger_joint1", "panda_finger_joint2"]
    assert plant.positions() == pytest.approx(PANDA_Q0 + [0.02, 0.02])  # fingers: middle of [0, 0.04]
    assert plant.brake_engaged and plant.t == 0.0
    # half a second of motion: gravity compensation plus a push on joint 1
    plant.brake_engaged = False
    model, data = pin_model(PANDA)
    for _ in range(250):
        q = pin_q(model, plant.joint_names, plant.positions())
        tau = pin.computeGeneralizedGravity(model, data, q)[pin_v_index(model, PANDA_ARM)]
        tau[0] += 1.0
        plant.advance(tau, 2e-3)
    assert plant.t == pytest.approx(0.5)
    assert plant.qd[0] > 0.2 and plant.q[0] > 0.05  # the pushed joint turns the positive way
    fingers = plant.positions()[7:]
    assert fingers == pytest.approx([0.02, 0.02], abs=1e-3)  # held by the PD
    effort = plant.efforts(tau)
    assert effort[:7] == pytest.approx(list(tau))
    assert all(abs(e) < 5.0 for e in effort[7:])


def test_command_joints_in_any_order_are_indexed_by_name():
    order = [
        "elbow_joint",
        "shoulder_pan_joint",
        "wrist_3_joint",
        "shoulder_lift_joint",
        "wrist_1_joint",
        "wrist_2_joint",
    ]
    q0 = [0.5, -0.3, 0.2, -1.0, 0.1, 0.4]
    plant = MujocoPlant.from_urdf(UR5, order, q0)
    assert list(plant.q) == q0
    q, qd = plant.command_state()
    assert q == q0 and qd == plant.qd.tolist() and len(qd) == len(order)
    byname = dict(zip(plant.joint_names, plant.positions()))
    assert [byname[j] for j in order] == q0
    plant.brake_engaged = False
    model, data = pin_model(UR5)
    g = pin.computeGeneralizedGravity(model, data, pin_q(model, order, q0))[pin_v_index(model, order)]
    tau = g.copy()
    tau[1] += 2.0  # shoulder_pan_joint only
    plant.advance(tau, 0.02)
    # from rest, qdot = M^-1 e_pan 2 N m * t (to first order): the column of shoulder_pan_joint
    iv = pin_v_index(model, order)
    expected = np.linalg.inv(pin.crba(model, data, pin_q(model, order, q0)))[:, iv[1]][iv] * 2.0 * 0.02
    assert np.abs(plant.qd - expected).max() < 0.01 * np.abs(expected).max()


def test_one_rk4_step_is_the_urdf_rigid_body_dynamics():
    """A 1 ms MuJoCo RK4 step equals RK4 on Pinocchio's ABA (UR5: no damping, all joints commanded)."""
    plant = MujocoPlant.from_urdf(UR5, UR5_ARM, [0.3, -1.2, 1.0, -0.5, 0.8, 0.1])
    plant.brake_engaged = False
    plant.data.qvel[:] = [0.4, -0.3, 0.5, 0.7, -0.6, 1.0]
    model, data = pin_model(UR5)
    iv = pin_v_index(model, UR5_ARM)
    tau = np.array([5.0, -40.0, 10.0, 1.0, -2.0, 0.5])
    q, v = pin_q(model, UR5_ARM, plant.q), np.zeros(model.nv)
    v[iv] = plant.qd
    t_pin = np.zeros(model.nv)
    t_pin[iv] = tau

    def f(q, v):
        return v, pin.aba(model, data, q, v, t_pin)

    h = 1e-3
    k1 = f(q, v)
    k2 = f(q + 0.5 * h * k1[0], v + 0.5 * h * k1[1])
    k3 = f(q + 0.5 * h * k2[0], v + 0.5 * h * k2[1])
    k4 = f(q + h * k3[0], v + h * k3[1])
    q1 = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    v1 = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    plant.advance(tau, h)
    assert np.abs(plant.q - q1[iv]).max() < 1e-12
    assert np.abs(plant.qd - v1[iv]).max() < 1e-9


@pytest.mark.parametrize(
    "urdf, arm, link", [(PANDA, PANDA_ARM, "panda_link8"), (UR5, UR5_ARM, "wrist_3_link")], ids=["panda", "ur5"]
)
def test_payload_torques_are_jacobian_transpose_times_the_wrench(urdf, arm, link):
    """The wrench at the link's origin gives qfrc = J(q)^T [F; T], J = Pinocchio's frame
    Jacobian at that link, LOCAL_WORLD_ALIGNED."""
    plant = MujocoPlant.from_urdf(urdf, arm, payload_link=link)
    model, data = pin_model(urdf)
    fid = model.getFrameId(link)
    iv = pin_v_index(model, plant.joint_names)
    m = plant.model
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        q_all = random_pose(plant, rng)
        w = rng.normal(size=6) * [20.0, 20.0, 20.0, 2.0, 2.0, 2.0]
        plant.set_payload(w[:3], w[3:])
        d = plant.data
        d.qpos[m.jnt_qposadr] = q_all
        mujoco.mj_forward(m, d)
        with_payload = d.qfrc_smooth.copy()
        d.xfrc_applied[:] = 0.0
        mujoco.mj_forward(m, d)
        applied = (with_payload - d.qfrc_smooth)[m.jnt_dofadr]
        q = pin_q(model, plant.joint_names, q_all)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        expected = (J.T @ w)[iv]
        worst = max(worst, np.abs(applied - expected).max())
    print(f"max |qfrc - J^T w| {worst:.1e} N m")
    assert worst < 1e-9


def test_a_weight_at_the_flange_accelerates_the_arm_as_m_inverse_jt_f():
    plant = MujocoPlant.from_urdf(PANDA, PANDA_ARM, PANDA_Q0, payload_link="panda_link8")
    assert np.all(plant.payload == 0.0)
    model, data = pin_model(PANDA)
    q = pin_q(model, plant.joint_names, plant.positions())
    iv = pin_v_index(model, PANDA_ARM)
    g = pin.computeGeneralizedGravity(model, data, q)[iv]
    plant.brake_engaged = False
    plant.advance(g, 0.01)
    assert np.abs(plant.qd).max() < 1e-9  # gravity compensated: at rest
    w = np.array([0.0, 0.0, -2.0 * 9.81, 0.0, 0.0, 0.0])  # 2 kg
    plant.set_payload(w[:3])
    assert plant.payload.tolist() == w.tolist()
    plant.advance(g, 0.02)
    J = pin.computeFrameJacobian(model, data, q, model.getFrameId("panda_link8"), pin.LOCAL_WORLD_ALIGNED)
    qdd = np.linalg.solve(pin.crba(model, data, q), J.T @ w)  # fingers held: nearly this
    cos = plant.qd @ qdd[iv] / np.linalg.norm(plant.qd) / np.linalg.norm(qdd[iv])
    assert cos > 0.99 and np.linalg.norm(plant.qd) > 0.1


def test_mismatch_armature_and_mass_scale():
    arm = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    plant = MujocoPlant.from_urdf(
        UR5, UR5_ARM, armature=arm, mismatch=Mismatch(damping=0.1, friction_loss=[0.2], armature=0.05, mass_scale=1.1)
    )
    nominal = MujocoPlant.from_urdf(UR5, UR5_ARM)
    m = plant.model
    dof = m.jnt_dofadr
    assert m.dof_damping[dof] == pytest.approx([0.1] * 6)
    assert m.dof_frictionloss[dof] == pytest.approx([0.2] * 6)
    assert m.dof_armature[dof] == pytest.approx(np.add(arm, 0.05))
    assert plant.armature.tolist() == arm and plant.mismatch.mass_scale == 1.1
    q = random_pose(plant, np.random.default_rng(3))
    mm, gm = mj_terms(plant, q)
    m0, g0 = mj_terms(nominal, q)
    assert np.abs(mm - (1.1 * m0 + np.diag(np.add(arm, 0.05)))).max() < 1e-12
    assert np.abs(gm - 1.1 * g0).max() < 1e-11


def test_brake_decelerates_every_joint_then_holds():
    plant = MujocoPlant.from_urdf(PANDA, PANDA_ARM, PANDA_Q0, brake_deceleration=20.0)
    assert plant.brake_engaged
    plant.data.qvel[:] = [1.0, -0.5, 0.0, 0.2, 0.0, 0.0, 0.0, 0.01, 0.0]
    q_start = np.array(plant.positions())
    for k in range(1, 6):
        plant.advance([1e3] * 7, 1e-3)  # torques are ignored while braked
        v = plant.velocities()
        assert v[0] == pytest.approx(1.0 - 0.02 * k) and v[1] == pytest.approx(-0.5 + 0.02 * k)
    plant.advance([1e3] * 7, 0.1)
    assert plant.velocities() == [0.0] * 9
    # stopping distance v^2 / (2 a) (trapezoidal position update)
    moved = np.array(plant.positions()) - q_start
    assert moved[0] == pytest.approx(1.0 / 40.0, abs=1e-3) and moved[1] == pytest.approx(-0.25 / 40.0, abs=1e-3)
    held = plant.positions()
    plant.advance([1e3] * 7, 0.1)
    assert plant.positions() == held and plant.t == pytest.approx(0.205)
    assert plant.efforts([1e3] * 7) == [0.0] * 9


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"command_joints": ["panda_joint1", "nope"]}, "command_joints"),
        ({"command_joints": ["panda_joint1", "panda_joint1"]}, "command_joints"),
        ({"initial_positions": [0.0] * 6}, "initial_positions"),
        ({"initial_positions": [0.0] * 7}, "initial_positions"),  # joint 4 must be in [-3.07, -0.07]
        ({"timestep": 2e-3}, "timestep"),
        ({"integrator": "verlet"}, "integrator"),
        ({"payload_link": "nowhere"}, "payload_link"),
        ({"armature": [1.0, 2.0]}, "armature"),
        ({"mismatch": Mismatch(damping=-0.1)}, "mismatch.damping"),
        ({"mismatch": Mismatch(friction_loss=[0.1] * 8)}, "mismatch.friction_loss"),
        ({"mismatch": Mismatch(mass_scale=0.0)}, "mismatch.mass_scale"),
        ({"mismatch": Mismatch(damping=100.0)}, "mismatch.damping"),  # too stiff for explicit RK4 at 1 ms
    ],
)
def test_bad_configuration_names_the_argument(kwargs, field):
    args = {"command_joints": PANDA_ARM, **kwargs}
    with pytest.raises(PlantConfigError) as err:
        MujocoPlant.from_urdf(PANDA, **args)
    assert err.value.field == field, err.value


def test_not_a_urdf_and_whole_steps_only():
    with pytest.raises(PlantConfigError, match="robot_description"):
        MujocoPlant.from_urdf("<robot", PANDA_ARM)
    with pytest.raises(PlantConfigError, match="robot_description"):
        MujocoPlant.from_urdf("<mujoco/>", PANDA_ARM)
    plant = MujocoPlant.from_urdf(UR5, UR5_ARM)
    assert plant.timestep == MAX_TIMESTEP_S and plant.integrator == "rk4"
    with pytest.raises(ValueError, match="whole number"):
        plant.advance([0.0] * 6, 1.5e-3)
    with pytest.raises(PlantConfigError, match="payload_link"):
        plant.set_payload([0.0, 0.0, -1.0])


def test_mjcf_file(tmp_path):
    """An MJCF model: its actuators are disabled (torques enter as generalized forces), its
    timestep replaced."""
    path = tmp_path / "pendulum.xml"
    path.write_text("""<mujoco><option timestep="0.01"/><worldbody><body name="link">
        <joint name="hinge" axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.02" mass="1"/>
        </body></worldbody><actuator><position joint="hinge" kp="1000"/></actuator></mujoco>""")
    plant = MujocoPlant.from_mjcf_file(str(path), ["hinge"], [0.0], timestep=5e-4, payload_link="link")
    assert plant.timestep == 5e-4 and plant.joint_names == ["hinge"] and plant.held_joints == []
    plant.data.ctrl[:] = -1.0  # the position actuator would pull the hanging pendulum to -1 rad
    plant.brake_engaged = False
    plant.advance([0.5], 0.01)
    assert plant.qd[0] > 0.0 and plant.q[0] > 0.0
    with pytest.raises(PlantConfigError, match="mjcf_file"):
        MujocoPlant.from_mjcf_file(str(tmp_path / "missing.xml"), ["hinge"])
