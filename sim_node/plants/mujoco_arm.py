"""The true robot in MuJoCo, from a URDF string or an MJCF file; no ROS.

``M(q) qddot + C(q, qdot) qdot + g(q) = tau + J_p(q)^T w - D qdot - f sgn(qdot) + tau_hold``

* **Model.**  A URDF loads without its ``<visual>`` and ``<collision>`` elements (their mesh paths
  use ``package://`` URIs) and with ``fusestatic="false"``, so that every URDF link is a body
  (a payload may act at a fixed link such as ``panda_link8``).  With no mismatch, ``M(q)`` and
  ``g(q)`` are those of Pinocchio on the same URDF (to about 1e-14, ``test_mujoco_plant``).
  The URDF's ``<dynamics damping friction>`` become MuJoCo joint damping and friction loss, as
  they are physical, and so are its joint limits (MuJoCo's hard stops) and mimic joints
  (equality constraints: the Panda's second finger).  Contacts and MJCF actuators are
  disabled: the torques enter as generalized forces (``qfrc_applied``) on the
  ``command_joints``, in that order.
* **Initial pose.**  ``initial_positions`` for the command joints (within their ranges); every
  other joint starts at the model's reference position (0) if that is inside its range (by 1 %
  of the range), else in the middle of the range (the Panda's fingers: 0.02 m, half open).
* **Held joints.**  Every other joint (e.g. the Panda's fingers) is held at its initial position
  by a critically damped PD (MuJoCo joint stiffness and damping, no Python in the loop) with
  natural frequency ``HOLD_OMEGA_H / timestep`` (200 rad/s at 1 ms) on the joint's effective
  inertia ``1 / (M^-1)_jj`` at the initial pose.
* **Physical armature** (``armature``, kg m^2 per commanded joint): a rotor inertia that the
  controller's model has as well (URDF has no tag for it; the paper's robot needs 99 kg m^2 on
  joint 2).  **Mismatch** (:class:`Mismatch`, unknown to the controller): extra joint damping
  (N m s/rad), friction loss (N m, MuJoCo ``frictionloss``: dry friction up to that torque),
  extra armature (kg m^2), and a scale on every body's mass and inertia.  All are added to the
  model's own values.
* **Payload.**  A wrench in the world frame (N, N m) at the origin of ``payload_link``: MuJoCo
  applies ``xfrc_applied`` at a body's centre of mass, so the plant adds a massless body at that
  link's origin and applies the wrench there; the joint torques are ``J(q)^T w`` with the
  link's LOCAL_WORLD_ALIGNED Jacobian, recomputed by MuJoCo at every step.
* **Brake.**  As :class:`sim_node.plants.two_link.TwoLinkPlant`: while engaged, torques are ignored and
  every joint's velocity falls to zero at ``brake_deceleration`` (rad/s^2, m/s^2 for a prismatic
  joint), the position advancing by the trapezoidal mean, then the joint stays locked.
* **Integration.**  ``timestep`` <= 1 ms (default 1 ms: one command period, so the held torque
  is constant over every step), ``integrator`` ``rk4`` by default.  Over a 2 s Panda swing
  under sinusoidal torques its velocity error against RK4 at 25 us is 3e-12 rad/s (6e-6 rad/s
  with 0.1 N m friction loss), against 8e-4 rad/s for MuJoCo's Euler at 1 ms and 4e-4 rad/s at
  0.5 ms: a truth model that is exact to well below the controller's margins.  ``euler`` and
  ``implicitfast`` take less time per step and treat damping implicitly.  With ``rk4`` (explicit
  damping) a joint's damping rate ``b h / m_eff`` must stay
  below ``MAX_RK4_DAMPING_H``.

Only hinge and slide joints (revolute, continuous, prismatic) are supported.  Units: rad, m,
rad/s, m/s, N m, N, kg, kg m^2, s.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple, Union

import mujoco
import numpy as np

#: largest MuJoCo timestep (s)
MAX_TIMESTEP_S = 1e-3
#: natural frequency of the PD that holds the joints that are not commanded, times the timestep
HOLD_OMEGA_H = 0.2
#: for ``rk4`` (explicit damping): largest damping rate b / m_eff times the timestep
MAX_RK4_DAMPING_H = 1.0
INTEGRATORS = {
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
PAYLOAD_BODY_SUFFIX = "__payload_point"

PerJoint = Union[float, Sequence[float]]


class PlantConfigError(ValueError):
    """A value the plant cannot be built with; ``field`` names the constructor argument."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


@dataclass(frozen=True)
class Mismatch:
    """What the true plant has and the controller's model does not, added to the model's own
    values.  Per-joint values are one number for every commanded joint, or one per commanded
    joint in ``command_joints`` order."""

    damping: PerJoint = 0.0  # N m s/rad (N s/m)
    friction_loss: PerJoint = 0.0  # N m (N), MuJoCo frictionloss
    armature: PerJoint = 0.0  # kg m^2 (kg)
    mass_scale: float = 1.0  # every body's mass and inertia times this


def per_joint(field: str, value: PerJoint, n: int) -> np.ndarray:
    """``value`` as ``n`` finite numbers >= 0: one number (or a list of one) for all joints, or ``n``."""
    values = [value] if isinstance(value, (int, float)) else list(value)
    try:
        arr = np.array([float(v) for v in values], dtype=float)
    except (TypeError, ValueError):
        raise PlantConfigError(field, f"must be numbers, got {value!r}") from None
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.size != n:
        raise PlantConfigError(field, f"must be one value or {n} values (one per command joint), got {values}")
    if not (np.all(np.isfinite(arr)) and np.all(arr >= 0.0)):
        raise PlantConfigError(field, f"must be finite and >= 0, got {values}")
    return arr


def check_settings(
    n: int, timestep: float, integrator: str, armature: PerJoint, mismatch: Mismatch
) -> Tuple[np.ndarray, Mismatch]:
    """Check what needs no model, for ``n`` command joints: the armature per joint and the
    mismatch with one tuple of ``n`` values per per-joint term."""
    if not (
        isinstance(timestep, (int, float)) and math.isfinite(timestep) and 0.0 < timestep <= MAX_TIMESTEP_S + 1e-15
    ):
        raise PlantConfigError("timestep", f"must be > 0 and <= {MAX_TIMESTEP_S} s, got {timestep!r}")
    if integrator not in INTEGRATORS:
        raise PlantConfigError("integrator", f"must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    scale = mismatch.mass_scale
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0.0):
        raise PlantConfigError("mismatch.mass_scale", f"must be > 0, got {scale!r}")
    arm = per_joint("armature", armature, n)
    return arm, Mismatch(
        damping=tuple(per_joint("mismatch.damping", mismatch.damping, n).tolist()),
        friction_loss=tuple(per_joint("mismatch.friction_loss", mismatch.friction_loss, n).tolist()),
        armature=tuple(per_joint("mismatch.armature", mismatch.armature, n).tolist()),
        mass_scale=float(scale),
    )


def _as_slice(index: np.ndarray) -> Union[slice, np.ndarray]:
    """``index`` as a slice if it is consecutive and ascending (faster numpy indexing)."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


def urdf_for_mujoco(urdf: str) -> str:
    """The URDF without ``<visual>`` and ``<collision>`` elements, with the MuJoCo compiler
    extension ``<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>``."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise PlantConfigError("robot_description", f"is not valid XML ({exc})") from None
    if root.tag != "robot":
        raise PlantConfigError("robot_description", f"is not a URDF (root element <{root.tag}>, expected <robot>)")
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    ext = root.find("mujoco")
    if ext is None:
        ext = ET.SubElement(root, "mujoco")
    compiler = ext.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(ext, "compiler")
    compiler.set("discardvisual", "true")
    compiler.set("fusestatic", "false")
    return ET.tostring(root, encoding="unicode")


class MujocoPlant:
    """The true robot; see the module docstring.  Build with :meth:`from_urdf` or
    :meth:`from_mjcf_file`; step with :meth:`advance`; read :attr:`q`, :attr:`qd` (command
    joints) or :meth:`positions`, :meth:`velocities` (every joint, :attr:`joint_names` order)."""

    def __init__(
        self,
        spec: mujoco.MjSpec,
        command_joints: Sequence[str],
        initial_positions: Optional[Sequence[float]] = None,
        *,
        timestep: float = MAX_TIMESTEP_S,
        integrator: str = "rk4",
        armature: PerJoint = 0.0,
        mismatch: Mismatch = Mismatch(),
        payload_link: Optional[str] = None,
        brake_deceleration: float = 20.0,
        source: str = "model",
        source_field: str = "robot_description",
    ) -> None:
        if not (math.isfinite(brake_deceleration) and brake_deceleration > 0.0):
            raise PlantConfigError("brake_deceleration", f"must be > 0, got {brake_deceleration!r}")
        command_joints = [str(j) for j in command_joints]
        if not command_joints:
            raise PlantConfigError("command_joints", "must name at least one joint")
        if len(set(command_joints)) != len(command_joints):
            raise PlantConfigError("command_joints", f"has duplicate joint names: {command_joints}")
        n = len(command_joints)
        arm, mismatch = check_settings(n, timestep, integrator, armature, mismatch)
        scale = mismatch.mass_scale
        damping, friction, arm_error = (
            np.array(v) for v in (mismatch.damping, mismatch.friction_loss, mismatch.armature)
        )

        self.payload_link = payload_link or None
        self._payload_body = -1
        spec.compiler.fusestatic = False
        if self.payload_link is not None:
            body = spec.body(self.payload_link)
            if body is None:
                raise PlantConfigError("payload_link", f"names no link (body) of the model: {self.payload_link!r}")
            body.add_body(name=self.payload_link + PAYLOAD_BODY_SUFFIX)
        try:
            m = spec.compile()
        except Exception as exc:  # mujoco raises ValueError with the compiler's message
            raise PlantConfigError(source_field, f"MuJoCo cannot compile {source}: {exc}") from None
        m.opt.timestep = float(timestep)
        m.opt.integrator = INTEGRATORS[integrator]
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
        bad = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            for j in range(m.njnt)
            if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        ]
        if bad or m.njnt == 0:
            raise PlantConfigError(
                source_field, f"only hinge and slide joints are supported, {source} has {bad or 'no joints'}"
            )
        self.model = m
        self.joint_names: List[str] = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
        self.command_joints = command_joints
        unknown = [j for j in command_joints if j not in self.joint_names]
        if unknown:
            raise PlantConfigError(
                "command_joints", f"names unknown joints {unknown}; the model's joints are {self.joint_names}"
            )
        jid = np.array([self.joint_names.index(j) for j in command_joints])
        self._cmd_q = m.jnt_qposadr[jid].copy()
        self._cmd_v = m.jnt_dofadr[jid].copy()
        held = np.array([j for j in range(m.njnt) if j not in set(jid.tolist())], dtype=int)
        self.held_joints = [self.joint_names[j] for j in held]
        self._held_q = m.jnt_qposadr[held].copy()
        self._held_v = m.jnt_dofadr[held].copy()
        self._all_q = m.jnt_qposadr.copy()
        self._all_v = m.jnt_dofadr.copy()

        # physical armature and mismatch on the commanded joints, mass scale on every body
        m.dof_armature[self._cmd_v] += arm + arm_error
        m.dof_damping[self._cmd_v] += damping
        m.dof_frictionloss[self._cmd_v] += friction
        m.body_mass[1:] *= scale
        m.body_inertia[1:] *= scale
        d = mujoco.MjData(m)
        mujoco.mj_setConst(m, d)
        self.armature = arm
        self.mismatch = mismatch

        # initial pose: the model's reference pose (0) where it lies inside the joint range (by
        # 1 % of the range), else the middle of the range; then the given positions of the
        # command joints
        q0 = m.qpos0.copy()
        limited = m.jnt_limited.astype(bool)
        lo = np.where(limited, m.jnt_range[:, 0], -np.inf)
        hi = np.where(limited, m.jnt_range[:, 1], np.inf)
        ref = q0[self._all_q]
        margin = np.where(limited, 0.01 * (hi - lo), 0.0)
        inside = (ref >= lo + margin) & (ref <= hi - margin)
        q0[self._all_q] = np.where(inside, ref, 0.5 * (m.jnt_range[:, 0] + m.jnt_range[:, 1]))
        if initial_positions is not None and len(initial_positions) > 0:
            qi = [float(v) for v in initial_positions]
            if len(qi) != n or not all(math.isfinite(v) for v in qi):
                raise PlantConfigError(
                    "initial_positions", f"must be {n} finite numbers (one per command joint), got {qi}"
                )
            outside = [
                f"{name} {v:g} not in [{lo[j]:g}, {hi[j]:g}]"
                for name, v, j in zip(command_joints, qi, jid)
                if not (lo[j] - 1e-9 <= v <= hi[j] + 1e-9)
            ]
            if outside:
                raise PlantConfigError("initial_positions", "outside the joint range: " + "; ".join(outside))
            q0[self._cmd_q] = qi
        d.qpos[:] = q0
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)

        # PD hold of the other joints on their effective inertia at the initial pose
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        m_eff = 1.0 / np.diag(np.linalg.inv(full))
        omega = HOLD_OMEGA_H / m.opt.timestep
        self._hold_kp = m_eff[self._held_v] * omega * omega
        self._hold_kd = 2.0 * m_eff[self._held_v] * omega
        self._hold_q = q0[self._held_q].copy()
        m.jnt_stiffness[held] = self._hold_kp
        m.qpos_spring[self._held_q] = self._hold_q
        m.dof_damping[self._held_v] += self._hold_kd
        if integrator == "rk4":
            rate = m.dof_damping * (1.0 / m_eff) * m.opt.timestep
            worst = int(np.argmax(rate))
            if rate[worst] > MAX_RK4_DAMPING_H:
                name = self.joint_names[list(self._all_v).index(worst)]
                raise PlantConfigError(
                    "mismatch.damping",
                    f"gives {m.dof_damping[worst]:g} on joint {name}, too much for rk4 at "
                    f"timestep {m.opt.timestep:g} s (b h / m_eff = {rate[worst]:.2f} > "
                    f"{MAX_RK4_DAMPING_H}); use a smaller timestep or integrator euler",
                )
        mujoco.mj_forward(m, d)
        self.data = d
        self.timestep = float(m.opt.timestep)
        self.integrator = integrator
        self.source = source
        self.brake_decel = float(brake_deceleration)
        self.brake_engaged = True
        if self.payload_link is not None:
            self._payload_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.payload_link + PAYLOAD_BODY_SUFFIX)
        # numpy views of the state and of the applied generalized forces, created once, and
        # the index work of the hot path done here: slices where the indices are consecutive
        self._qpos = d.qpos
        self._qvel = d.qvel
        self._qfrc = d.qfrc_applied
        self._cmd_dofs = _as_slice(self._cmd_v)
        self._cmd_qs = _as_slice(self._cmd_q)
        self._all_qs = _as_slice(self._all_q)
        self._all_vs = _as_slice(self._all_v)
        self._n_joints = m.njnt
        self._cmd_list = jid.tolist()
        self._held_list = list(
            zip(
                held.tolist(),
                self._held_q.tolist(),
                self._held_v.tolist(),
                self._hold_kp.tolist(),
                self._hold_kd.tolist(),
                self._hold_q.tolist(),
            )
        )

    # -- construction ----------------------------------------------------------------------------
    @classmethod
    def from_urdf(cls, urdf: str, command_joints: Sequence[str], *args, **kwargs) -> "MujocoPlant":
        """From a URDF string (e.g. the ``robot_description`` of robot_state_publisher)."""
        try:
            spec = mujoco.MjSpec.from_string(urdf_for_mujoco(urdf))
        except PlantConfigError:
            raise
        except Exception as exc:
            raise PlantConfigError("robot_description", f"MuJoCo cannot load the URDF: {exc}") from None
        kwargs.setdefault("source", f"URDF {spec.modelname!r}")
        return cls(spec, command_joints, *args, **kwargs)

    @classmethod
    def from_mjcf_file(cls, path: str, command_joints: Sequence[str], *args, **kwargs) -> "MujocoPlant":
        """From an MJCF file (its actuators and contacts are disabled, its timestep replaced)."""
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except Exception as exc:
            raise PlantConfigError("mjcf_file", f"MuJoCo cannot load {path}: {exc}") from None
        kwargs.setdefault("source", f"MJCF {path}")
        kwargs.setdefault("source_field", "mjcf_file")
        return cls(spec, command_joints, *args, **kwargs)

    # -- state -----------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time (s)."""
        return self.data.time

    @property
    def q(self) -> np.ndarray:
        """Positions of the command joints, in ``command_joints`` order (a copy; rad or m)."""
        return self._qpos[self._cmd_qs].copy()

    @property
    def qd(self) -> np.ndarray:
        """Velocities of the command joints, in ``command_joints`` order (a copy; rad/s or m/s)."""
        return self._qvel[self._cmd_dofs].copy()

    def command_state(self) -> Tuple[List[float], List[float]]:
        """:attr:`q` and :attr:`qd` as lists (the closed loop's per-step read; rad, rad/s or m, m/s)."""
        return self._qpos[self._cmd_qs].tolist(), self._qvel[self._cmd_dofs].tolist()

    def positions(self) -> List[float]:
        """Positions of every joint, :attr:`joint_names` order."""
        return self._qpos[self._all_qs].tolist()

    def velocities(self) -> List[float]:
        """Velocities of every joint, :attr:`joint_names` order."""
        return self._qvel[self._all_vs].tolist()

    def efforts(self, tau: Sequence[float]) -> List[float]:
        """Generalized forces applied to every joint (:attr:`joint_names` order) while ``tau`` is
        commanded: ``tau`` on the command joints, the PD's force on the held joints; 0 while braked."""
        e = [0.0] * self._n_joints
        if self.brake_engaged:
            return e
        for i, v in zip(self._cmd_list, tau):
            e[i] = float(v)
        qpos, qvel = self._qpos, self._qvel
        for i, qa, va, kp, kd, q_hold in self._held_list:
            e[i] = -kp * (float(qpos[qa]) - q_hold) - kd * float(qvel[va])
        return e

    # -- payload ---------------------------------------------------------------------------------
    def set_payload(self, force_n: Sequence[float], torque_nm: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """A wrench in the world frame at the origin of ``payload_link`` from now on (N, N m)."""
        if self._payload_body < 0:
            raise PlantConfigError("payload_link", "is not set: a payload cannot be applied")
        w = [float(v) for v in force_n] + [float(v) for v in torque_nm]
        if len(w) != 6 or not all(math.isfinite(v) for v in w):
            raise ValueError(f"payload must be 3 + 3 finite numbers, got {w}")
        self.data.xfrc_applied[self._payload_body] = w

    @property
    def payload(self) -> np.ndarray:
        """The payload wrench (force N, torque N m; world frame), zeros if none."""
        if self._payload_body < 0:
            return np.zeros(6)
        return self.data.xfrc_applied[self._payload_body].copy()

    # -- stepping --------------------------------------------------------------------------------
    def advance(self, tau: Sequence[float], duration: float) -> None:
        """Integrate ``duration`` seconds (a whole number of timesteps) with ``tau`` (N m,
        ``command_joints`` order) held; while braked, brake steps instead."""
        n = int(round(duration / self.timestep))
        if n < 0 or abs(n * self.timestep - duration) > 1e-9 * max(1.0, duration):
            raise ValueError(f"duration {duration!r} s is not a whole number of {self.timestep:g} s steps")
        self.advance_steps(tau, self.timestep, n)

    def advance_steps(self, tau: Sequence[float], h: float, n: int) -> None:
        """``n`` MuJoCo steps with ``tau`` held (``h`` must be the timestep); or ``n`` brake steps."""
        if h != self.timestep:
            raise ValueError(f"step {h!r} s differs from the MuJoCo timestep {self.timestep!r} s")
        if n <= 0:
            return
        if self.brake_engaged:
            self._brake(h, n)
            return
        self._qfrc[self._cmd_dofs] = tau
        mujoco.mj_step(self.model, self.data, n)

    def _brake(self, h: float, n: int) -> None:
        dv = self.brake_decel * h
        qpos, qvel = self._qpos, self._qvel
        for _ in range(n):
            v = qvel[self._all_v]
            v_new = np.where(v > dv, v - dv, np.where(v < -dv, v + dv, 0.0))
            qpos[self._all_q] += 0.5 * (v + v_new) * h
            qvel[self._all_v] = v_new
            self.data.time += h
