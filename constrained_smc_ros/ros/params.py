"""Declare a node's parameters from its spec (:mod:`constrained_smc_ros.parameters.spec`).

Each :class:`~constrained_smc_ros.parameters.spec.Param` becomes one ``declare_parameter`` with a
descriptor: its description, ``read_only`` unless it may change at runtime, and dynamic typing
for numbers, so that ``-p rate_hz:=500`` (an integer) works; the node's checks then reject
anything that is not a valid number.  A parameter without a default is declared with its type
(or none, type ``any``) and reads None until given.
"""

from __future__ import annotations

from typing import Any, Dict, Iterable

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from constrained_smc_ros.parameters.spec import Param

_UNSET_TYPES = {"string_array": Parameter.Type.STRING_ARRAY, "double_array": Parameter.Type.DOUBLE_ARRAY,
                "integer_array": Parameter.Type.INTEGER_ARRAY, "string": Parameter.Type.STRING,
                "double": Parameter.Type.DOUBLE, "integer": Parameter.Type.INTEGER, "bool": Parameter.Type.BOOL,
                "any": None}


def declare_param(node: Node, p: Param) -> Any:
    """Declare ``p`` on ``node`` and return its value (``[]`` for a list set to an empty list)."""
    # an unset parameter is declared with its type, or untyped where numbers may come as integers
    default = p.default if p.default is not None else (None if p.dynamic_typing else _UNSET_TYPES[p.type])
    node.declare_parameter(p.name, default, ParameterDescriptor(
        description=p.description, read_only=p.is_read_only, dynamic_typing=p.dynamic_typing))
    value = node.get_parameter_or(p.name).value
    # an empty list (``-p x:=[]``, ``x: []``) has no type in ROS 2 and arrives unset
    return [] if value is None and isinstance(p.default, list) else value


def declare_params(node: Node, params: Iterable[Param]) -> Dict[str, Any]:
    """Declare each of ``params``; their values by name."""
    return {p.name: declare_param(node, p) for p in params}


def parameter_overrides(node: Node) -> Iterable[str]:
    """The names given to the node at start-up (``-p``, ``--params-file``), declared or not."""
    return getattr(node, "_parameter_overrides", {}).keys()
