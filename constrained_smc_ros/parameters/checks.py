"""Value checks of node parameters: each returns the value converted or raises
:class:`ParameterError` with a message that names the parameter (no rclpy here)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, List, Optional, Sequence

from constrained_smc_ros.core import checks
from constrained_smc_ros.core.checks import per_joint_values


class ParameterError(ValueError):
    """A parameter value that the node cannot run with; the message names the parameter."""


def as_parameter_error(check: Callable[..., Any], name: str, *args: Any) -> Any:
    """``check(f"parameter '{name}'", *args)`` of :mod:`constrained_smc_ros.core.checks` (the one
    family of value checks), its ``ValueError`` raised as :class:`ParameterError`."""
    try:
        return check(f"parameter '{name}'", *args)
    except ParameterError:
        raise
    except ValueError as exc:
        raise ParameterError(str(exc)) from None


def check_positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0 (an int or a float, not a bool), else :class:`ParameterError`."""
    return as_parameter_error(checks.positive, name, value)


def check_non_negative(name: str, value: Any) -> float:
    """``value`` as a finite float >= 0 (an int or a float, not a bool), else :class:`ParameterError`."""
    return as_parameter_error(checks.non_negative, name, value)


def check_finite(name: str, value: Any) -> float:
    """``value`` as a finite float (an int or a float, not a bool), else :class:`ParameterError`."""
    return as_parameter_error(checks.real, name, value)


def check_at_least_one(name: str, value: Any) -> int:
    """``value`` as an int >= 1, else :class:`ParameterError`."""
    v = int(value)
    if v < 1:
        raise ParameterError(f"parameter '{name}' must be >= 1, got {v}")
    return v


def check_joints(name: str, value: Sequence[str], expected: Optional[int] = None) -> List[str]:
    """Joint names: non-empty, unique, and ``expected`` many if given."""
    joints = [str(j) for j in value]
    if not joints or any(not j for j in joints):
        raise ParameterError(f"parameter '{name}' must list non-empty joint names, got {joints}")
    if len(set(joints)) != len(joints):
        raise ParameterError(f"parameter '{name}' has duplicate joint names: {joints}")
    if expected is not None and len(joints) != expected:
        raise ParameterError(f"parameter '{name}' must name {expected} joints for the two-link model, got {joints}")
    return joints


def check_array(name: str, value: Sequence[float], length: int, positive: bool = True) -> List[float]:
    """A float array of ``length`` finite values (> 0 if ``positive``)."""
    values = [float(v) for v in value]
    if len(values) != length or not all(math.isfinite(v) for v in values) or (
            positive and not all(v > 0.0 for v in values)):
        rule = "positive" if positive else "finite"
        raise ParameterError(f"parameter '{name}' must be {length} {rule} numbers, got {values}")
    return values


def check_per_joint(name: str, value: Any, n: int, minimum: float = 0.0, strict: bool = True) -> List[float]:
    """:func:`~constrained_smc_ros.core.checks.per_joint_values` with :class:`ParameterError`."""
    try:
        return per_joint_values(name, value, n, minimum, strict)
    except ValueError as exc:  # per_joint_values names the parameter itself
        raise ParameterError(str(exc)) from None


def one_of(name: str, value: Any, choices: Sequence[str], shown: str) -> str:
    """``value`` if it is one of ``choices``; the error says ``must be {shown}``."""
    if value not in choices:
        raise ParameterError(f"parameter '{name}' must be {shown}, got {value!r}")
    return value


@dataclass(frozen=True)
class Check:
    """An allowed range or check: ``text`` for the documentation, ``fn(name, value)`` returns the
    value converted (a float, an int) or raises :class:`ParameterError` naming the parameter."""

    text: str
    fn: Callable[[str, Any], Any]

    def __call__(self, name: str, value: Any) -> Any:
        return self.fn(name, value)


def choice(shown: str, *choices: str) -> Check:
    """One of ``choices``; the error says ``must be {shown}``."""
    return Check(shown, lambda name, value: one_of(name, value, choices, shown))


POSITIVE = Check("> 0", check_positive)
NON_NEGATIVE = Check(">= 0", check_non_negative)
FINITE = Check("finite", check_finite)
AT_LEAST_ONE = Check("integer >= 1", check_at_least_one)
