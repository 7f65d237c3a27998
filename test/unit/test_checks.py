"""Tests of the value checks (constrained_smc_ros.core.checks): what passes comes back as floats,
what fails raises ValueError naming the quantity."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from constrained_smc_ros.core import checks

NOT_A_NUMBER = (math.nan, math.inf, -math.inf, True, False, "1.0", None, [1.0])
finite = st.floats(allow_nan=False, allow_infinity=False)


@given(st.one_of(finite, st.integers(-10**6, 10**6)))
def test_scalar_checks_accept_exactly_their_range(v) -> None:
    assert checks.real("x", v) == float(v)
    if v > 0:
        assert checks.positive("x", v) == float(v)
    else:
        with pytest.raises(ValueError, match=r"^x must be > 0, got "):
            checks.positive("x", v)
    if v >= 0:
        assert checks.non_negative("x", v) == float(v)
    else:
        with pytest.raises(ValueError, match=r"^x must be >= 0, got "):
            checks.non_negative("x", v)


@pytest.mark.parametrize("value", NOT_A_NUMBER)
@pytest.mark.parametrize("check", [checks.real, checks.positive, checks.non_negative])
def test_scalar_checks_reject_what_is_not_a_finite_number(check, value) -> None:
    bad = math.isinf(value) if isinstance(value, float) and not math.isnan(value) else False
    what = "finite" if (isinstance(value, float) and (bad or math.isnan(value))) else "a real number"
    with pytest.raises(ValueError, match=rf"^mu_r must be {what}, got "):
        check("mu_r", value)


@given(st.integers(1, 8), st.one_of(finite, st.text(max_size=3)))
def test_per_joint_broadcasts_one_value_and_checks_the_count(n: int, v) -> None:
    assert checks.per_joint("p", v, n) == (v,) * n
    assert checks.per_joint("p", [v] * n, n) == (v,) * n
    with pytest.raises(ValueError, match=rf"^p must be one value or {n} \(one per joint\), got {n + 1}$"):
        checks.per_joint("p", (v,) * (n + 1), n)


@given(st.lists(finite, min_size=1, max_size=8))
def test_vector_and_positive_values(values) -> None:
    n = len(values)
    assert checks.vector("v", values, n) == tuple(values)
    if all(v > 0.0 for v in values):
        assert checks.vector("v", values, n, positive=True) == tuple(values)
        assert checks.positive_values("v", values) == tuple(values)
    else:
        with pytest.raises(ValueError, match=r"^v must be > 0, got "):
            checks.vector("v", values, n, positive=True)
        with pytest.raises(ValueError, match=r"^v must be > 0, got "):
            checks.positive_values("v", values)
    if any(v < 0.0 for v in values):
        with pytest.raises(ValueError, match=r"^v must be >= 0, got "):
            checks.vector("v", values, n, non_negative=True)
    with pytest.raises(ValueError, match=rf"^v must be {n + 1} finite numbers, got "):
        checks.vector("v", values, n + 1)


def test_vector_rejects_what_is_not_numbers() -> None:
    with pytest.raises(ValueError, match=r"^armature must be 2 numbers, got \['a', 1\.0\]$"):
        checks.vector("armature", ["a", 1.0], 2)
    with pytest.raises(ValueError, match=r"^armature must be 2 finite numbers, got \[nan, 1\.0\]$"):
        checks.vector("armature", [math.nan, 1.0], 2)
    with pytest.raises(ValueError, match=r"^margin must be > 0, got \[nan\]$"):
        checks.positive_values("margin", [math.nan])


@given(st.integers(1, 8), st.floats(-10.0, 10.0), st.floats(-1.0, 1.0), st.booleans())
def test_per_joint_values_of_a_parameter(n: int, v: float, minimum: float, strict: bool) -> None:
    ok = v > minimum if strict else v >= minimum
    if ok:
        assert checks.per_joint_values("max_velocity", v, n, minimum, strict) == [v] * n
        assert checks.per_joint_values("max_velocity", [v] * n, n, minimum, strict) == [v] * n
    else:
        rule = (">" if strict else ">=") + f" {minimum:g}"
        with pytest.raises(ValueError, match=rf"^parameter 'max_velocity' must be one value or {n} "
                                             rf"\(one per joint\), each {rule}, got "):
            checks.per_joint_values("max_velocity", v, n, minimum, strict)


def test_per_joint_values_rejects_counts_and_text() -> None:
    with pytest.raises(ValueError, match=r"^parameter 'armature' must be one value or 3 \(one per joint\)"):
        checks.per_joint_values("armature", [0.1, 0.2], 3, strict=False)
    with pytest.raises(ValueError, match=r"^parameter 'armature' must be numbers, got \['x'\]$"):
        checks.per_joint_values("armature", ["x"], 3)
    with pytest.raises(ValueError, match=r"^parameter 'armature' must be one value or 1"):
        checks.per_joint_values("armature", [math.inf], 1)
