"""Checks of the values a user or a caller gives: one family for the core, the models and the
parameters.

Each check returns the value as float(s) or raises ``ValueError`` naming the quantity (a
parameter as ``parameter '<name>'``).  No ROS and no I/O in this module; it imports nothing of
the package, so every layer may use it.
"""

from __future__ import annotations

import math
from typing import Any, List, Sequence, Tuple


def real(name: str, value: Any) -> float:
    """``value`` as a float: a finite int or float (not a bool)."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(value)


def positive(name: str, value: Any) -> float:
    """``value`` as a float: finite and > 0."""
    v = real(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def non_negative(name: str, value: Any) -> float:
    """``value`` as a float: finite and >= 0."""
    v = real(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def per_joint(name: str, value: "object | Sequence[object]", n: int) -> tuple:
    """One value for every joint, or exactly ``n`` values (a list or tuple), as a tuple of ``n``."""
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ValueError(f"{name} must be one value or {n} (one per joint), got {len(value)}")
        return tuple(value)
    return (value,) * n


def vector(name: str, values: Sequence[float], n: int, positive: bool = False,
           non_negative: bool = False) -> Tuple[float, ...]:
    """``values`` as a tuple of ``n`` finite floats (all > 0 if ``positive``, >= 0 if ``non_negative``)."""
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {values!r}") from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be {n} finite numbers, got {list(values)!r}")
    if positive and not all(v > 0.0 for v in out):
        raise ValueError(f"{name} must be > 0, got {list(out)}")
    if non_negative and not all(v >= 0.0 for v in out):
        raise ValueError(f"{name} must be >= 0, got {list(out)}")
    return out


def positive_values(name: str, values: Sequence[float]) -> Tuple[float, ...]:
    """``values`` as a tuple of floats, each finite and > 0."""
    out = tuple(float(v) for v in values)
    if not all(math.isfinite(v) and v > 0.0 for v in out):
        raise ValueError(f"{name} must be > 0, got {list(values)!r}")
    return out


def per_joint_values(name: str, value: Any, n: int, minimum: float = 0.0, strict: bool = True) -> List[float]:
    """Parameter ``name``: one number for every joint, or ``n`` numbers (one per joint), each
    finite and ``> minimum`` (``>= minimum`` unless ``strict``)."""
    try:
        values = [float(v) for v in (value if isinstance(value, (list, tuple)) else [value])]
    except (TypeError, ValueError):
        raise ValueError(f"parameter '{name}' must be numbers, got {value!r}") from None
    if len(values) == 1:
        values = values * n
    ok = all(math.isfinite(v) and (v > minimum if strict else v >= minimum) for v in values)
    if len(values) != n or not ok:
        rule = (">" if strict else ">=") + f" {minimum:g}"
        raise ValueError(f"parameter '{name}' must be one value or {n} (one per joint), each {rule}, "
                         f"got {value!r}")
    return values
