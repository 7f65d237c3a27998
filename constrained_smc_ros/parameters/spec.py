"""Parameter specifications as data: one :class:`Param` per parameter, one :class:`NodeSpec` per node.

The small equivalent of ros2_controllers' generate_parameter_library: each parameter has a name, a
ROS type, a default, a unit, an allowed range or check, whether it may change while the node runs,
and one line of description.  From a spec come the declarations on the node
(:mod:`constrained_smc_ros.ros.params`), the per-value checks (:meth:`NodeSpec.checked`), the
runtime-change check (:meth:`NodeSpec.runtime_problem`) and ``docs/parameters.md``
(:mod:`constrained_smc_ros.parameters.docs`).  No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from constrained_smc_ros.parameters.checks import Check, ParameterError

#: the ROS parameter types a :class:`Param` may have; ``any``: declared without a type (dynamic)
ROS_TYPES = ("bool", "integer", "double", "string", "integer_array", "double_array", "string_array", "any")


@dataclass(frozen=True)
class Param:
    """One parameter of a node.

    ``default`` None: declared without a default (the value is None until given).  ``runtime``:
    the node applies a new value while it runs (its descriptor is then not read-only);
    ``read_only`` None follows ``not runtime``.  ``check`` is applied by :meth:`NodeSpec.checked`;
    ``rule`` documents a check the node makes with other parameters (``check.text`` otherwise).
    ``only``: the condition under which the node declares it ('' = always).  ``dynamic`` None:
    :attr:`dynamic_typing` follows the type.
    """

    name: str
    type: str
    default: Any
    description: str
    unit: str = ""
    check: Optional[Check] = None
    rule: str = ""
    runtime: bool = False
    read_only: Optional[bool] = None
    only: str = ""
    dynamic: Optional[bool] = None

    def __post_init__(self) -> None:
        if self.type not in ROS_TYPES:
            raise ValueError(f"{self.name}: type {self.type!r} is not one of {ROS_TYPES}")
        if self.runtime and self.read_only:
            raise ValueError(f"{self.name}: a runtime parameter cannot be read-only")

    @property
    def is_read_only(self) -> bool:
        """The descriptor's ``read_only``."""
        return (not self.runtime) if self.read_only is None else self.read_only

    @property
    def dynamic_typing(self) -> bool:
        """Numbers take integers as well as floats (``-p rate_hz:=500``); ``any`` takes every type."""
        return self.type in ("double", "double_array", "any") if self.dynamic is None else self.dynamic

    @property
    def rule_text(self) -> str:
        return self.check.text if self.check is not None else self.rule


@dataclass(frozen=True)
class ParamPattern:
    """Parameters declared only where the user gives one, named ``prefix.<group>.<name>``
    (e.g. ``gains.<joint>.<name>``) with ``name`` one of ``defaults``."""

    prefix: str
    group: str
    type: str
    defaults: Mapping[str, Any]
    description: str  # with {group} and {name}
    runtime: bool = False
    unit: str = ""

    @property
    def pattern(self) -> str:
        return f"{self.prefix}.<{self.group}>.<name>"

    def expand(self, given: Iterable[str], groups: Sequence[str]) -> List[Param]:
        """The :class:`Param` of each given name under ``prefix.``; :class:`ParameterError` for one
        whose group is not in ``groups`` or whose name is not in ``defaults``."""
        out = []
        for full in sorted(given):
            if not full.startswith(self.prefix + "."):
                continue
            parts = full.split(".")
            if len(parts) != 3 or parts[1] not in groups or parts[2] not in self.defaults:
                raise ParameterError(
                    f"parameter '{full}': per-joint overrides are {self.prefix}.<{self.group}>.<name> with a "
                    f"{self.group} of {list(groups)} and a name of {list(self.defaults)}")
            out.append(Param(full, self.type, self.defaults[parts[2]],
                             self.description.format(group=parts[1], name=parts[2]), unit=self.unit,
                             runtime=self.runtime))
        return out


def checked(params: Iterable[Param], values: Mapping[str, Any]) -> Dict[str, Any]:
    """``values`` with each parameter's :class:`Check` applied (in the order of ``params``) to its value."""
    out = dict(values)
    for p in params:
        if p.check is not None and p.name in values:
            out[p.name] = p.check(p.name, values[p.name])
    return out


@dataclass(frozen=True)
class NodeSpec:
    """The parameters of one node (``node``: its default name; ``module``: its ``python -m`` form)."""

    node: str
    module: str
    params: Tuple[Param, ...]
    patterns: Tuple[ParamPattern, ...] = ()
    notes: str = ""
    _index: Dict[str, Param] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for p in self.params:
            if p.name in self._index:
                raise ValueError(f"{self.node}: parameter {p.name!r} twice")
            self._index[p.name] = p

    def __getitem__(self, name: str) -> Param:
        return self._index[name]

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def names(self) -> List[str]:
        return [p.name for p in self.params]

    def select(self, only: str = "") -> Tuple[Param, ...]:
        """The parameters declared under condition ``only`` ('' = always)."""
        return tuple(p for p in self.params if p.only == only)

    def checked(self, values: Mapping[str, Any]) -> Dict[str, Any]:
        """:func:`checked` with this spec's parameters."""
        return checked(self.params, values)

    def check(self, name: str, value: Any) -> Any:
        """One value through its parameter's check."""
        p = self._index[name]
        return p.check(name, value) if p.check is not None else value

    def runtime_problem(self, names: Iterable[str], also: Iterable[str] = ()) -> Optional[str]:
        """Why setting ``names`` while running is refused (None if they all may change; ``also``:
        further runtime names, e.g. the declared pattern parameters)."""
        extra = set(also)
        bad = [n for n in names if not (n in self._index and self._index[n].runtime) and n not in extra]
        return f"parameter(s) {bad} can only be set at start-up" if bad else None
