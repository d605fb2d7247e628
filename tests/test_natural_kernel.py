"""The natural law's compiled step (prosthand/control/_natural_kernel.py, numba) against its numpy step."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from prosthand.control import Gains
from prosthand.control import natural
from prosthand.control.natural import NaturalAdaptiveController
from prosthand.errors import SimulationError
from prosthand.identification import geometry_prior
from prosthand.planning import paper_plan

pytest.importorskip("numba")


@pytest.fixture(scope="module")
def plan(hand):
    return paper_plan(hand)


def _both(law, monkeypatch, *args):
    """output(*args) with the compiled kernel, then with the numpy step."""
    monkeypatch.setattr(natural, "USE_COMPILED_STEP", True)
    compiled = law.output(*args)
    monkeypatch.setattr(natural, "USE_COMPILED_STEP", False)
    return compiled, law.output(*args)


@pytest.mark.parametrize("trust_rate", [10.0, math.inf])
def test_kernel_equals_the_numpy_step(hand, plan, rng, monkeypatch, trust_rate):
    """Torque and state rate to 1e-12 relative on random physical states, w below, at the ends of and above
    [0, 1], with a trust factor that rises (a small error) and one that cannot (w = 1 or trust_rate inf)."""
    law = NaturalAdaptiveController(hand, Gains.create(hand.nv, 0), geometry_prior(hand), trust_rate=trust_rate)
    rising = 0
    for w, error in [(0.0, 1.0), (1.0, 1.0), (-0.4, 1.0), (1.7, 1.0), (0.3, 1.0), (0.0, 1e-5), (0.6, 1e-5)]:
        t = rng.uniform(0.1, 5.0)
        refs = [x[0] for x in plan.sample(t)]
        q = refs[0] + 0.05 * error * rng.standard_normal(hand.nv)
        v = refs[1] + 0.5 * error * rng.standard_normal(hand.nv)
        theta = law.theta0.reshape(-1, 10) + rng.normal(scale=0.5, size=(hand.nv, 10))
        state = np.concatenate([theta.reshape(-1), [w]])
        (tau, s_dot), (tau_ref, s_dot_ref) = _both(law, monkeypatch, t, q, v, *refs, state)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-12 * np.abs(tau_ref).max())
        np.testing.assert_allclose(s_dot, s_dot_ref, rtol=1e-12, atol=1e-12 * np.abs(s_dot_ref).max())
        assert (s_dot[:-1] == 0).all() == (w <= 0)  # gamma w = 0: the estimate stands still
        rising += s_dot_ref[-1] > 0
    assert rising >= 2 if math.isfinite(trust_rate) else rising == 0  # at least the two small errors' rise


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("entry, value", [(1, -800.0), (3, 800.0), (0, math.nan), (2, math.inf)])
def test_a_log_out_of_bounds_stops_naming_the_body_on_both_paths(hand, plan, monkeypatch, compiled, entry, value):
    monkeypatch.setattr(natural, "USE_COMPILED_STEP", compiled)
    law = NaturalAdaptiveController(hand, Gains.create(hand.nv, 0), geometry_prior(hand))
    body = hand.nv - 1 if entry % 2 else 4
    state = law.initial_state()
    state[10 * body + entry] = value  # alpha or a d_i: a factor that under- or overflows
    ref = [x[0] for x in plan.sample(0.5)]
    with pytest.raises(SimulationError, match=f"body '{hand.body_names[body]}' left the physical set at t = 0.5 s"):
        law.output(0.5, np.zeros(hand.nv), np.zeros(hand.nv), *ref, state)


def test_without_numba_the_numpy_step_serves(hand, plan, monkeypatch):
    """numba not importable: the loader gives None and output() takes the numpy step (same numbers)."""
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.setitem(sys.modules, "prosthand.control._natural_kernel", None)
    assert natural._compiled_step.__wrapped__() is None
    law = NaturalAdaptiveController(hand, Gains.create(hand.nv, 0), geometry_prior(hand))
    refs = [x[0] for x in plan.sample(1.0)]
    args = (1.0, refs[0] + 0.01, refs[1], *refs, law.initial_state())
    compiled = law.output(*args)
    monkeypatch.setattr(natural, "_compiled_step", lambda: None)
    fallback = law.output(*args)
    for a, b in zip(compiled, fallback):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


def _identity(x):
    return 2.0 * x


def test_no_writable_cache_compiles_without_warning(monkeypatch):
    """Where numba finds no place for its disk cache it refuses cache=True; the kernel is then compiled in
    memory, and no numba warning reaches the caller."""
    from numba.core import caching

    from prosthand.control._natural_kernel import _compile
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # older numba: _CacheImpl
    monkeypatch.setattr(impl, "_locator_classes", [])
    with pytest.raises(RuntimeError, match="no locator"):  # what numba does on its own
        caching.FunctionCache(_identity)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _compile(_identity)(1.5) == 3.0


def test_import_does_not_load_numba():
    """numba (about a second to import) is loaded on the natural law's first step, not by importing the package
    or the law's module."""
    code = "import sys, prosthand, prosthand.control.natural, prosthand.experiment; print('numba' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"
