"""Identification: the filtered regressor's identity, the excitation plan, the URDF round trip, the base
parameters against true, ``prosthand identify`` end to end, bad input."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import prosthand
from prosthand.cli import main
from prosthand.config import SimulateConfig
from prosthand.control import Gains
from prosthand.control.composite import CompositeGradientController, RegressorFilter
from prosthand.control.natural import parameters_from_log_cholesky
from prosthand.errors import ConfigError, InputError
from prosthand.excitation import MultiSinePlan, excitation_plan, information_condition
from prosthand.identification import (base_parameter_table, base_map, geometry_prior, identify, mean_density,
                                      urdf_with_parameters, worst_base_error, write_urdf)
from prosthand.planning import paper_plan
from prosthand.simulation import Perturbation, SimulationOptions, perturbed_hand, simulate


@pytest.fixture(scope="module")
def exciting(hand):
    return excitation_plan(hand, 10.0, candidates=2)


def test_regressor_split_matches_finite_differences_of_the_momentum(hand, rng):
    """Y(q, v, a) pi = d/dt (M(q) v) + Y_h pi along q(t) = q + v t + a t^2 / 2 (d/dt by central differences):
    the filter's momentum form needs no acceleration."""
    filt = RegressorFilter(hand)
    pi = hand.parameters()
    for _ in range(3):
        q, v, a = hand.random_configuration(rng), rng.normal(size=hand.nv), rng.normal(size=hand.nv)
        h = 1e-5
        p_plus = hand.mass_matrix(q + v * h + 0.5 * a * h * h) @ (v + a * h)
        p_minus = hand.mass_matrix(q - v * h + 0.5 * a * h * h) @ (v - a * h)
        np.testing.assert_allclose(filt.momentum(q, v) @ pi, hand.mass_matrix(q) @ v, rtol=1e-12, atol=1e-16)
        lhs = (p_plus - p_minus) / (2 * h) + filt.rest(q, v) @ pi
        np.testing.assert_allclose(lhs, hand.inverse_dynamics(q, v, a), rtol=1e-6, atol=1e-9)


def test_filtered_torque_equals_filtered_regressor_times_truth(hand, exciting):
    """Along a closed-loop run from rest, tau_f = Y_f pi for the plant's pi (integration error only)."""
    law = CompositeGradientController(hand, Gains.create(hand.nv, hand.n_parameters, Gamma_inv=1e-12),
                                      hand.parameters(), prediction_gain=0.0)
    res = simulate(hand, law, exciting, SimulationOptions(duration=1.0, q0=tuple(exciting.center), output_rate=50))
    pi = hand.parameters()
    for k in (10, 30, 50):
        y_f, tau_f, _ = law.filter.filtered(res.q[k], res.v[k], res.tau[k], res.state[k, hand.n_parameters:])
        assert np.abs(tau_f).max() > 1e-3
        np.testing.assert_allclose(y_f @ pi, tau_f, atol=2e-4 * np.abs(tau_f).max())


def test_excitation_plan_is_inside_the_limits_and_well_conditioned(hand, exciting):
    assert exciting.limit_report(hand) == []
    t = np.array([0.0, 3.3, 10.0])
    q, v, a = exciting.sample(t)
    np.testing.assert_allclose(q[[0, 2]], np.tile(exciting.center, (2, 1)), atol=1e-12)
    np.testing.assert_allclose(v[[0, 2]], 0.0, atol=1e-12)
    eps, t = 1e-6, np.array([0.7, 3.3, 9.1])  # inside: the plan holds its ends outside [t0, tf]
    v, a = exciting.sample(t)[1:]
    np.testing.assert_allclose((exciting.sample(t + eps)[0] - exciting.sample(t - eps)[0]) / (2 * eps), v,
                               atol=1e-6)
    np.testing.assert_allclose((exciting.sample(t + eps)[1] - exciting.sample(t - eps)[1]) / (2 * eps), a,
                               atol=1e-5)
    ours, paper = information_condition(hand, exciting), information_condition(hand, paper_plan(hand))
    assert all(ours[d] < 1e-3 * paper[d] for d in hand.digits), (ours, paper)


def test_bad_excitation_and_prior_are_one_clear_line(hand):
    with pytest.raises(ConfigError, match=r"excitation.margin: 1.5 would leave the joint limits"):
        excitation_plan(hand, 5.0, margin=1.5)
    wide = MultiSinePlan(hand.joint_names, 0.5 * (hand.lower + hand.upper), np.full((hand.nv, 1), 2.0),
                         np.zeros((hand.nv, 1)), [0.2], 0.0, 5.0, 1.0)
    assert wide.limit_report(hand)  # a plan beyond the limits is reported (excitation_plan refuses its own)
    with pytest.raises(ConfigError, match="gains.prior_density_scale"):
        geometry_prior(hand, -3.0)
    with pytest.raises(ConfigError, match="params"):
        identify(hand, SimulateConfig(controller="adaptive-natural", params="base"))


def test_geometry_prior_is_the_geometry_at_the_guessed_density(hand):
    """The collision geometry at 3x the mean density: 3x the URDF's total mass, and density-linear."""
    prior = geometry_prior(hand)
    assert all(b.consistent for b in hand.check_parameters(prior))
    np.testing.assert_allclose(geometry_prior(hand, density=mean_density(hand)), prior / 3, rtol=1e-12)
    total_mass = sum(prior[10 * k] for k in range(hand.nv))
    urdf_mass = sum(hand.parameters()[10 * k] for k in range(hand.nv))
    np.testing.assert_allclose(total_mass, 3 * urdf_mass, rtol=1e-12)


def test_urdf_round_trip(hand, rng, tmp_path):
    """A physical estimate written as a URDF loads back without a warning, with those parameters."""
    theta = rng.normal(scale=0.3, size=(hand.nv, 10))
    theta[:, 0] += np.log(0.1)
    pi = parameters_from_log_cholesky(theta.reshape(-1))
    path = write_urdf(hand, pi, tmp_path / "estimated.urdf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = prosthand.load_hand(path)
    np.testing.assert_allclose(back.parameters(), pi, rtol=1e-12, atol=1e-18)
    assert back.joint_names == hand.joint_names
    np.testing.assert_allclose(back.lower, hand.lower)
    bad = hand.parameters().copy()
    bad[9] = -1.0
    with pytest.raises(InputError, match=f"body '{hand.body_names[0]}' is not physically consistent"):
        urdf_with_parameters(hand, bad)


def test_base_table_true_is_the_plants_k_pi(hand):
    plant = perturbed_hand(hand, Perturbation(mass_scale=2.0))
    k, names, digits = base_map(hand)
    table = base_parameter_table(hand, plant, hand.parameters())
    np.testing.assert_allclose([p.true for p in table], k @ plant.parameters())
    np.testing.assert_allclose([p.true for p in table], [2 * p.estimate for p in table], rtol=1e-12, atol=1e-18)
    worst, _ = worst_base_error(table)
    assert worst == pytest.approx(0.5, rel=1e-9)
    assert {p.digit for p in table} == set(hand.digits)


def test_identify_cli_json_and_urdf(tmp_path, capsys):
    path = tmp_path / "hand.urdf"
    code = main(["identify", "--quiet", "--controller", "composite-natural", "--json", "--duration", "1.5",
                 "--write-urdf", str(path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    info = json.loads(out)
    for key in ("scenario", "controller", "duration_s", "wall_time_s", "physically_consistent",
                "min_pseudo_inertia_eigenvalue", "base_parameters", "joints"):
        assert key in info
    assert info["scenario"] == "excitation" and info["controller"] == "composite-natural"
    assert info["physically_consistent"] and info["min_pseudo_inertia_eigenvalue"] > 0
    assert {"name", "digit", "true", "estimate"} <= set(info["base_parameters"][0])
    back = prosthand.load_hand(path)
    assert all(b.consistent for b in back.check_parameters(back.parameters()))
    with pytest.raises(SystemExit):  # argparse's one line
        main(["identify", "--quiet", "--controller", "adaptive-natural", "--duration", "0"])
    assert "--duration" in capsys.readouterr().err
    code = main(["identify", "--quiet", "--controller", "adaptive"] + ["--config", str(_config(tmp_path, "base"))])
    assert code == 2 and "standard parameters" in capsys.readouterr().err
    # the composite gradient law leaves the physical set: no URDF of it, refused before the run
    code = main(["identify", "--quiet", "--controller", "composite-gradient", "--duration", "1.5", "--write-urdf",
                 str(tmp_path / "other.urdf")])
    err = capsys.readouterr().err
    assert code == 2 and "composite-gradient" in err and "physically consistent" in err
    assert not (tmp_path / "other.urdf").exists()


def _config(folder, params):
    path = folder / "c.toml"
    path.write_text(f'params = "{params}"\n')
    return path


def test_composite_lyapunov_balance(hand, exciting):
    """Composite gradient law with the plan's information gain: V = 1/2 r^T M r + 1/2 pi~^T Gamma pi~ (Gamma the
    pseudo-inverse: the gain's null directions never move) obeys V(t) + int (r^T K_D r + kappa |e_p|^2) = V(0)."""
    from prosthand.experiment import build_controller

    law = build_controller(hand, SimulateConfig(controller="composite-gradient"))
    plant = perturbed_hand(hand, Perturbation(mass_scale=2.0))
    res = simulate(plant, law, exciting, SimulationOptions(duration=0.6, q0=tuple(exciting.center), tolerance=1e-6,
                                                           output_rate=4000.0))
    n = hand.n_parameters
    gamma = np.linalg.pinv(law.gains.Gamma_inv, rcond=1e-12, hermitian=True)
    r = (res.q_dot_desired - res.v) + law.gains.Lambda * (res.q_desired - res.q)
    tilde = plant.parameters() - res.state[:, :n]
    v = np.array([0.5 * ri @ plant.mass_matrix(qi) @ ri + 0.5 * ti @ gamma @ ti for ri, qi, ti in zip(r, res.q, tilde)])
    e_p = np.array([law.filter.filtered(q, w, tau, s[n:])[0] @ s[:n] - law.filter.filtered(q, w, tau, s[n:])[1]
                    for q, w, tau, s in zip(res.q, res.v, res.tau, res.state)])
    power = np.sum(law.gains.KD * r**2, axis=1) + law.kappa * np.sum(e_p**2, axis=1)
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(res.t))])
    balance = v + dissipated - v[0]
    assert dissipated[-1] > 0.05 * v[0]
    assert np.abs(balance).max() < 0.02 * dissipated[-1], (np.abs(balance).max(), dissipated[-1])


@pytest.mark.slow
def test_composite_natural_stays_physical_on_the_exciting_plan(hand):
    run = identify(hand, SimulateConfig(controller="composite-natural"), duration=3.0)
    assert run.physically_consistent and run.min_eigenvalue > 0
    assert all(np.isfinite([p.estimate for p in run.table]))


def test_measurement_noise_is_smooth_and_cheap(hand, rng):
    """The noise interpolates its samples with a continuous derivative, and a noisy run takes at most twice
    the steps of a clean one (it used to be held on its 1 kHz grid: about 8 times the steps here)."""
    from prosthand.control import AdaptiveController
    from prosthand.simulation import PlantOptions
    from prosthand.simulation.simulator import _smooth_noise

    samples = rng.normal(size=(6, 4))
    noise = _smooth_noise(samples, 1.0, 0.1)
    for k in range(6):
        np.testing.assert_allclose(np.concatenate(noise(1.0 + 0.1 * k)), samples[k], atol=1e-12)
    eps = 1e-7
    for k in range(1, 5):  # the slope on either side of a knot
        t = 1.0 + 0.1 * k
        left = (np.concatenate(noise(t)) - np.concatenate(noise(t - eps))) / eps
        right = (np.concatenate(noise(t + eps)) - np.concatenate(noise(t))) / eps
        np.testing.assert_allclose(left, right, atol=1e-4 * np.abs(samples).max() / 0.1)
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    plan = paper_plan(hand)

    def steps(noise_q):
        options = SimulationOptions(duration=1.5, output_rate=20)
        return simulate(hand, law, plan, options, PlantOptions(noise_q=noise_q)).metadata["steps"]

    assert steps(1e-4) <= 2 * steps(0.0)
