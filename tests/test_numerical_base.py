"""Numerical base parameters (QR with column pivoting of the stacked regressor), against the closed form."""

from __future__ import annotations

import numpy as np
import pytest

from prosthand.config import SimulateConfig
from prosthand.control import AdaptiveController, Gains
from prosthand.dynamics import ClosedFormHand, NumericalBase
from prosthand.dynamics.numerical_base import pivoted_qr
from prosthand.errors import InputError
from prosthand.experiment import build_controller, run
from prosthand.simulation import SimulationOptions


@pytest.fixture(scope="module")
def paper_base(hand) -> NumericalBase:
    return NumericalBase(hand)


@pytest.fixture(scope="module")
def allegro_base(allegro) -> NumericalBase:
    return NumericalBase(allegro)


def _state(hand, rng):
    return hand.random_configuration(rng), rng.standard_normal(hand.nv), rng.standard_normal(hand.nv)


def _stacked_rank(hand, rng, states=40) -> int:
    """The rank of the stacked standard regressor by SVD (numpy's default tolerance), other states."""
    return int(np.linalg.matrix_rank(np.vstack([hand.regressor(*_state(hand, rng)) for _ in range(states)])))


def test_pivoted_qr_matches_scipy():
    scipy_linalg = pytest.importorskip("scipy.linalg")
    rng = np.random.default_rng(3)
    a = rng.standard_normal((30, 6)) @ rng.standard_normal((6, 12)) * rng.uniform(0.1, 10.0, 12)  # rank 6
    r, perm = pivoted_qr(a)
    r_ref, perm_ref = scipy_linalg.qr(a, mode="r", pivoting=True)
    np.testing.assert_array_equal(perm[:6], perm_ref[:6])  # past the rank, the order is round-off's
    np.testing.assert_allclose(np.abs(np.diag(r)), np.abs(np.diag(r_ref)), rtol=1e-10, atol=1e-12 * abs(r[0, 0]))
    assert abs(r[6, 6]) < 1e-12 * abs(r[0, 0]) < abs(r[5, 5])
    np.testing.assert_allclose(r.T @ r, a[:, perm].T @ a[:, perm], rtol=1e-10, atol=1e-10 * abs(r[0, 0]) ** 2)


@pytest.mark.parametrize("which", ["paper_base", "allegro_base"])
def test_base_regressors_are_exact(which, request, rng):
    """Y pi == Y_b K pi for random pi and states, plain and Slotine-Li; Y_b pi_b is the inverse dynamics."""
    base = request.getfixturevalue(which)
    hand, k = base.hand, base.base_map()
    assert k.shape == (base.rank, hand.n_parameters) == (base.n_parameters, 10 * hand.nv)
    np.testing.assert_array_equal(k[:, base.columns], np.eye(base.rank))
    for _ in range(5):
        q, v, a = _state(hand, rng)
        pi = rng.standard_normal(hand.n_parameters)
        y = hand.regressor(q, v, a)
        np.testing.assert_allclose(base.regressor(q, v, a) @ (k @ pi), y @ pi,
                                   rtol=0, atol=1e-12 * np.abs(y @ pi).max())
        y_sl = hand.slotine_li_regressor(q, v, a, v)
        np.testing.assert_allclose(base.slotine_li_regressor(q, v, a, v) @ (k @ pi), y_sl @ pi,
                                   rtol=0, atol=1e-12 * np.abs(y_sl @ pi).max())
        np.testing.assert_array_equal(base.tracking_regressor(q, v, a - v, v), base.slotine_li_unchecked(q, v, a, v))
        tau = hand.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(base.regressor(q, v, a) @ base.parameters(), tau,
                                   rtol=0, atol=1e-12 * np.abs(tau).max())


@pytest.mark.parametrize("which", ["paper_base", "allegro_base"])
def test_rank_is_the_regressors(which, request, rng):
    base = request.getfixturevalue(which)
    assert base.rank == _stacked_rank(base.hand, rng) < base.hand.n_parameters


def test_paper_hand_spans_the_closed_form_base_set(hand, paper_base):
    """The numerical base set has the closed form's 42 parameters and the same row space of K."""
    k_num, k_cf = paper_base.base_map(), ClosedFormHand(hand, lateral=True).base_map()
    assert paper_base.rank == k_cf.shape[0] == np.linalg.matrix_rank(k_cf)
    assert np.linalg.matrix_rank(np.vstack([k_num, k_cf])) == paper_base.rank
    for a, b in ((k_cf, k_num), (k_num, k_cf)):  # a's rows projected on b's row space lose nothing
        assert np.abs(a - a @ np.linalg.pinv(b) @ b).max() < 1e-10 * np.abs(a).max()


def test_names_say_what_each_base_parameter_combines(hand, paper_base):
    names, standard = paper_base.parameter_names(), hand.parameter_names()
    assert len(names) == paper_base.rank and len(set(names)) == len(names)
    k = paper_base.base_map()
    for name, row, lead in zip(names, k, paper_base.columns):
        assert name.split(" ")[0] == standard[lead]
        absorbed = [standard[j] for j in np.flatnonzero(np.abs(row) > 1e-9) if j != lead]
        assert [term.split(" ")[-1] for term in name.split(" + ")[1:]] == absorbed  # all + on this hand


def test_same_closed_loop_under_the_mapped_gain(hand, paper_base, rng):
    """pi_cf = T pi_num with T = K_cf[:, columns]: with Gamma_num^-1 = T^-1 Gamma_cf^-1 T^-T both laws give
    the same torque and d(pi_cf)/dt = T d(pi_num)/dt at any state: the same closed loop."""
    closed = ClosedFormHand(hand, lateral=True)
    t = closed.base_map()[:, paper_base.columns]
    gamma_cf = rng.uniform(1e-4, 1e-2, closed.n_parameters)
    t_inv = np.linalg.inv(t)
    law_cf = AdaptiveController(closed, Gains.create(hand.nv, closed.n_parameters, Gamma_inv=gamma_cf))
    law_num = AdaptiveController(paper_base, Gains.create(hand.nv, paper_base.n_parameters,
                                                          Gamma_inv=t_inv @ np.diag(gamma_cf) @ t_inv.T))
    for _ in range(5):
        q, v, _ = _state(hand, rng)
        qd, qd_dot, qd_ddot = _state(hand, rng)
        pi_num = rng.standard_normal(paper_base.n_parameters) * 1e-3
        tau_num, rate_num = law_num.output(0.0, q, v, qd, qd_dot, qd_ddot, pi_num)
        tau_cf, rate_cf = law_cf.output(0.0, q, v, qd, qd_dot, qd_ddot, t @ pi_num)
        np.testing.assert_allclose(tau_num, tau_cf, rtol=0, atol=1e-10 * np.abs(tau_cf).max())
        np.testing.assert_allclose(t @ rate_num, rate_cf, rtol=0, atol=1e-10 * np.abs(rate_cf).max())


def test_too_few_states_are_refused(hand):
    with pytest.raises(InputError, match="states.*at least 10 states"):
        NumericalBase(hand, states=9)
    with pytest.raises(InputError, match="seed"):
        NumericalBase(hand, seed=1.5)


def test_base_parameters_on_allegro_run(allegro, allegro_base):
    """``params = "base"`` on a hand without a planar closed form: the numerical base set is estimated."""
    config = SimulateConfig(params="base", simulation=SimulationOptions(duration=1.0))
    assert build_controller(allegro, config).dynamics.n_parameters == allegro_base.rank
    result = run(allegro, config).result
    assert result.t[-1] == 1.0 and result.state.shape == (result.t.size, allegro_base.rank)
    np.testing.assert_allclose(result.true_state, allegro_base.parameters(), rtol=1e-12)
    assert np.max(np.abs(result.q - result.q_desired)) < np.deg2rad(5.0)


def test_each_numerical_base_parameter_belongs_to_one_digit(allegro):
    """The digits are coupled only through the fixed palm, so every base combination is local to one digit
    (round-off aside); identification groups them by digit, and a plan's information is block-diagonal."""
    from prosthand.excitation import excitation_plan, information_condition
    from prosthand.identification import base_map

    k, _, digits = base_map(allegro)
    bodies = {name: np.zeros(k.shape[1], dtype=bool) for name in allegro.digits}
    for name, joints in allegro.digits.items():
        for b in joints:
            bodies[name][10 * b:10 * b + 10] = True
    for row, digit in zip(k, digits):
        assert np.abs(row[~bodies[digit]]).max() <= 1e-9 * np.abs(row).max()
    assert sorted(set(digits)) == sorted(allegro.digits)  # every digit has some
    cond = information_condition(allegro, excitation_plan(allegro, 4.0), 100)
    assert set(cond) == set(allegro.digits) | {"hand"} and all(np.isfinite(v) and v >= 1 for v in cond.values())
