"""The control laws against independent references: the dynamics they stand for, finite differences."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from prosthand.config import SimulateConfig
from prosthand.control import (AdaptiveController, ComputedTorqueController, Gains, PDController, digit_groups,
                               torque_jacobians, tracking_errors)
from prosthand.dynamics import ClosedFormHand
from prosthand.errors import ConfigError, InputError
from prosthand.planning import paper_plan
from prosthand.simulation import simulate


def _state(hand, rng):
    q = hand.random_configuration(rng)
    v, qd_dot, qd_ddot = (rng.normal(scale=2.0, size=hand.nv) for _ in range(3))
    qd = q + rng.normal(scale=0.2, size=hand.nv)
    return q, v, qd, qd_dot, qd_ddot


@pytest.mark.parametrize("backend", ["standard", "base"])
def test_adaptive_law_with_true_parameters_is_slotine_li(hand, rng, backend):
    """With pi_hat = pi the law is tau = M qr_ddot + C qr_dot + g + K_D r (Hand's M, C, g)."""
    dyn = hand if backend == "standard" else ClosedFormHand(hand)
    gains = Gains.create(hand.nv, dyn.n_parameters, Lambda=rng.uniform(5, 15, hand.nv), KD=0.02)
    law = AdaptiveController(dyn, gains, pi0=dyn.parameters())
    for _ in range(20):
        q, v, qd, qd_dot, qd_ddot = _state(hand, rng)
        e, e_dot, r, qr_dot, qr_ddot = tracking_errors(q, v, qd, qd_dot, qd_ddot, gains.Lambda)
        expected = (hand.mass_matrix(q) @ qr_ddot + hand.coriolis_matrix(q, v) @ qr_dot + hand.gravity(q)
                    + gains.KD * r)
        tau = law(q, v, qd, qd_dot, qd_ddot, dyn.parameters())
        np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())


def test_update_law_is_gamma_regressor_r(hand, rng):
    """pi_hat' = Gamma^-1 Y^T r, with Y the Slotine-Li regressor and r = e_dot + Lambda e."""
    gamma = rng.uniform(1e-3, 5e-3, hand.n_parameters)
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters, Gamma_inv=gamma))
    q, v, qd, qd_dot, qd_ddot = _state(hand, rng)
    pi_hat = rng.normal(scale=1e-3, size=hand.n_parameters)
    _, s_dot = law.output(0.0, q, v, qd, qd_dot, qd_ddot, pi_hat)
    _, _, r, qr_dot, qr_ddot = tracking_errors(q, v, qd, qd_dot, qd_ddot, law.gains.Lambda)
    y = hand.slotine_li_regressor(q, v, qr_dot, qr_ddot)
    np.testing.assert_allclose(s_dot, gamma * (y.T @ r), rtol=1e-12, atol=1e-18)


def test_torque_jacobian_matches_central_differences(hand, rng):
    """The digit-parallel forward differences the integrator uses equal full central differences."""
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    q, v, qd, qd_dot, qd_ddot = _state(hand, rng)
    pi_hat = rng.normal(scale=1e-3, size=hand.n_parameters)
    tau, _, lin = law.linearize(0.0, q, v, qd, qd_dot, qd_ddot, pi_hat)
    jq, jv = np.zeros((hand.nv, hand.nv)), np.zeros((hand.nv, hand.nv))
    for k in range(hand.nv):
        d = np.zeros(hand.nv)
        d[k] = 1e-6
        jq[:, k] = (law(q + d, v, qd, qd_dot, qd_ddot, pi_hat) - law(q - d, v, qd, qd_dot, qd_ddot, pi_hat)) / 2e-6
        jv[:, k] = (law(q, v + d, qd, qd_dot, qd_ddot, pi_hat) - law(q, v - d, qd, qd_dot, qd_ddot, pi_hat)) / 2e-6
    for got, want in ((lin.Tq, jq), (lin.Tv, jv)):
        np.testing.assert_allclose(got, want, atol=1e-5 * np.abs(want).max())
    # the velocity-only refresh the integrator does most steps: the same Tv, no Tq
    tau_v, _, only_v = law.linearize(0.0, q, v, qd, qd_dot, qd_ddot, pi_hat, torque_jacobian="velocity")
    assert only_v.Tq is None
    np.testing.assert_array_equal(only_v.Tv, lin.Tv)
    np.testing.assert_array_equal(tau_v, tau)
    # Jacobians are block-diagonal by digit: the laws are decoupled
    for d, idx in hand.digits.items():
        others = [i for i in range(hand.nv) if i not in idx]
        assert np.abs(jq[np.ix_(idx, others)]).max() < 1e-9


def test_digit_groups_cover_each_column_once(hand):
    groups = digit_groups(hand.digits, hand.nv)
    cols = np.concatenate([c for c, _ in groups])
    assert sorted(cols.tolist()) == list(range(hand.nv))
    total = sum(m for _, m in groups)
    block = np.zeros((hand.nv, hand.nv))
    for idx in hand.digits.values():
        block[np.ix_(idx, idx)] = 1.0
    np.testing.assert_array_equal(total, block)


def test_torque_jacobians_of_a_linear_law_are_exact(hand, rng):
    a, b = np.diag(rng.normal(size=hand.nv)), np.diag(rng.normal(size=hand.nv))
    law = lambda q, v: a @ q + b @ v  # noqa: E731
    q, v = rng.normal(size=hand.nv), rng.normal(size=hand.nv)
    jq, jv = torque_jacobians(law, q, v, law(q, v), digit_groups(hand.digits, hand.nv))
    np.testing.assert_allclose(jq, a, atol=1e-7)
    np.testing.assert_allclose(jv, b, atol=1e-7)
    calls = []
    none, jv_only = torque_jacobians(lambda q_, v_: calls.append(1) or law(q_, v_), q, v, law(q, v),
                                     digit_groups(hand.digits, hand.nv), positions=False)
    assert none is None and len(calls) == len(digit_groups(hand.digits, hand.nv))  # half the evaluations
    np.testing.assert_array_equal(jv_only, jv)


def test_computed_torque_linearises_the_error_dynamics(hand, rng):
    """With the true model, q_ddot = qd_ddot + Kv e_dot + Kp e (forward dynamics of the commanded torque)."""
    law = ComputedTorqueController(hand, Lambda=7.0)
    q, v, qd, qd_dot, qd_ddot = _state(hand, rng)
    a = hand.forward_dynamics(q, v, law(q, v, qd, qd_dot, qd_ddot))
    np.testing.assert_allclose(a, qd_ddot + 14.0 * (qd_dot - v) + 49.0 * (qd - q), rtol=1e-9, atol=1e-9)


def test_pd_is_the_adaptive_feedback_without_the_model(hand, rng):
    pd = PDController(hand.nv)
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    q, v, qd, qd_dot, qd_ddot = _state(hand, rng)
    zero = np.zeros(hand.n_parameters)
    np.testing.assert_allclose(pd(q, v, qd, qd_dot, qd_ddot), law(q, v, qd, qd_dot, qd_ddot, zero), rtol=1e-12)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, [1.0, 2.0]])
def test_gains_refuse_non_positive_or_misshaped_values(hand, bad):
    with pytest.raises(ConfigError, match="gains.KD"):
        Gains.create(hand.nv, hand.n_parameters, KD=bad)


def test_matrix_gain_must_be_symmetric_psd(hand):
    n = hand.n_parameters
    with pytest.raises(ConfigError, match="positive semi-definite"):
        Gains.create(hand.nv, n, Gamma_inv=-np.eye(n))
    Gains.create(hand.nv, n, Gamma_inv=np.eye(n))  # accepted


def test_checked_call_names_the_argument(hand):
    law = PDController(hand.nv)
    z = np.zeros(hand.nv)
    with pytest.raises(InputError, match="q_dot_desired"):
        law(z, z, z, np.zeros(3), z)


def test_a_law_written_for_a_boolean_jacobian_flag_still_runs(hand):
    """A subclass that only computes Jacobians for torque_jacobian is True gets asked for both; one that never
    gives Tv is refused with a ConfigError naming it (not a numpy error mid-run)."""
    class Strict(AdaptiveController):
        def linearize(self, *args, torque_jacobian=True):
            return super().linearize(*args, torque_jacobian=torque_jacobian is True)

    class NoJacobian(AdaptiveController):
        def linearize(self, *args, torque_jacobian=True):
            return super().linearize(*args, torque_jacobian=False)

    gains = Gains.create(hand.nv, hand.n_parameters)
    plan, options = paper_plan(hand), replace(SimulateConfig().simulation, duration=0.3)
    want = simulate(hand, AdaptiveController(hand, gains), plan, options)
    got = simulate(hand, Strict(hand, gains), plan, options)
    assert np.degrees(np.abs(got.q - want.q)).max() < 1e-3
    with pytest.raises(ConfigError, match="NoJacobian.linearize"):
        simulate(hand, NoJacobian(hand, gains), plan, options)
