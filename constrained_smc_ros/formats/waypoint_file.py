"""The joint-space waypoint file (YAML): its format, its check, and its reading.

:func:`parse_joint_waypoints` checks a parsed document against :data:`WAYPOINT_FILE_FORMAT` and
gives a :class:`~constrained_smc_ros.core.sequencers.JointSpaceTask`; each error is one line that
names the file and the key.  :func:`load_joint_waypoints` reads the file first.  No ROS.
"""

from __future__ import annotations

import math
import os
from typing import Any, List, Mapping, Optional, Sequence, Tuple, Union

from constrained_smc_ros.core.paper import GRAVITY_M_S2
from constrained_smc_ros.core.sequencers import START_NAME, JointSpaceTask, JointWaypoint, Payload

#: the file format :func:`load_joint_waypoints` accepts (documentation; every key is required
#: except ``payload``, and no other key is allowed)
WAYPOINT_FILE_FORMAT = """\
joints: [panda_joint1, panda_joint2, ...]   # the controlled joints, in command order
start: [...]                                 # rad: the simulator's initial positions of these joints
tolerance_rad: 0.01                          # a waypoint is reached when max_j |w_j - q_j| < tolerance_rad
funnel: {a: 26.26, b: 10.0}                  # l_j = (a (w_j - q_j)^2 + b) deg/s with w - q in rad: eq. (61) per joint
waypoints:
  - name: B
    positions: [...]                         # rad
    payload: {link: panda_link8, mass_kg: 2.0}   # optional: from arrival on, a weight of m * 9.81 N
                                                 # along world -z at that link
  - name: C
    positions: [...]
"""

_TOP_KEYS = ("joints", "start", "tolerance_rad", "funnel", "waypoints")
_FUNNEL_KEYS = ("a", "b")
_WAYPOINT_KEYS = ("name", "positions")
_WAYPOINT_OPTIONAL = ("payload",)
_PAYLOAD_KEYS = ("link", "mass_kg")


class _Checker:
    """Error messages that name the file and the key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, what: str) -> ValueError:
        return ValueError(f"{self.source}: key '{key}' {what}")

    def mapping(self, value: Any, key: str, required: Sequence[str], optional: Sequence[str] = ()) -> Mapping:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be a mapping with keys {list(required) + list(optional)}, "
                                 f"got {type(value).__name__}")
        extra = [str(k) for k in value if k not in required and k not in optional]
        if extra:
            raise self.fail(key, f"has unknown keys {extra}; allowed: {list(required) + list(optional)}")
        missing = [k for k in required if k not in value]
        if missing:
            where = "the file" if key == "<top level>" else f"'{key}'"
            names = ", ".join(f"'{self.join(key, k)}'" for k in missing)
            raise ValueError(f"{self.source}: missing key {names} in {where}")
        return value

    @staticmethod
    def join(key: str, sub: str) -> str:
        return sub if key == "<top level>" else f"{key}.{sub}"

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = ""
            if isinstance(value, str):
                try:
                    float(value)
                    hint = " (YAML 1.1 reads 1e-2 as text: write 1.0e-2)"
                except ValueError:
                    pass
            raise self.fail(key, f"must be a number, got {value!r}{hint}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(key, f"must be finite, got {value!r}")
        return v

    def numbers(self, value: Any, key: str, n: int) -> Tuple[float, ...]:
        if not isinstance(value, (list, tuple)):
            raise self.fail(key, f"must be a list of {n} numbers (one per joint), got {value!r}")
        if len(value) != n:
            raise self.fail(key, f"must have {n} values (one per joint of 'joints'), got {len(value)}")
        return tuple(self.number(v, f"{key}[{i}]") for i, v in enumerate(value))

    def name(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(key, f"must be a non-empty string, got {value!r}")
        return value


def parse_joint_waypoints(doc: Any, source: str = "<waypoints>") -> JointSpaceTask:
    """Check a parsed waypoint file (format: :data:`WAYPOINT_FILE_FORMAT`).

    Raises:
        ValueError: naming ``source`` and the key, for a missing or unknown key, a list of the
            wrong length, a non-finite or non-numeric value, ``tolerance_rad <= 0``, funnel
            ``a < 0`` or ``b <= 0``, duplicate joint or waypoint names, no waypoint, or more than
            one payload.
    """
    c = _Checker(source)
    top = c.mapping(doc, "<top level>", _TOP_KEYS)
    joints_raw = top["joints"]
    if not isinstance(joints_raw, (list, tuple)) or not joints_raw:
        raise c.fail("joints", f"must be a non-empty list of joint names, got {joints_raw!r}")
    joints = tuple(c.name(j, f"joints[{i}]") for i, j in enumerate(joints_raw))
    dup = sorted({j for j in joints if joints.count(j) > 1})
    if dup:
        raise c.fail("joints", f"names joints more than once: {dup}")
    n = len(joints)
    start = c.numbers(top["start"], "start", n)
    tol = c.number(top["tolerance_rad"], "tolerance_rad")
    if tol <= 0.0:
        raise c.fail("tolerance_rad", f"must be > 0 rad, got {tol!r}")
    funnel = c.mapping(top["funnel"], "funnel", _FUNNEL_KEYS)
    a = c.number(funnel["a"], "funnel.a")
    b = c.number(funnel["b"], "funnel.b")
    if a < 0.0:
        raise c.fail("funnel.a", f"must be >= 0 (deg/s per rad^2), got {a!r}")
    if b <= 0.0:
        raise c.fail("funnel.b", f"must be > 0 (deg/s), got {b!r}")
    wps = top["waypoints"]
    if not isinstance(wps, (list, tuple)) or not wps:
        raise c.fail("waypoints", f"must be a non-empty list of waypoints, got {wps!r}")
    goals: List[JointWaypoint] = []
    payload: Optional[Payload] = None
    for i, raw in enumerate(wps):
        key = f"waypoints[{i}]"
        wp = c.mapping(raw, key, _WAYPOINT_KEYS, _WAYPOINT_OPTIONAL)
        name = c.name(wp["name"], f"{key}.name")
        if name == START_NAME:
            raise c.fail(f"{key}.name", f"must not be {START_NAME!r} (the name of 'start')")
        if name in [g.name for g in goals]:
            raise c.fail(f"{key}.name", f"repeats the waypoint name {name!r}; names must be unique")
        goals.append(JointWaypoint(name, c.numbers(wp["positions"], f"{key}.positions", n)))
        if "payload" in wp:
            pk = f"{key}.payload"
            if payload is not None:
                raise c.fail(pk, f"is a second payload (the first is at {payload.at!r}); at most one is allowed")
            p = c.mapping(wp["payload"], pk, _PAYLOAD_KEYS)
            link = c.name(p["link"], f"{pk}.link")
            mass = c.number(p["mass_kg"], f"{pk}.mass_kg")
            if mass <= 0.0:
                raise c.fail(f"{pk}.mass_kg", f"must be > 0 kg, got {mass!r}")
            payload = Payload(name, (0.0, 0.0, -mass * GRAVITY_M_S2), link, mass)
    return JointSpaceTask(joints, start, tol, a, b, tuple(goals), payload, source)


def load_joint_waypoints(path: Union[str, "os.PathLike[str]"]) -> JointSpaceTask:
    """Read and check a joint-space waypoint file (YAML, :data:`WAYPOINT_FILE_FORMAT`).

    Raises:
        ValueError: the file cannot be read or parsed, or :func:`parse_joint_waypoints` rejects it;
            the message names the file.
    """
    import yaml  # PyYAML comes with rclpy (ros-rclpy requires it)

    source = os.fspath(path)
    try:
        with open(source, encoding="utf-8") as f:
            doc = yaml.safe_load(f)
    except OSError as exc:
        raise ValueError(f"{source}: cannot read the waypoint file: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{source}: not valid YAML: {exc}") from None
    return parse_joint_waypoints(doc, source)
