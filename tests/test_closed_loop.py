"""The public closed loop (ClosedLoop: right-hand side and Jacobian), the tabulated reference (plan.tabulate),
solve_ivp on them, and the scipy-radau reference integrator against the IMEX integrator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from prosthand.config import SimulateConfig, load_config
from prosthand.control import PDController
from prosthand.errors import ConfigError, InputError
from prosthand.experiment import build_controller
from prosthand.planning import paper_plan
from prosthand.simulation import (ClosedLoop, Disturbance, PlantOptions, ReferenceTable, SimulationOptions,
                                  simulate)

scipy_integrate = pytest.importorskip("scipy.integrate")


@pytest.fixture(scope="module")
def plan(hand):
    return paper_plan(hand)


def _state_near_plan(loop: ClosedLoop, plan, t: float, rng) -> np.ndarray:
    q_desired, q_dot_desired, _ = (x[0] for x in plan.sample(t))
    return np.concatenate([q_desired + rng.normal(scale=0.05, size=loop.nv),
                           q_dot_desired + rng.normal(scale=0.5, size=loop.nv), rng.normal(scale=1e-4, size=loop.ns)])


def _loops(hand, plan, rng, t: float = 0.7):
    """(law, plant options, ClosedLoop, t, x near the plan at t) for the adaptive law with a disturbance and for
    stiff PD with torque limits (several joints saturated there)."""
    cases = [(build_controller(hand, SimulateConfig()), PlantOptions(disturbance=Disturbance(bias=1e-3))),
             (PDController(hand.nv, Kp=20.0), PlantOptions(torque_limit=True))]
    for law, options in cases:
        loop = ClosedLoop(hand, law, plan, options)
        yield law, options, loop, t, _state_near_plan(loop, plan, t, rng)


def test_tabulate_reproduces_the_plan_and_is_what_the_simulator_uses(hand, plan, rng):
    """plan.tabulate() is a ReferenceTable over [t0, tf]: within 1e-9 of plan.sample (rad, rad/s, rad/s^2 scaled)
    at random times, exact at the knots; bad spans are refused by name."""
    table = plan.tabulate()
    assert isinstance(table, ReferenceTable) and (table.t0, table.tf) == (plan.t0, plan.tf)
    times = np.sort(rng.uniform(plan.t0, plan.tf, 50))
    for want, got in zip(plan.sample(times), table.sample(times)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * max(1.0, np.abs(want).max()))
    knot = plan.t0 + 10 * table.h
    for want, got in zip((x[0] for x in plan.sample(knot)), table(knot)):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError, match="spacing"):
        plan.tabulate(spacing=0.0)
    with pytest.raises(InputError, match="t_end"):
        plan.tabulate(t0=2.0, t_end=1.0)


def test_rhs_is_the_plant_under_the_law(hand, plan, rng):
    """rhs = [v, FD(q, v, sat(tau) + tau_dis), s_dot] with the law evaluated on plan.sample (not the table) and the
    plant's forward dynamics from Hand: the adaptive law with a disturbance, PD with saturated joints."""
    for law, options, loop, t, x in _loops(hand, plan, rng):
        q, v, s = x[:hand.nv], x[hand.nv:2 * hand.nv], x[2 * hand.nv:]
        tau, s_dot = law.output(t, q, v, *(r[0] for r in plan.sample(t)), s)
        applied = np.clip(tau, -hand.effort, hand.effort) if options.torque_limit else tau
        disturbance = 1e-3 if options.disturbance.bias else 0.0
        want = np.concatenate([v, hand.forward_dynamics(q, v, applied + disturbance), s_dot])
        got = loop.rhs(t, x)
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-9 * np.abs(want).max())
        np.testing.assert_allclose(loop.torque(t, x), applied, rtol=1e-9, atol=1e-15)
        if options.torque_limit:
            assert np.sum(np.abs(tau) > hand.effort) >= 3  # the saturated rows are exercised


def test_jacobian_matches_central_differences_of_rhs(hand, plan, rng):
    """d rhs/dx (Pinocchio's ABA derivatives composed with the law's Jacobian) against central differences of rhs
    (steps 1e-6 max(1, |x|)): every entry within 1e-7 of its row's largest (measured: ~1e-10), for the adaptive
    law (168 states) and for PD with saturated joints (their rows lose the law's feedback)."""
    for _, _, loop, t, x in _loops(hand, plan, rng):
        jac = loop.jacobian(t, x)
        assert jac.shape == (loop.n, loop.n)
        fd = np.zeros_like(jac)
        for k in range(x.size):
            step = 1e-6 * max(1.0, abs(x[k]))
            up, down = x.copy(), x.copy()
            up[k] += step
            down[k] -= step
            fd[:, k] = (loop.rhs(t, up) - loop.rhs(t, down)) / (2 * step)
        scale = np.maximum(np.abs(fd).max(axis=1, keepdims=True), 1e-12)
        assert (np.abs(jac - fd) / scale).max() < 1e-7


def test_solve_ivp_on_the_closed_loop_agrees_with_simulate(hand, plan):
    """A user's own integration (solve_ivp Radau with ClosedLoop's rhs and jac, the README's recipe) against the
    IMEX simulator on PD control of the paper's plan, 1 s: within 0.01 deg on the output grid."""
    law = PDController(hand.nv)
    options = SimulationOptions(duration=1.0, output_rate=100.0)
    imex = simulate(hand, law, plan, options)
    loop = ClosedLoop(hand, law, plan.tabulate(t_end=plan.t0 + 1.0))
    sol = scipy_integrate.solve_ivp(loop.rhs, (plan.t0, plan.t0 + 1.0), loop.x0(), method="Radau", jac=loop.jacobian,
                                    rtol=1e-8, atol=1e-10, t_eval=imex.t)
    assert sol.success
    assert np.degrees(np.abs(sol.y[:hand.nv].T - imex.q)).max() < 0.01


def test_method_is_a_checked_option_and_a_config_key(tmp_path):
    assert SimulationOptions().method == "imex"
    with pytest.raises(ConfigError, match="simulation.method"):
        SimulationOptions(method="rk45")
    with pytest.raises(ConfigError, match="simulation.control"):
        SimulationOptions(method="scipy-radau", control="sampled")
    with pytest.raises(ConfigError, match="simulation.fixed_step"):
        SimulationOptions(method="scipy-radau", fixed_step=1e-4)
    path = tmp_path / "c.toml"
    path.write_text('[simulation]\nmethod = "scipy-radau"\nduration = 1.0\n')
    assert load_config(path).simulation.method == "scipy-radau"


def test_scipy_radau_refuses_noise_and_fills_the_same_result(hand, plan):
    """Measurement noise is the IMEX integrator's (held on a grid): refused by name. A short run fills the same
    SimulationResult (grid, shapes, metadata) as the IMEX one, and its torque is the law's at the logged state."""
    options = SimulationOptions(duration=0.2, method="scipy-radau", output_rate=100.0)
    with pytest.raises(ConfigError, match="noise"):
        simulate(hand, PDController(hand.nv), plan, options, PlantOptions(noise_q=1e-4))
    law = PDController(hand.nv)
    radau = simulate(hand, law, plan, options)
    imex = simulate(hand, law, plan, replace(options, method="imex"))
    np.testing.assert_array_equal(radau.t, imex.t)
    assert radau.q.shape == imex.q.shape and radau.metadata["method"] == "scipy-radau"
    assert "Radau" in radau.metadata["integrator"] and radau.metadata["steps"] > 0
    k = 7
    np.testing.assert_allclose(radau.tau[k], law(radau.q[k], radau.v[k], radau.q_desired[k], radau.q_dot_desired[k],
                                                 plan.sample(radau.t[k])[2][0]), rtol=1e-6, atol=1e-12)
    assert np.degrees(np.abs(radau.q - imex.q)).max() < 0.01


@pytest.mark.slow
def test_imex_agrees_with_scipy_radau_on_the_paper_scenario(hand, plan):
    """The paper's scenario (default adaptive law, standard parameters, 20 s) by the default IMEX integrator
    against scipy's Radau at rtol 1e-9: every joint within 0.01 deg over the whole run (measured: 0.0020 deg, in
    the first second's transient; Radau about 8 s with its sparse LU, whatever OpenBLAS's threads), and the
    peak torques over the steps within 0.01 N m of each other (measured: 6e-4 of 0.65 N m)."""
    config = SimulateConfig()
    law = build_controller(hand, config)
    duration = config.simulation.duration
    radau = simulate(hand, law, plan, SimulationOptions(duration=duration, method="scipy-radau"))
    imex = simulate(hand, law, plan, SimulationOptions(duration=duration))
    assert duration == 20.0
    np.testing.assert_array_equal(radau.t, imex.t)
    assert np.degrees(np.abs(radau.q - imex.q)).max() < 0.01
    assert np.abs(radau.tau_peak - imex.tau_peak).max() < 0.01


class _Stop(Exception):
    pass


def test_scipy_radau_reports_progress_stops_and_faults_like_imex(hand, plan):
    """Progress about a hundred times, increasing to 1; an exception from progress (the CLI's Ctrl-C) ends the
    run; a law that blows the plant up ends in a SimulationError naming the joint and the time, as the IMEX
    integrator's, its partial result ending at the step that crossed max_speed."""
    from prosthand.control import Controller
    from prosthand.errors import SimulationError

    fractions = []
    options = SimulationOptions(duration=0.2, method="scipy-radau", output_rate=100.0)
    simulate(hand, PDController(hand.nv), plan, options, progress=fractions.append)
    assert 20 <= len(fractions) <= 101 and fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)

    def stop(fraction):
        if fraction > 0.3:
            raise _Stop
    with pytest.raises(_Stop):
        simulate(hand, PDController(hand.nv), plan, options, progress=stop)

    class Unstable(Controller):
        """Positive velocity feedback: the speeds grow like exp(t / tau), past max_speed within the run."""
        name, nv = "unstable", hand.nv

        def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
            return 1e-4 * (v + 1.0), state

    times = []
    for method in ("scipy-radau", "imex"):
        with pytest.raises(SimulationError, match="exceeds 1000 rad/s") as caught:
            simulate(hand, Unstable(), plan, replace(options, method=method, duration=2.0, max_speed=1e3))
        assert caught.value.joint in hand.joint_names and plan.t0 < caught.value.time < plan.t0 + 2.0
        times.append(caught.value.time)
        if method == "scipy-radau":
            partial = caught.value.partial
            assert partial.t[-1] == caught.value.time and np.abs(partial.v[-1]).max() >= 1e3
    assert times[0] == pytest.approx(times[1], rel=0.05)


def test_scipy_radau_without_scipy_is_a_config_error(hand, plan, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "scipy.integrate", None)  # import scipy.integrate now raises ImportError
    with pytest.raises(ConfigError, match="simulation.method.*needs scipy"):
        simulate(hand, PDController(hand.nv), plan, SimulationOptions(duration=0.1, method="scipy-radau"))
