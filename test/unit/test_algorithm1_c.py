"""The compiled loop (constrained_smc_ros/core/_algorithm1.c) against its Python reference: the same
bits for every input (each mode, the exact law, special values), the same errors, and the build."""

from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
from array import array
from typing import List, Sequence

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from constrained_smc_ros.core import compiled
from constrained_smc_ros.core.controller import ConstrainedController
from constrained_smc_ros.core.smc import DEFAULT_EPS, SmcParams, law_step
from constrained_smc_ros.models.base import RobotModel
from constrained_smc_ros.models.two_link import TwoLinkModel
from constrained_smc_ros.models.two_link_equations import TwoLinkParams
from rosutil import REPO

C = compiled.ALGORITHM1
needs_c = pytest.mark.skipif(C is None, reason="the compiled loop is not built (see test_the_checkout_builds_it)")


def _bits(x: float) -> bytes:
    return b"nan" if math.isnan(x) else struct.pack("<d", x)  # -0.0 and 0.0 differ here


def _same(a: Sequence[float], b: Sequence[float]) -> bool:
    return len(a) == len(b) and all(_bits(float(x)) == _bits(float(y)) for x, y in zip(a, b))


class Diagonal(RobotModel):
    """tau = d nu + qd: any number of joints, so that the controller's loop is what is compared."""

    def __init__(self, n: int) -> None:
        self.joint_names = tuple(f"j{k}" for k in range(n))
        self.velocity_limits = self.effort_limits = (math.inf,) * n
        self.position_lower, self.position_upper = (-math.inf,) * n, (math.inf,) * n

    def computed_torque(self, q: Sequence[float], qd: Sequence[float], nu: Sequence[float]) -> List[float]:
        return [(k + 1.0) * u + v for k, (u, v) in enumerate(zip(nu, qd))]

    def gravity(self, q: Sequence[float]) -> List[float]:
        return [0.0] * self.nv

    def mass_matrix(self, q: Sequence[float]) -> List[List[float]]:
        return [[float(k + 1) if k == c else 0.0 for c in range(self.nv)] for k in range(self.nv)]


real = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)
special = st.sampled_from([0.0, -0.0, 1e-310, -1e-310, 1e300, -1e300, math.inf, -math.inf, math.nan])
value = st.one_of(real, real, real, special)
positive = st.floats(min_value=0.11, max_value=20.0)
eps = st.one_of(st.just(0.0), st.floats(min_value=0.0, max_value=0.5))


@st.composite
def smc_params(draw) -> SmcParams:
    g_min = draw(st.floats(min_value=0.05, max_value=3.0))
    return SmcParams(mu_r=draw(positive), mu_c=draw(positive), psi_max=draw(st.floats(0.0, 50.0)),
                     gamma_min=g_min, gamma_max=g_min * draw(st.floats(1.0, 10.0)), eta_dot_max=draw(positive),
                     eta_min=draw(st.floats(0.01, 0.3)), mu_a=draw(st.floats(0.001, 1.0)), eps_r=draw(eps),
                     eps_b=draw(eps), eps_c=draw(eps), eps_q=draw(eps))


@needs_c
@settings(max_examples=600, deadline=None)
@given(x=st.lists(value, min_size=7, max_size=7), p=smc_params())
def test_law_step_is_the_python_law_bit_for_bit(x: List[float], p: SmcParams) -> None:
    ref = law_step(*x, p)
    got = C.law_step(*x, p.law_coefficients)
    assert got[1] == ref[1] and type(got[1]) is int
    assert _same([got[0], *got[2:]], [ref[0], *ref[2:]]), (got, ref)


@needs_c
@settings(max_examples=200, deadline=None)
@given(data=st.data(), n=st.integers(1, 9), steps=st.integers(1, 3))
def test_the_controller_step_is_the_python_step_bit_for_bit(data, n: int, steps: int) -> None:
    params = [data.draw(smc_params()) for _ in range(n)]
    margin = [data.draw(st.floats(0.001, 0.5)) for _ in range(n)]
    fast = ConstrainedController(params, Diagonal(n), margin_rad_s=margin, use_compiled=True)
    ref = ConstrainedController(params, Diagonal(n), margin_rad_s=margin, use_compiled=False)
    assert fast.uses_compiled and not ref.uses_compiled
    bound = st.one_of(st.floats(0.0, 3.0), special)
    for _ in range(steps):
        args = [data.draw(st.lists(value, min_size=n, max_size=n)) for _ in range(3)]
        args += [data.draw(st.lists(bound, min_size=n, max_size=n)) for _ in range(2)]
        args += [data.draw(st.lists(value, min_size=n, max_size=n)) for _ in range(2)]
        assert _same(fast.step(*args), ref.step(*args))
        assert _same(fast.last_nu, ref.last_nu) and _same(fast.last_eta, ref.last_eta)
        assert [r.mode for r in fast.last] == [r.mode for r in ref.last]
        assert _same([v for r in fast.last for v in (r.u, r.sigma_r, r.sigma_c1, r.sigma_c2)],
                     [v for r in ref.last for v in (r.u, r.sigma_r, r.sigma_c1, r.sigma_c2)])
        assert fast.clamp_count == ref.clamp_count
        assert _same(fast.peak_torque, ref.peak_torque)


@needs_c
def test_the_paper_controller_runs_compiled_by_default_and_agrees_on_a_whole_run() -> None:
    """The two-link scenario's controller (paper gains) on a closed loop of 2,000 steps: the same
    torques from both loops (the sequence feeds back, so a single differing bit would grow)."""
    p = SmcParams(**DEFAULT_EPS)
    fast = ConstrainedController(p, TwoLinkModel(TwoLinkParams()))
    ref = ConstrainedController(p, TwoLinkModel(TwoLinkParams()), use_compiled=False)
    assert fast.uses_compiled
    q, qd = [0.0, 0.0], [0.0, 0.0]
    model = TwoLinkModel(TwoLinkParams())
    for k in range(2000):
        bound = 0.3 + 0.2 * math.cos(1e-3 * k)
        args = (q, qd, [1.0, -1.5], [bound] * 2, [bound] * 2, [-2e-4 * math.sin(1e-3 * k)] * 2, [0.0] * 2)
        tau = fast.step(*args)
        assert _same(tau, ref.step(*args)), k
        acc = model.forward_dynamics(q, qd, tau)
        qd = [v + 1e-3 * a for v, a in zip(qd, acc)]
        q = [x + 1e-3 * v for x, v in zip(q, qd)]
    assert fast.last[0].mode == ref.last[0].mode


@needs_c
@pytest.mark.parametrize("use_compiled", [True, False])
def test_both_loops_refuse_short_inputs_and_the_compiled_one_any_non_number(use_compiled: bool) -> None:
    """(The Python loop meets a non-number only where the active law reads it.)"""
    ctrl = ConstrainedController(SmcParams(), Diagonal(3), use_compiled=use_compiled)
    good = [[0.1] * 3, [0.0] * 3, [0.5] * 3, [1.0] * 3, [1.0] * 3, [0.0] * 3, [0.0] * 3]
    ctrl.step(*good)
    for k in range(7):
        short = list(good)
        short[k] = [0.1] * 2
        with pytest.raises(ValueError, match="3 values per argument"):
            ctrl.step(*short)
        if use_compiled:
            text = list(good)
            text[k] = [0.1, "fast", 0.1]
            with pytest.raises(TypeError):
                ctrl.step(*text)


@needs_c
def test_the_compiled_loop_checks_its_buffers() -> None:
    seqs = [[0.0]] * 7
    table = array("d", [0.07, 0.102, *SmcParams().law_coefficients])
    with pytest.raises(ValueError, match="11 doubles per channel"):
        C.channels_step(*seqs, array("d", [1.0] * 10), array("d", [0.0] * 5), array("d", [0.0] * 2),
                        array("d", [0.0]))
    with pytest.raises(ValueError, match="out must be"):
        C.channels_step(*seqs, table, array("d", [0.0] * 4), array("d", [0.0] * 2), array("d", [0.0]))
    with pytest.raises(ValueError, match="nu must be"):
        C.channels_step(*seqs, table, array("d", [0.0] * 5), array("d", [0.0] * 2), array("f", [0.0]))
    with pytest.raises(BufferError):  # read-only
        C.channels_step(*seqs, table, array("d", [0.0] * 5), array("d", [0.0] * 2), b"12345678")
    buf = array("d", [0.0] * 4)
    C.pack_doubles(buf, [1, 2.5], (3.0,), [4.0])
    assert list(buf) == [1.0, 2.5, 3.0, 4.0]
    with pytest.raises(ValueError, match="3 values for 4"):
        C.pack_doubles(buf, [1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="more than 4"):
        C.pack_doubles(buf, [1.0] * 5)


def test_use_compiled_true_without_the_module_is_refused(monkeypatch) -> None:
    monkeypatch.setattr(compiled, "ALGORITHM1", None)
    with pytest.raises(ValueError, match="not built"):
        ConstrainedController(SmcParams(), Diagonal(2), use_compiled=True)
    assert not ConstrainedController(SmcParams(), Diagonal(2)).uses_compiled


def test_the_checkout_builds_it_and_the_environment_can_turn_it_off() -> None:
    """tools/ensure_venv.sh (run by run_tests.sh and the launch scripts) compiles the loop in place;
    CSMC_PURE_PYTHON=1 selects the Python reference."""
    if os.environ.get("CSMC_PURE_PYTHON", "") not in ("", "0"):
        pytest.skip("this run asked for the Python reference")
    assert C is not None, "constrained_smc_ros/core/_algorithm1.c was not compiled: run tools/ensure_venv.sh"
    code = "from constrained_smc_ros.core import compiled; print(compiled.ALGORITHM1 is None)"
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "CSMC_PURE_PYTHON": "1"}, cwd=REPO,
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"
