"""The natural (log-det Bregman) law: its maps against Pinocchio's, the flow against its definition,
physical estimates at every step, the Lyapunov balance, the paper's result, bad input."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from prosthand.config import GainsConfig, SimulateConfig
from prosthand.control import Gains, natural
from prosthand.control.natural import (NaturalAdaptiveController, dual_matrices, flow_of_factors, log_cholesky,
                                       log_det_divergence, min_pseudo_inertia_eigenvalues, parameters_from_log_cholesky,
                                       parameters_from_pseudo_inertias,
                                       pseudo_inertias, _factors)
from prosthand.errors import ConfigError, InputError, SimulationError
from prosthand.experiment import build_controller
from prosthand.identification import geometry_prior
from prosthand.planning import paper_plan
from prosthand.simulation import Perturbation, SimulationOptions, perturbed_hand, simulate


@pytest.fixture(scope="module")
def plan(hand):
    return paper_plan(hand)


def _random_theta(rng, n):
    theta = rng.normal(scale=0.5, size=(n, 10))
    theta[:, 0] += np.log(0.1)
    return theta


def test_maps_agree_with_pinocchio(hand, rng):
    """Pseudo-inertia and log-Cholesky maps, batched, equal pin.PseudoInertia and pin.LogCholeskyParameters."""
    theta = _random_theta(rng, 6)
    pi = parameters_from_log_cholesky(theta.reshape(-1))
    for k in range(6):
        ref = pin.LogCholeskyParameters(theta[k]).toDynamicParameters()
        np.testing.assert_allclose(pi[10 * k:10 * k + 10], ref, rtol=1e-12, atol=1e-15)
    pis = hand.parameters()
    j = pseudo_inertias(pis)
    for k in range(hand.nv):
        np.testing.assert_allclose(j[k], pin.PseudoInertia.FromDynamicParameters(pis[10 * k:10 * k + 10]).toMatrix(),
                                   rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(parameters_from_log_cholesky(log_cholesky(pis)), pis, rtol=1e-10, atol=1e-18)


def test_dual_matrix_pairs_with_the_pseudo_inertia(rng):
    """tr(G(y) J(pi)) = y . pi for every pi (per body)."""
    y, pi = rng.normal(size=30), rng.normal(size=30)
    pairing = np.einsum("kij,kji->k", dual_matrices(y), pseudo_inertias(pi))
    np.testing.assert_allclose(pairing, (y * pi).reshape(3, 10).sum(axis=1), rtol=1e-12)


def test_flow_is_the_natural_gradient(rng):
    """The log-Cholesky rates map (by Pinocchio's Jacobian d pi / d theta) to pi' = gamma H^-1 y, H the
    Hessian of -log det J (by finite differences of its gradient), and to J' = gamma J G J."""
    theta = _random_theta(rng, 2)
    y = rng.normal(size=20)
    gamma = 3.0
    u = _factors(theta)
    theta_dot = flow_of_factors(u, gamma * (u.transpose(0, 2, 1) @ dual_matrices(y) @ u))
    pi = parameters_from_log_cholesky(theta.reshape(-1)).reshape(2, 10)
    for k in range(2):
        pi_dot = pin.LogCholeskyParameters(theta[k]).calculateJacobian() @ theta_dot[k]
        j = pseudo_inertias(pi[k])[0]
        np.testing.assert_allclose(pseudo_inertias(pi_dot)[0], gamma * j @ dual_matrices(y[10 * k:10 * k + 10])[0] @ j,
                                   rtol=1e-9, atol=1e-12 * np.abs(j).max() ** 2)

        def grad(p):  # d/dpi (-log det J(pi)) = -tr(J^-1 E_i), E_i = J(e_i)
            jinv = np.linalg.inv(pseudo_inertias(p)[0])
            return np.array([-np.trace(jinv @ pseudo_inertias(e)[0]) for e in np.eye(10)])

        eps = 1e-6 * np.abs(pi[k]).max()
        hess = np.array([(grad(pi[k] + eps * e) - grad(pi[k] - eps * e)) / (2 * eps) for e in np.eye(10)])
        np.testing.assert_allclose(hess @ pi_dot, gamma * y[10 * k:10 * k + 10], rtol=2e-5,
                                   atol=2e-5 * gamma * np.abs(y).max())


def test_prior_is_physical_and_bad_priors_are_refused(hand):
    prior = geometry_prior(hand)
    assert all(b.consistent for b in hand.check_parameters(prior))
    with pytest.raises(InputError, match=f"'{hand.body_names[0]}' is not a physical rigid body"):
        NaturalAdaptiveController(hand, Gains.create(hand.nv, 0), np.zeros(hand.n_parameters))
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ConfigError, match="prior_density_scale"):
            geometry_prior(hand, bad)
    for gamma in (0.0, -3.0, math.nan, 1e12):
        with pytest.raises(ConfigError, match="gains.gamma"):
            NaturalAdaptiveController(hand, Gains.create(hand.nv, 0), prior, gamma=gamma)
    with pytest.raises(ConfigError, match="gains.gamma"):
        SimulateConfig(controller="adaptive-natural", gains=GainsConfig(gamma=-1.0))


def test_a_law_that_leaves_the_cone_stops_naming_the_body_and_time(hand, plan):
    law = NaturalAdaptiveController(hand, Gains.create(hand.nv, 0), geometry_prior(hand))
    state = law.initial_state()
    state[10 * 3 + 1] = -800.0  # body 3's d1: e^-800 underflows, J singular
    ref = [x[0] for x in plan.sample(0.5)]
    with pytest.raises(SimulationError, match=f"body '{hand.body_names[3]}' left the physical set at t = 0.5 s"):
        law.output(0.5, np.zeros(hand.nv), np.zeros(hand.nv), *ref, state)


def _run(hand, plan, *, scale=1.0, duration=1.5, gamma=None, **options):
    plant = perturbed_hand(hand, Perturbation(mass_scale=scale))
    law = build_controller(hand, SimulateConfig(controller="adaptive-natural", gains=GainsConfig(gamma=gamma)))
    return law, plant, simulate(plant, law, plan, SimulationOptions(duration=duration, **options))


def test_lyapunov_balance_with_the_bregman_divergence(hand, plan):
    """V = 1/2 r^T M r + D(pi || pi_hat) / (gamma w): V(t) + int r^T K_D r <= V(t1) for t >= t1 (w > 0 from t1),
    up to the integrator's tolerance (equality but for the rising trust factor's -D d(1/w)/dt <= 0)."""
    law, plant, res = _run(hand, plan, duration=0.25, tolerance=3e-6, output_rate=5000.0)
    t1 = int(np.searchsorted(res.t, 0.05))
    lam, kd = law.gains.Lambda, law.gains.KD
    r = (res.q_dot_desired - res.v) + lam * (res.q_desired - res.q)
    pis = law.estimate(res.state)
    true = plant.parameters()
    w = res.state[:, -1]
    assert w[t1] > 0
    kinetic = np.array([0.5 * ri @ plant.mass_matrix(qi) @ ri for ri, qi in zip(r[t1:], res.q[t1:])])
    bregman = np.array([log_det_divergence(true, p).sum() for p in pis[t1:]])
    v = kinetic + bregman / (law.gamma * w[t1:])
    power = np.sum(kd * r[t1:] ** 2, axis=1)
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(res.t[t1:]))])
    balance = v + dissipated - v[0]
    assert dissipated[-1] > 0.01 * v[0]  # a real decrease, which the balance must bound
    assert balance.max() < 2e-3 * dissipated[-1], (balance.max(), dissipated[-1])
    assert np.all(np.diff(v) <= 1e-6 * v[0])  # V never increases beyond integration error


@pytest.mark.slow
@pytest.mark.parametrize("scale", [0.5, 1.0, 2.0])
def test_paper_result_with_physical_estimates_throughout(hand, plan, scale):
    """Every joint below 1 degree after 1 s, one set of default gains, every body physical at every step."""
    law, plant, res = _run(hand, plan, scale=scale, duration=2.0, output_rate=200.0)
    worst = max(m.max_abs_err_after_deg for m in res.metrics())
    assert worst < 1.0, worst
    eig = min_pseudo_inertia_eigenvalues(law.estimate(res.state))
    largest = np.linalg.eigvalsh(pseudo_inertias(law.estimate(res.state[-1])))[:, -1]
    assert eig.min() > 0 and np.all(eig[-1] > 1e-9 * largest)


def test_large_gamma_does_not_blow_up(hand, plan):
    """The trust factor keeps a 100x larger rate than the default stable through the initial transient."""
    law, _, res = _run(hand, plan, scale=2.0, duration=0.3, gamma=1e6)
    assert np.isfinite(res.q).all() and np.abs(res.error).max() < 2.0
    pis = law.estimate(res.state)
    assert np.abs(pis).max() < 10 * np.abs(law.pi0).max()


def _reference_step(law, t, q, v, refs, state):
    """The natural law's step composed the slow way from the module's reference functions."""
    lam = law.gains.Lambda
    e_dot = refs[1] - v
    r = e_dot + lam * (refs[0] - q)
    y = law.dynamics.tracking_regressor(q, v, r, refs[2] + lam * e_dot)
    u = _factors(state[:law._n].reshape(-1, 10))
    pi = parameters_from_pseudo_inertias(u @ u.transpose(0, 2, 1))
    rel = law.gamma * (u.transpose(0, 2, 1) @ dual_matrices(r @ y) @ u)
    w = min(max(state[-1], 0.0), 1.0)
    target = 1.0 / (1.0 + np.sqrt((rel ** 2).sum(axis=(1, 2)).max()) / law.trust_rate)
    w_dot = 0.0 if math.isinf(law.trust_rate) else 10.0 * law.gains.Lambda.max() * max(target - w, 0.0)  # w = 1 fixed
    return y @ pi + law.gains.KD * r, np.concatenate([flow_of_factors(u, w * rel).reshape(-1), [w_dot]])


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("trust_rate", [10.0, math.inf])
def test_fused_step_equals_the_reference_formulas(hand, plan, rng, monkeypatch, trust_rate, compiled):
    """output()'s step (the compiled kernel, or the numpy fused step) gives the numbers of _factors,
    parameters_from_pseudo_inertias, dual_matrices and flow_of_factors composed the slow way, on random physical
    states (w below, inside and above [0, 1], and off-diagonal parameters large enough to take the numpy step's
    exact bounds check), and returns fresh arrays."""
    monkeypatch.setattr(natural, "USE_COMPILED_STEP", compiled)
    law = NaturalAdaptiveController(hand, Gains.create(hand.nv, 0), geometry_prior(hand), trust_rate=trust_rate)
    kept, rising = None, 0
    for i, (w, error) in enumerate([(0.0, 1.0), (0.3, 1.0), (1.0, 1.0), (-0.4, 1.0), (1.7, 1.0), (0.9, 1.0),
                                    (0.6, 1e-5)]):  # the last: a small error, the trust factor rises
        t = rng.uniform(0.1, 5.0)
        refs = [x[0] for x in plan.sample(t)]
        q = refs[0] + 0.05 * error * rng.standard_normal(hand.nv)
        v = refs[1] + 0.5 * error * rng.standard_normal(hand.nv)
        theta = law.theta0.reshape(-1, 10) + rng.normal(scale=0.5, size=(hand.nv, 10))
        if i == 5:
            theta[:, 4:] *= 300.0  # sum of squares beyond the fast bound, every log inside it
        state = np.concatenate([theta.reshape(-1), [w]])
        tau, s_dot = law.output(t, q, v, *refs, state)
        tau_ref, s_dot_ref = _reference_step(law, t, q, v, refs, state)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-12 * np.abs(tau_ref).max())
        np.testing.assert_allclose(s_dot, s_dot_ref, rtol=1e-12, atol=1e-12 * np.abs(s_dot_ref).max())
        if kept is not None:  # the previous call's arrays are not overwritten by this one
            np.testing.assert_array_equal(kept[0], kept[1])
        kept = (s_dot, s_dot.copy())
        rising += bool(0 < w < 1 and s_dot_ref[-1] > 0)
    assert rising == (1 if math.isfinite(trust_rate) else 0)


def test_a_nan_log_stops_naming_the_body(hand, plan):
    law = NaturalAdaptiveController(hand, Gains.create(hand.nv, 0), geometry_prior(hand))
    state = law.initial_state()
    state[10 * 5 + 2] = math.nan  # body 5's d2
    ref = [x[0] for x in plan.sample(0.5)]
    with pytest.raises(SimulationError, match=f"body '{hand.body_names[5]}' left the physical set"):
        law.output(0.5, np.zeros(hand.nv), np.zeros(hand.nv), *ref, state)
