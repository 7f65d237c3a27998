"""Any arm from its URDF: a Pinocchio model behind :class:`RobotModel`.

Built once (configure), kept apart from its scratch data (the hot path).  The controlled joints
are 1-DOF joints of the URDF (revolute, continuous, prismatic); every other joint is locked at a
reference position (``pin.buildReducedModel``), which the node sets to the measured positions
once those are known.  A continuous joint has ``nq = 2`` (cos, sin) in Pinocchio and one angle
here.  Computed torque (eq. 62, general form) is ``rnea(q, qdot, nu)``, which includes the
per-joint ``armature`` (rotor inertia reflected through the gear, kg m^2; URDF has no tag for
it, so it is a parameter), plus the URDF's ``<dynamics damping friction>`` when
``compensate_friction`` (Coulomb friction through a smooth sign of width ``friction_eps``).
A payload announced as a world-frame force at a link adds ``-J(q)^T F``.

Units: rad (m), rad/s, rad/s^2, N m (N), kg m^2.  Pinocchio is imported here only.
"""

from __future__ import annotations

import math
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from constrained_smc_ros.core import compiled
from constrained_smc_ros.core.checks import vector
from constrained_smc_ros.formats.urdf_limits import soft_limits
from constrained_smc_ros.models.base import RobotModel

INF = math.inf
#: writes q, qdot, nu into the one buffer rnea reads (a plain copy; None: numpy's slice assignment)
_PACK = compiled.ALGORITHM1.pack_doubles if compiled.ALGORITHM1 is not None else None


def _kind(joint) -> str:
    name = joint.shortname()
    if name.startswith("JointModelRUB"):
        return "continuous"
    if name.startswith("JointModelR"):
        return "revolute"
    if name.startswith("JointModelP"):
        return "prismatic"
    return name


def _limit(value: float) -> float:
    """Pinocchio fills a missing URDF limit with a huge number or 0; both mean none here."""
    v = float(value)
    return v if math.isfinite(v) and 0.0 < v < 1e10 else INF


class UrdfModel(RobotModel):
    """Pinocchio model of the ``joints`` of a URDF.

    Args:
        urdf_xml: the URDF as a string (``robot_description``).
        joints: the controlled joints, command order.
        armature: kg m^2, one value or one per controlled joint.
        locked_positions: reference positions (rad) of joints that are not controlled; missing
            ones are locked at Pinocchio's neutral position.
        compensate_friction: add the URDF's ``<dynamics damping friction>`` to the torque.
        friction_eps: rad/s, width of the smooth sign of the Coulomb term.

    Raises:
        ValueError: the URDF does not parse, a joint is unknown, not 1-DOF, or named twice.
    """

    def __init__(self, urdf_xml: str, joints: Sequence[str], armature: "float | Sequence[float]" = 0.0,
                 locked_positions: Optional[Mapping[str, float]] = None, compensate_friction: bool = True,
                 friction_eps: float = 0.01) -> None:
        if not isinstance(urdf_xml, str) or "<robot" not in urdf_xml:
            raise ValueError("robot_description must be a URDF string (<robot ...>)")
        try:
            full = pin.buildModelFromXML(urdf_xml)
        except (RuntimeError, ValueError) as exc:
            raise ValueError(f"the URDF does not parse: {exc}") from None
        names = [str(j) for j in joints]
        if not names or len(set(names)) != len(names):
            raise ValueError(f"joints must be distinct names, got {names!r}")
        known = {full.names[i]: i for i in range(1, full.njoints)}
        for n in names:
            if n not in known:
                raise ValueError(f"joint {n!r} is not a movable joint of the URDF; it has {sorted(known)}")
            kind = _kind(full.joints[known[n]])
            if kind not in ("revolute", "continuous", "prismatic"):
                raise ValueError(f"joint {n!r} is a {kind}: only revolute, continuous and prismatic joints "
                                 "can be controlled")
        if not (math.isfinite(friction_eps) and friction_eps > 0.0):
            raise ValueError(f"friction_eps must be > 0, got {friction_eps!r}")
        self._full = full
        self.joint_names = tuple(names)
        self.locked_joint_names = tuple(n for n in known if n not in names)
        self.armature = (vector("armature", [armature] * len(names), len(names), non_negative=True)
                         if isinstance(armature, (int, float)) else
                         vector("armature", armature, len(names), non_negative=True))
        self.compensate_friction = bool(compensate_friction)
        self.friction_eps = float(friction_eps)
        self.payload_link: Optional[str] = None
        self._payload_force = (0.0, 0.0, 0.0)
        self._frame = None
        self.kinds = tuple(_kind(full.joints[known[n]]) for n in names)
        self._soft = soft_limits(urdf_xml, names)
        self.set_locked_positions(locked_positions or {})

    # -- configuration (not the hot path) -----------------------------------------------------
    def set_locked_positions(self, positions: Mapping[str, float]) -> None:
        """Rebuild the reduced model with the uncontrolled joints locked at ``positions`` (rad)."""
        full = self._full
        q_ref = pin.neutral(full)
        for name, value in positions.items():
            if name not in self.locked_joint_names:
                continue
            v = float(value)
            if not math.isfinite(v):
                raise ValueError(f"locked position of {name!r} must be finite, got {value!r}")
            jid = full.getJointId(name)
            j = full.joints[jid]
            if j.nq == 2:  # continuous
                q_ref[j.idx_q], q_ref[j.idx_q + 1] = math.cos(v), math.sin(v)
            else:
                q_ref[j.idx_q] = v
        self.locked_positions: Dict[str, float] = {n: float(positions.get(n, 0.0)) for n in self.locked_joint_names}
        lock_ids = [full.getJointId(n) for n in self.locked_joint_names]
        model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full.copy()
        self.model = model
        self.data = model.createData()
        ids = [model.getJointId(n) for n in self.joint_names]
        self._iq = tuple(model.joints[i].idx_q for i in ids)
        self._iv = tuple(model.joints[i].idx_v for i in ids)
        self._continuous = tuple(model.joints[i].nq == 2 for i in ids)
        for k, iv in enumerate(self._iv):
            model.armature[iv] = self.armature[k]
        self.velocity_limits = tuple(_limit(model.velocityLimit[iv]) for iv in self._iv)
        self.effort_limits = tuple(_limit(model.effortLimit[iv]) for iv in self._iv)
        lower, upper = [], []
        for k, iq in enumerate(self._iq):
            lo, up = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
            if self._continuous[k] or not (math.isfinite(lo) and math.isfinite(up)) or lo >= up or up - lo > 1e10:
                lo, up = -INF, INF
            lower.append(lo)
            upper.append(up)
        self.position_lower, self.position_upper = tuple(lower), tuple(upper)
        # the range a controller keeps to: the <safety_controller> soft limits inside the hard ones
        self.soft_position_lower = tuple(max(lo, self._soft[n][0]) if math.isfinite(lo) else lo
                                         for n, lo in zip(self.joint_names, lower))
        self.soft_position_upper = tuple(min(up, self._soft[n][1]) if math.isfinite(up) else up
                                         for n, up in zip(self.joint_names, upper))
        self.damping = tuple(float(model.damping[iv]) for iv in self._iv)
        self.friction = tuple(float(model.friction[iv]) for iv in self._iv)
        # (damping, Coulomb friction) per joint that computed_torque adds; () when none is
        compensated = self.compensate_friction and (any(self.damping) or any(self.friction))
        self._comp = tuple(zip(self.damping, self.friction)) if compensated else ()
        self._coulomb = compensated and any(self.friction)
        self._damping_v, self._friction_v = np.array(self.damping), np.array(self.friction)
        # The controlled joints are the reduced model's only joints; their order there is the
        # URDF tree's.  The simple, fast case (revolute/prismatic, same order) copies vectors.
        self._identity = (model.nq == model.nv == self.nv and self._iq == tuple(range(self.nv)))
        if self._identity:  # q, qdot, nu as views of one buffer: one copy per computed torque
            nv = self.nv
            self._qva = np.zeros(3 * nv)
            self._q, self._v, self._a = self._qva[:nv], self._qva[nv:2 * nv], self._qva[2 * nv:]
            self._q[:] = pin.neutral(model)
        else:
            self._q = pin.neutral(model)
            self._v = np.zeros(model.nv)
            self._a = np.zeros(model.nv)
        self._t = np.zeros(model.nv)
        if self.payload_link is not None:
            self.set_payload(self.payload_link, self._payload_force)

    def set_payload(self, link: Optional[str], force_world_n: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """A force ``F`` (N, world frame) at the origin of ``link``: ``-J^T F`` is added to the
        torque (the model knows it).  ``link=None`` or a zero force removes it."""
        f = vector("payload force", force_world_n, 3)
        if link is None or not any(f):
            self.payload_link, self._payload_force, self._frame = link, (0.0, 0.0, 0.0), None
            return
        if not self.model.existFrame(link):
            raise ValueError(f"payload link {link!r} is not a frame of the URDF")
        self.payload_link, self._payload_force = link, f
        self._frame = self.model.getFrameId(link)
        self._force = np.array(f)

    # -- hot path -----------------------------------------------------------------------------
    def _load_q(self, q: Sequence[float]) -> np.ndarray:
        if self._identity:
            self._q[:] = q
        else:
            qp = self._q
            for k, iq in enumerate(self._iq):
                if self._continuous[k]:
                    qp[iq], qp[iq + 1] = math.cos(q[k]), math.sin(q[k])
                else:
                    qp[iq] = q[k]
        return self._q

    def _to_joint_order(self, vec: np.ndarray) -> List[float]:
        if self._identity:
            return vec.tolist()
        return [float(vec[iv]) for iv in self._iv]

    def _load_v(self, dst: np.ndarray, values: Sequence[float]) -> np.ndarray:
        if self._identity:
            dst[:] = values
        else:
            for k, iv in enumerate(self._iv):
                dst[iv] = values[k]
        return dst

    def computed_torque(self, q: Sequence[float], qd: Sequence[float], nu: Sequence[float]) -> List[float]:
        """Eq. (62), general form: ``rnea(q, qdot, nu)`` (with armature) + known friction - ``J^T F``, N m."""
        if self._identity:  # revolute/prismatic joints in tree order: plain copies, numpy to the end (the hot path)
            qp, v = self._q, self._v
            if _PACK is not None:
                _PACK(self._qva, q, qd, nu)
            else:
                self._qva[:] = [*q, *qd, *nu]
            tau_v = pin.rnea(self.model, self.data, qp, v, self._a)
            if self._frame is not None:  # the announced payload: -J^T F
                jac = pin.computeFrameJacobian(self.model, self.data, qp, self._frame, pin.LOCAL_WORLD_ALIGNED)
                tau_v -= self._force @ jac[:3]
            if self._comp:  # the known friction, in the order of the list form below
                tau_v += self._damping_v * v
                if self._coulomb:
                    tau_v += self._friction_v * v / (np.abs(v) + self.friction_eps)
            return tau_v.tolist()
        qp = self._load_q(q)
        tau = self._to_joint_order(pin.rnea(self.model, self.data, qp, self._load_v(self._v, qd),
                                            self._load_v(self._a, nu)))
        if self._frame is not None:  # the announced payload: -J^T F
            jac = pin.computeFrameJacobian(self.model, self.data, qp, self._frame, pin.LOCAL_WORLD_ALIGNED)
            load = self._to_joint_order(self._force @ jac[:3])
            tau = [t - x for t, x in zip(tau, load)]
        if self._comp:
            eps = self.friction_eps
            tau = [t + d * v for t, d, v in zip(tau, self.damping, qd)]
            if self._coulomb:
                tau = [t + f * v / (abs(v) + eps) for t, f, v in zip(tau, self.friction, qd)]
        return tau

    def forward_dynamics(self, q: Sequence[float], qd: Sequence[float], tau: Sequence[float]) -> List[float]:
        """:meth:`computed_torque` solved for the acceleration (rad/s^2): Pinocchio's ``aba`` (which
        has the armature, as ``rnea`` does) on ``tau`` minus the known friction plus the announced
        payload's ``J^T F``, so that ``forward_dynamics(q, qd, computed_torque(q, qd, nu)) == nu``."""
        if self._comp:  # the friction computed_torque adds, taken off again (joint order)
            eps = self.friction_eps
            if self._coulomb:
                tau = [t - d * v - f * v / (abs(v) + eps) for t, v, (d, f) in zip(tau, qd, self._comp)]
            else:  # viscous only (the Panda's URDF)
                tau = [t - d * v for t, d, v in zip(tau, self.damping, qd)]
        model, data = self.model, self.data
        qp = self._load_q(q)
        v = self._load_v(self._v, qd)
        t = self._load_v(self._t, tau)
        if self._frame is not None:  # the announced payload acts on the model: + J^T F
            jac = pin.computeFrameJacobian(model, data, qp, self._frame, pin.LOCAL_WORLD_ALIGNED)
            t += self._force @ jac[:3]
        return self._to_joint_order(pin.aba(model, data, qp, v, t))

    def gravity(self, q: Sequence[float]) -> List[float]:
        """``g(q)`` minus the announced payload's ``J^T F``, N m."""
        qp = self._load_q(q)
        g = self._to_joint_order(pin.computeGeneralizedGravity(self.model, self.data, qp))
        if self._frame is not None:
            jt = pin.computeFrameJacobian(self.model, self.data, qp, self._frame, pin.LOCAL_WORLD_ALIGNED)
            load = self._to_joint_order(jt[:3].T @ self._force)
            g = [a - b for a, b in zip(g, load)]
        return g

    def mass_matrix(self, q: Sequence[float]) -> List[List[float]]:
        """``M(q)`` with armature (Pinocchio's ``crba``), kg m^2."""
        m = pin.crba(self.model, self.data, self._load_q(q))
        iv = self._iv
        return [[float(m[a, b]) for b in iv] for a in iv]

    def control_frames(self, links: Sequence[str] = ()) -> Tuple[int, ...]:
        """Frame ids of the controlled joints' child links (chain order) and of ``links`` (e.g. the
        tool or payload link), for :meth:`frame_points`."""
        model = self.model
        ids = []
        for name in self.joint_names:
            jid = model.getJointId(name)
            body = [f for f in range(model.nframes) if model.frames[f].parentJoint == jid
                    and model.frames[f].type == pin.FrameType.BODY]
            if body:
                ids.append(body[0])
        for link in links:
            if not model.existFrame(link):
                raise ValueError(f"link {link!r} is not a frame of the URDF")
            f = model.getFrameId(link)
            if f not in ids:
                ids.append(f)
        return tuple(ids)

    def frame_points(self, q: Sequence[float], frames: Sequence[int], midpoints: bool = True
                     ) -> Tuple[List[Tuple[float, float, float]], List[List[List[float]]]]:
        """Positions (m, world frame) of the origins of ``frames`` and, with ``midpoints``, of the
        midpoint between each consecutive pair, with their 3 x N translational Jacobians (m/rad,
        controlled joints' order).  A midpoint lies on the segment between two origins, both fixed
        in the link between them, so its Jacobian is their mean."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, self._load_q(q))
        pin.updateFramePlacements(model, data)
        iv = self._iv
        points, jacs = [], []
        for f in frames:
            jac = pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)
            points.append(tuple(float(x) for x in data.oMf[f].translation))
            jacs.append([[float(jac[r, k]) for k in iv] for r in range(3)])
        if midpoints:
            for a in range(len(frames) - 1):
                pa, pb = points[a], points[a + 1]
                ja, jb = jacs[a], jacs[a + 1]
                points.append(tuple(0.5 * (x + y) for x, y in zip(pa, pb)))
                jacs.append([[0.5 * (x + y) for x, y in zip(ra, rb)] for ra, rb in zip(ja, jb)])
        return points, jacs

    def payload_jacobian(self, q: Sequence[float], link: Optional[str] = None) -> List[List[float]]:
        """Translational Jacobian (world frame) of ``link``, default the last controlled joint's
        child frame, m/rad."""
        model = self.model
        if link is None:
            frame = max(range(model.nframes), key=lambda f: (model.frames[f].parentJoint, f))
        else:
            if not model.existFrame(link):
                raise ValueError(f"link {link!r} is not a frame of the URDF")
            frame = model.getFrameId(link)
        jac = pin.computeFrameJacobian(model, self.data, self._load_q(q), frame, pin.LOCAL_WORLD_ALIGNED)
        return [[float(jac[r, iv]) for iv in self._iv] for r in range(3)]


def movable_joints(urdf_xml: str) -> Tuple[str, ...]:
    """Names of the URDF's movable joints, in tree order (for error messages and defaults)."""
    full = pin.buildModelFromXML(urdf_xml)
    return tuple(full.names[i] for i in range(1, full.njoints))
