"""The composite natural law: its update solves the mixed Bregman metric, every step is a physical body, the
Lyapunov balance holds, and the base parameters converge on a well-excited run."""

from __future__ import annotations

import numpy as np
import pytest

from prosthand.config import SimulateConfig
from prosthand.control.natural import (log_det_divergence, min_pseudo_inertia_eigenvalues,
                                       parameters_from_log_cholesky, pseudo_inertias)
from prosthand.excitation import excitation_plan
from prosthand.experiment import build_controller
from prosthand.identification import excitation_information, information_metric
from prosthand.simulation import Perturbation, SimulationOptions, perturbed_hand, simulate


@pytest.fixture(scope="module")
def law(hand):
    return build_controller(hand, SimulateConfig(controller="composite-natural"))


def _barrier_weights(law, n):
    c = np.zeros(n)
    for bodies, idx, *_, weight in law._blocks:
        c[idx] = weight
    return c


def _log_det_hessian_times(pi_hat, x):
    """H x for H the Hessian of -sum log det J_k at pi_hat: (H x)_i = tr(J^-1 E_i J^-1 J(x)), body by body
    (computed forward from the 4x4 inverses, independently of the law's inverse-Hessian form)."""
    j_inv = np.linalg.inv(pseudo_inertias(pi_hat))
    m = j_inv @ pseudo_inertias(x) @ j_inv  # the covector of H x is the pairing of E_i with m
    basis = pseudo_inertias(np.eye(10).reshape(-1))  # E_i, (10, 4, 4)
    return np.einsum("iab,kba->ki", basis, m).reshape(-1)


def test_update_solves_the_mixed_metric(hand, law, rng):
    """(Q + c H(pi_hat)) pi_hat' = y for the law's rates (pi_hat' by central differences of the log-Cholesky
    map along theta'), Q the excitation plan's metric and H the log-det Hessian, at perturbed physical states."""
    k, info = excitation_information(hand)
    q_metric = information_metric(k, info)
    n = hand.n_parameters
    c = _barrier_weights(law, n)
    for _ in range(3):
        theta = law.theta0 + 0.005 * rng.standard_normal(n)  # near the prior (J well conditioned)
        state = np.concatenate([theta, [1.0]])
        u = law._pseudo_factors(0.0, state)
        y = k.T @ rng.standard_normal(k.shape[0])  # a covector of the torques' range (every Y^T r is one)
        rates = law._theta_rates(u, y[None])[0]
        eps = 1e-5 / np.abs(rates).max()
        pi_dot = (parameters_from_log_cholesky(theta + eps * rates)
                  - parameters_from_log_cholesky(theta - eps * rates)) / (2 * eps)
        pi_hat = parameters_from_log_cholesky(theta)
        lhs = q_metric @ pi_dot + c * _log_det_hessian_times(pi_hat, pi_dot)
        np.testing.assert_allclose(lhs, y, atol=1e-6 * np.abs(y).max())


def _bregman_parts(law, hand, true, pi_hat, q_metric):
    """(1/2 pi~^T Q pi~, sum_k c_k D_logdet,k at the final weights c_k): the parts of D_psi(pi || pi_hat)."""
    tilde = true - pi_hat
    c = _barrier_weights(law, hand.n_parameters)[::10]
    return 0.5 * tilde @ q_metric @ tilde, c @ log_det_divergence(true, pi_hat)


@pytest.mark.slow
def test_lyapunov_balance_and_physical_steps(hand, law):
    """V = 1/2 r^T M r + D_psi_t(pi || pi_hat), psi_t = 1/2 pi^T Q pi + c(t) sum_k (-log det J_k): V(t) +
    int (r^T K_D r + kappa |e_p|^2 - c'(t) D_logdet) = V(0) up to the integrator's error (c' <= 0: the decaying
    barrier only adds dissipation), along a run from the x3 prior on a plant twice as heavy, every logged
    body physical."""
    plan = excitation_plan(hand, 10.0, candidates=2)
    plant = perturbed_hand(hand, Perturbation(mass_scale=2.0))
    res = simulate(plant, law, plan, SimulationOptions(duration=0.3, q0=tuple(plan.center), tolerance=1e-6,
                                                        output_rate=4000.0))
    k, info = excitation_information(hand)
    q_metric = information_metric(k, info)
    pis = law.estimate(res.state)
    assert min_pseudo_inertia_eigenvalues(pis).min() > 0
    true = plant.parameters()
    lam, kd, own = law.gains.Lambda, law.gains.KD, law._own
    clock = res.state[:, own - 1]
    np.testing.assert_allclose(clock, res.t - res.t[0], atol=1e-9)  # the barrier's clock is the elapsed time
    boost = 1.0 + law.barrier_boost * np.exp(-clock / law.barrier_time)  # c(t) / c_final
    boost_rate = -(boost - 1.0) / law.barrier_time
    r = (res.q_dot_desired - res.v) + lam * (res.q_desired - res.q)
    parts = np.array([_bregman_parts(law, hand, true, p, q_metric) for p in pis])
    v = np.array([0.5 * ri @ plant.mass_matrix(qi) @ ri for ri, qi in zip(r, res.q)]) + parts[:, 0] + boost * parts[:, 1]
    e_p = []
    for q, w, tau, s, p in zip(res.q, res.v, res.tau, res.state, pis):
        y_f, tau_f, _ = law.filter.filtered(q, w, tau, s[own:])
        e_p.append(y_f @ p - tau_f)
    power = np.sum(kd * r**2, axis=1) + law.kappa * np.sum(np.square(e_p), axis=1) - boost_rate * parts[:, 1]
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(res.t))])
    balance = v + dissipated - v[0]
    assert dissipated[-1] > 0.05 * v[0]
    assert np.abs(balance).max() < 2e-4 * dissipated[-1], (np.abs(balance).max(), dissipated[-1])
    # the barrier's part of V changes by more than the balance's error: the test sees it
    assert np.ptp(boost * parts[:, 1]) > 10 * np.abs(balance).max()


@pytest.mark.slow
def test_base_parameters_converge_in_the_plans_information_metric(hand, law):
    """From the x3 prior, on a plant twice as heavy: the base-parameter error K (pi_hat - pi) measured in the
    excitation plan's information metric I_b falls at about kappa rho = 0.5/s (below a fifth of its start
    after 5 s), every logged body physical; the true base parameters are K pi of the plant."""
    from prosthand.identification import base_map

    plan = excitation_plan(hand)  # the plan whose information the law's metric is
    plant = perturbed_hand(hand, Perturbation(mass_scale=2.0))
    res = simulate(plant, law, plan, SimulationOptions(duration=5.0, q0=tuple(plan.center), output_rate=10.0))
    pis = law.estimate(res.state)
    assert min_pseudo_inertia_eigenvalues(pis).min() > 0
    k_map, _, _ = base_map(hand)
    k, info = excitation_information(hand)
    np.testing.assert_allclose(k, k_map)
    error = pis @ k.T - k @ plant.parameters()
    norm = np.sqrt(np.einsum("ti,ij,tj->t", error, info, error))
    assert norm[-1] < 0.2 * norm[0], norm[[0, -1]]


def test_linear_part_is_the_adaptation_loop(hand, law, rng):
    """linearize's d tau / d theta against central differences of output() in the log-Cholesky state."""
    n = hand.n_parameters
    state = law.initial_state()
    state[:n] += 0.005 * rng.standard_normal(n)
    state[law._own:] = 0.01 * rng.standard_normal(state.size - law._own)
    q = hand.random_configuration(rng)
    v, ref = rng.standard_normal(hand.nv), (q + 0.1, rng.standard_normal(hand.nv), rng.standard_normal(hand.nv))
    _, _, lin = law.linearize(0.0, q, v, *ref, state, torque_jacobian=False)
    eps = 1e-7
    columns = []
    for i in range(n):
        plus, minus = state.copy(), state.copy()
        plus[i] += eps
        minus[i] -= eps
        columns.append((law.output(0.0, q, v, *ref, plus)[0] - law.output(0.0, q, v, *ref, minus)[0]) / (2 * eps))
    expected = np.array(columns).T
    np.testing.assert_allclose(lin.Ts[:, :n], expected, atol=1e-7 * np.abs(expected).max())
    assert np.all(lin.Ts[:, n:] == 0)


def test_a_state_that_leaves_the_cone_stops_naming_the_body_and_time(hand, law):
    from prosthand.errors import SimulationError

    state = law.initial_state()
    state[10 * 5 + 2] = 900.0  # body 5's d2: e^900 overflows, J infinite
    plan = excitation_plan(hand, 10.0, candidates=2)
    ref = [x[0] for x in plan.sample(0.25)]
    where = f"body '{hand.body_names[5]}' left the physical set at t = 0.25 s"
    with pytest.raises(SimulationError, match=where) as err:
        law.output(0.25, np.array(plan.center), np.zeros(hand.nv), *ref, state)
    # the law's own knobs: with the information metric it has no gamma
    assert "gains.information_rate" in str(err.value) and "gamma" not in str(err.value)
    assert err.value.time == 0.25


def test_a_degenerate_estimate_inside_the_bounds_stops_naming_the_body_and_time(hand, law):
    """A body whose factor spans tens of decades (scale and one axis huge, within the log bound): the metric's
    solve breaks down before the bound is reached; a named SimulationError, not a numpy error."""
    from prosthand.errors import SimulationError

    q = np.zeros(hand.nv)
    for alpha, d1 in ((60.0, 60.0), (90.0, 90.0)):
        state = law.initial_state()
        state[10 * 3] = alpha
        state[10 * 3 + 1] = d1
        with pytest.raises(SimulationError, match=f"body '{hand.body_names[3]}' degenerated at t = 0.1 s") as err:
            law.output(0.1, q, q, q + 0.1, q, q, state)
        assert err.value.time == 0.1 and "gains.information_rate" in str(err.value)


def test_an_information_metric_without_a_digit_is_refused(hand, law):
    from prosthand.control.composite import CompositeNaturalController
    from prosthand.errors import ConfigError

    metric = np.eye(hand.n_parameters)
    thumb = np.array(hand.digits["thumb"])
    idx = (10 * thumb[:, None] + np.arange(10)).reshape(-1)
    metric[np.ix_(idx, idx)] = 0.0
    with pytest.raises(ConfigError, match="zero on digit 'thumb'"):
        CompositeNaturalController(hand, law.gains, law.pi0, information=metric)


def test_barrier_weight_follows_the_slowest_rate_within_its_spread(hand, allegro):
    """Per digit, c_d = barrier * max(lambda_min, lambda_max / barrier_spread) over the base rates at the prior:
    the non-zero generalized eigenvalues of (Q_d, H_d) (H_d the log-det Hessian, built forward column by column,
    independently of the law's inverse-Hessian form). The paper's hand spreads its rates over 1e6 at most (its
    weights are about the slowest rates'); the Allegro hand's over 1e9 and more, where the floor holds."""
    from scipy.linalg import eigh

    for model, on_allegro in ((hand, False), (allegro, True)):
        law = build_controller(model, SimulateConfig(controller="composite-natural"))
        k, info = excitation_information(model)
        q_metric = information_metric(k, info)
        prior = parameters_from_log_cholesky(law.theta0)
        n = model.n_parameters
        h = np.array([_log_det_hessian_times(prior, e) for e in np.eye(n)])
        for bodies, idx, *_, weight in law._blocks:
            q_d, h_d = q_metric[np.ix_(idx, idx)], h[np.ix_(idx, idx)]
            rank = int(np.sum(np.linalg.eigvalsh(q_d) > 1e-9 * np.abs(q_d).max()))
            rates = eigh(q_d, 0.5 * (h_d + h_d.T), eigvals_only=True)[-rank:]
            spread = rates[-1] / rates[0]
            expected = law.barrier * max(rates[0], rates[-1] / law.barrier_spread)
            np.testing.assert_allclose(weight, expected, rtol=1e-6)
            if on_allegro:  # the floor: far above the slowest rate's weight
                assert spread > 1e9 and weight > 100 * law.barrier * rates[0], (spread, weight)
            else:  # within 5 % of the slowest rate's weight
                assert spread < 1.05 * law.barrier_spread and weight < 1.05 * law.barrier * rates[0], (spread, weight)


def test_stays_physical_on_the_allegro_hand(allegro):
    """The Allegro hand (nine of its sixteen bodies on the boundary of the physical set, its base rates spread
    over 1e9 to 1e11): 0.6 s of a 3 s excitation plan from the geometry prior, every logged body's smallest
    pseudo-inertia eigenvalue above 1e-6 of its prior's (a barrier weighted by the slowest rate alone let the
    thumb's bodies fall to 1e-11 of it within 11 ms, and the run overflowed at 0.5 s)."""
    law = build_controller(allegro, SimulateConfig(controller="composite-natural"))
    plan = excitation_plan(allegro, 3.0)
    res = simulate(allegro, law, plan, SimulationOptions(duration=0.6, q0=tuple(plan.center), output_rate=500.0))
    assert res.t[-1] == pytest.approx(0.6)
    pis = law.estimate(res.state)
    smallest = np.linalg.eigvalsh(pseudo_inertias(pis.reshape(-1)).reshape(len(pis), -1, 4, 4))[..., 0]
    assert np.all(smallest > 1e-6 * smallest[0]), (smallest / smallest[0]).min()
