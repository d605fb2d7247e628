"""The closed loop: Lyapunov balance, integrator accuracy and order, the paper's claims, faults, files."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from prosthand.config import GainsConfig, SimulateConfig
from prosthand.control import AdaptiveController, ComputedTorqueController, Controller, Gains, PDController
from prosthand.dynamics import ClosedFormHand
from prosthand.errors import ConfigError, OutputError, SimulationError
from prosthand.experiment import run
from prosthand.planning import JointCubicPlan, paper_plan
from prosthand.simulation import (Perturbation, PlantOptions, SampledControlWarning, SimulationOptions,
                                  SimulationResult, perturbed_hand, sampled_stability, simulate)
from prosthand._files import write_atomic
from prosthand.simulation.reference import ReferenceTable


@pytest.fixture(scope="module")
def plan(hand):
    return paper_plan(hand)


def _trapezoid(y, t):
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])


@pytest.mark.parametrize("backend", ["standard", "base"])
def test_lyapunov_function_decreases_by_exactly_the_dissipation(hand, plan, backend):
    """V = 1/2 r^T M r + 1/2 pi~^T Gamma pi~ obeys V_dot = -r^T K_D r: V(t) + int r^T K_D r = V(0)."""
    dyn = hand if backend == "standard" else ClosedFormHand(hand)
    gains = Gains.create(hand.nv, dyn.n_parameters)
    law = AdaptiveController(dyn, gains)
    res = simulate(hand, law, plan, SimulationOptions(duration=0.6, tolerance=1e-6, output_rate=20000.0))
    true = dyn.parameters()
    e, e_dot = res.q_desired - res.q, res.q_dot_desired - res.v
    r = e_dot + gains.Lambda * e
    kinetic = np.array([0.5 * ri @ hand.mass_matrix(qi) @ ri for ri, qi in zip(r, res.q)])
    tilde = res.state - true
    v = kinetic + 0.5 * np.sum(tilde**2 / gains.Gamma_inv, axis=1)
    dissipated = _trapezoid(np.sum(gains.KD * r**2, axis=1), res.t)
    balance = v + dissipated - v[0]
    assert dissipated[-1] > 0.03 * v[0]  # a real decrease, which the balance must account for
    assert np.abs(balance).max() < 1e-3 * dissipated[-1], (np.abs(balance).max(), dissipated[-1])
    assert np.all(np.diff(v) <= 1e-6 * v[0])  # never increases beyond integration error


def test_update_law_matches_finite_differences_of_the_estimate(hand, plan):
    """d pi_hat/dt from the simulated history equals Gamma^-1 Y^T r at the same states."""
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    res = simulate(hand, law, plan, SimulationOptions(duration=0.15, fixed_step=2e-5, output_rate=5e4))
    stride = 10
    for k in range(1000, 7000, 1500):
        dt = res.t[k + stride] - res.t[k - stride]
        fd = (res.state[k + stride] - res.state[k - stride]) / dt
        ref = [x[0] for x in plan.sample(res.t[k])]
        _, s_dot = law.output(res.t[k], res.q[k], res.v[k], *ref, res.state[k])
        np.testing.assert_allclose(fd, s_dot, rtol=2e-3, atol=2e-3 * np.abs(s_dot).max())


def test_integrator_converges_at_second_order(hand, plan):
    """Fixed steps h, h/2, h/4: successive differences shrink ~4x per halving (Richardson)."""
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))

    def q_end(h):
        return simulate(hand, law, plan, SimulationOptions(duration=0.1, fixed_step=h)).q[-1]

    q1, q2, q3 = (q_end(h) for h in (1e-4, 5e-5, 2.5e-5))
    ratio = np.abs(q1 - q2).max() / np.abs(q2 - q3).max()
    assert 3.0 < ratio < 5.5, ratio


def test_default_tolerance_meets_the_accuracy_target(hand, plan):
    """The default adaptive step stays within 0.01 deg of a run 100 times tighter (the first 1.5 s: the transient)."""
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    options = SimulateConfig().simulation
    fast = simulate(hand, law, plan, replace(options, duration=1.5))
    tight = simulate(hand, law, plan, replace(options, duration=1.5, tolerance=options.tolerance / 100))
    assert np.degrees(np.abs(fast.q - tight.q)).max() < 0.01


def test_velocity_between_steps_follows_the_slow_motion(hand, plan):
    """After the transient the steps reach 0.1 s; the resampled q_dot between them stays within 0.01 rad/s
    of a tight run. (With the reference's motion left explicit, or q_dot interpolated with the plant's
    acceleration at the steps, the stiff mode's residual put 0.06-0.07 rad/s bumps there.)"""
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    options = replace(SimulateConfig().simulation, duration=4.0)
    fast = simulate(hand, law, plan, options)
    tight = simulate(hand, law, plan, replace(options, tolerance=options.tolerance / 100))
    late = fast.t >= 2.0
    assert fast.metadata["steps"] < 600  # the steps after the transient are long
    assert np.abs(fast.v[late] - tight.v[late]).max() < 0.01


def test_reference_table_reproduces_the_plan(hand, plan):
    table = ReferenceTable(plan, 0.0, 20.0)
    t = np.random.default_rng(3).uniform(0, 20, 200)
    got = table.sample(t)
    want = plan.sample(t)
    for g, w, scale in zip(got, want, (1e-12, 1e-10, 1e-8)):
        np.testing.assert_allclose(g, w, atol=scale)
    for k, ti in enumerate(t[:20]):  # the scalar evaluation the integrator uses is the same
        for g, w in zip(table(float(ti)), got):
            np.testing.assert_allclose(g, w[k], rtol=1e-13, atol=1e-15)


@pytest.mark.slow
@pytest.mark.parametrize("params,mass_scale", [("standard", 1.0), ("base", 1.0), ("standard", 0.5),
                                               ("standard", 2.0), ("base", 0.5), ("base", 2.0)])
def test_paper_result_every_joint_below_one_degree_after_one_second(hand, params, mass_scale):
    """The paper's claim, with pi_hat(0) = 0, also with the plant's masses halved and doubled (same gains)."""
    config = SimulateConfig(params=params).with_options(mass_scale=mass_scale)
    res = run(hand, config).result
    worst = max(m.max_abs_err_after_deg for m in res.metrics())
    assert worst < 1.0, worst
    assert res.t[-1] == pytest.approx(20.0)


def test_reference_gains_reproduce_reference_settle_times(hand):
    """docs/model.md, Gains: with Gamma^-1 = 1e-3 and the base regressor, errors stay below 1 deg after 0.45 s
    (thumb), 0.56 s (index, middle, ring) and 0.68 s (little); masses doubled leave the little PIP at 1.06 deg."""
    # settle times are read on the output grid: 500 Hz, as docs/model.md measured them (the default 50 Hz reads 0.02 s steps)
    config = SimulateConfig(params="base", gains=GainsConfig(Gamma_inv=1e-3)).with_options(duration=3.0,
                                                                                            output_rate=500.0)
    settle = {}
    for m in run(hand, config).result.metrics():
        settle[m.digit] = max(settle.get(m.digit, 0.0), m.settle_time_s)
    expected = {"thumb": 0.45, "index": 0.56, "middle": 0.56, "ring": 0.56, "little": 0.68}
    for digit, value in expected.items():
        assert settle[digit] == pytest.approx(value, abs=0.01), (digit, settle[digit])
    heavy = run(hand, config.with_options(mass_scale=2.0)).result.metrics()
    little_pip = next(m for m in heavy if m.name == "little_pip")
    assert little_pip.max_abs_err_after_deg == pytest.approx(1.06, abs=0.01)


@pytest.mark.parametrize("lateral", [None, True])
def test_standard_and_base_parameterisations_give_the_same_closed_loop(hand, plan, lateral):
    """(a) standard with Gamma_s^-1 = K+ Gamma_b^-1 K+^T and (b) base: the same trajectories to 1e-8 rad."""
    closed = ClosedFormHand(hand, lateral=lateral)
    k = closed.base_map()
    k_pinv = np.linalg.pinv(k)
    gamma_b = np.random.default_rng(5).uniform(1e-3, 5e-3, closed.n_parameters)
    base = AdaptiveController(closed, Gains.create(hand.nv, closed.n_parameters, Gamma_inv=gamma_b))
    standard = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters,
                                                     Gamma_inv=k_pinv @ np.diag(gamma_b) @ k_pinv.T))
    options = SimulationOptions(duration=0.3, fixed_step=2e-4)
    ra, rb = simulate(hand, standard, plan, options), simulate(hand, base, plan, options)
    assert np.abs(ra.q - rb.q).max() < 1e-8
    np.testing.assert_allclose(ra.state @ k.T, rb.state, atol=1e-10)
    if lateral:  # with the full structural base set the map also works the other way round
        gamma_s = np.full(hand.n_parameters, 3e-3)
        standard = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters, Gamma_inv=gamma_s))
        base = AdaptiveController(closed, Gains.create(hand.nv, closed.n_parameters,
                                                       Gamma_inv=k @ np.diag(gamma_s) @ k.T))
        ra, rb = simulate(hand, standard, plan, options), simulate(hand, base, plan, options)
        assert np.abs(ra.q - rb.q).max() < 1e-8


def test_noise_is_reproducible_with_a_seed(hand, plan):
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    plant = PlantOptions(noise_q=1e-4, noise_v=1e-3)

    def q(seed):
        return simulate(hand, law, plan, SimulationOptions(duration=0.2, seed=seed), plant).q

    a, b, c = q(7), q(7), q(8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-6


def test_perturbation_scales_masses_and_inertias(hand):
    heavy = perturbed_hand(hand, Perturbation(mass_scale={"little": 2.0, "thumb_distal": 0.5}))
    for k, body in enumerate(hand.body_names):
        factor = 2.0 if body.startswith("little") else 0.5 if body == "thumb_distal" else 1.0
        a, b = hand.model.inertias[k + 1], heavy.model.inertias[k + 1]
        assert b.mass == pytest.approx(factor * a.mass)
        np.testing.assert_allclose(b.lever, a.lever)
        np.testing.assert_allclose(b.inertia, factor * np.asarray(a.inertia))
    with pytest.raises(ConfigError, match="neither a digit"):
        perturbed_hand(hand, Perturbation(mass_scale={"pinky": 2.0}))


class _Zero(Controller):
    """No torque at all: the plant moves under gravity and the disturbance only."""

    name = "zero"

    def __init__(self, nv: int) -> None:
        self.nv, self.state_names = nv, []

    def output(self, t, q, v, qd, qd_dot, qd_ddot, state):
        return np.zeros(self.nv), state

    def feedback_gains(self):
        return np.zeros((self.nv, self.nv)), np.zeros((self.nv, self.nv))


def test_a_disturbance_equal_to_gravity_holds_the_hand_still(hand, plan):
    """tau_dis = g(q0) with no control torque is a static equilibrium; without it the hand falls."""
    from prosthand.simulation import Disturbance

    q0 = np.radians(np.full(hand.nv, 20.0))
    q0[list(hand.digits["thumb"])[1]] *= -1  # inside the thumb IP's [-80, 0] deg
    options = SimulationOptions(duration=0.3, q0=tuple(q0))
    held = simulate(hand, _Zero(hand.nv), plan, options,
                    PlantOptions(disturbance=Disturbance(bias=tuple(hand.gravity(q0)))))
    assert np.abs(held.q - q0).max() < 1e-9
    fallen = simulate(hand, _Zero(hand.nv), plan, options)
    assert np.abs(fallen.q - q0).max() > 0.1


def test_torque_limit_saturates_at_the_urdf_effort(hand, plan):
    law = PDController(hand.nv, Kp=2.0, Kd=0.01)
    res = simulate(hand, law, plan, SimulationOptions(duration=0.05), PlantOptions(torque_limit=True))
    assert np.abs(res.tau).max() == pytest.approx(hand.effort.max())


class _Exploding(Controller):
    """A law that returns a non-finite torque on one joint after 0.1 s (for fault handling)."""

    name = "exploding"

    def __init__(self, nv: int, joint: int) -> None:
        self.nv, self.joint, self.state_names, self.calls = nv, joint, [], 0

    def output(self, t, q, v, qd, qd_dot, qd_ddot, state):
        self.calls += 1
        tau = 0.05 * (qd - q) + 0.01 * (qd_dot - v)
        if self.calls > 300:
            tau[self.joint] = np.inf
        return tau, state

    def feedback_gains(self):
        return np.diag(np.full(self.nv, 0.05)), np.diag(np.full(self.nv, 0.01))


def test_non_finite_state_stops_with_time_joint_and_partial_results(hand, plan):
    joint = hand.joint_names.index("ring_pip")
    with pytest.raises(SimulationError) as info:
        simulate(hand, _Exploding(hand.nv, joint), plan, SimulationOptions(duration=2.0))
    err = info.value
    assert err.joint == "ring_pip" and "ring_pip" in str(err)
    assert 0.0 < err.time < 2.0 and f"{err.time:.6g}" in str(err)
    assert isinstance(err.partial, SimulationResult) and 0 < err.partial.t[-1] <= err.time


def test_blow_up_is_reported(hand, plan):
    law = PDController(hand.nv, Kp=0.5, Kd=0.01)
    with pytest.raises(SimulationError, match="blow-up at t = .* joint '"):
        simulate(hand, law, plan, SimulationOptions(duration=1.0, max_speed=5.0))


def test_sampled_control_warns_when_the_rate_is_too_low(hand, plan):
    law = PDController(hand.nv)
    z = np.zeros(hand.nv)
    start = tuple(x[0] for x in plan.sample(0.0))
    with pytest.warns(SampledControlWarning, match="unstable sampled at 500 Hz at the start"):
        sampled_stability(hand, law, 500.0, z, z, start, np.zeros(0))
    assert sampled_stability(hand, law, 20000.0, z, z, start, np.zeros(0), warn=False) < 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = simulate(hand, law, plan, SimulationOptions(duration=0.5, control="sampled", rate=20000.0))
    cont = simulate(hand, law, plan, SimulationOptions(duration=0.5))
    # zero-order hold at 20 kHz stays close to continuous control
    assert np.degrees(np.abs(res.q[-1] - cont.q[-1])).max() < 0.05


@pytest.mark.parametrize("make", ["computed-torque", "adaptive"])
def test_sampled_stability_sees_the_laws_own_feedback(hand, plan, make):
    """Computed torque's feedback is M(q) (Kp, Kv); the adaptive law's grows with its estimate (Lambda M_hat):
    a rate that is stable for K_D alone becomes unstable once the estimate has grown, and the run warns."""
    if make == "computed-torque":
        law = ComputedTorqueController(hand)
        z = np.zeros(hand.nv)
        start = tuple(x[0] for x in plan.sample(0.0))
        with pytest.warns(SampledControlWarning, match="unstable sampled at 5 Hz"):
            sampled_stability(hand, law, 5.0, z, z, start, np.zeros(0))
        return
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    grown = simulate(hand, law, plan, SimulationOptions(duration=1.0))
    k = -1
    ref = tuple(x[0] for x in plan.sample(grown.t[k]))
    at_start = sampled_stability(hand, law, 7000.0, grown.q[0], grown.v[0], tuple(x[0] for x in plan.sample(0.0)),
                                 law.initial_state(), warn=False)
    later = sampled_stability(hand, law, 7000.0, grown.q[k], grown.v[k], ref, grown.state[k], warn=False)
    assert at_start < 1.0 <= later


def test_joint_space_plan_on_the_allegro_hand(allegro):
    plan = JointCubicPlan(allegro.joint_names, allegro.lower + 0.25 * (allegro.upper - allegro.lower),
                          allegro.lower + 0.75 * (allegro.upper - allegro.lower), 0.0, 2.0)
    law = AdaptiveController(allegro, Gains.create(allegro.nv, allegro.n_parameters))
    res = simulate(allegro, law, plan, SimulationOptions(duration=2.0, q0=tuple(plan.sample(0.0)[0][0])))
    assert np.isfinite(res.q).all() and np.degrees(np.abs(res.error)).max() < 10.0


def test_result_round_trips_through_npz_and_csv(hand, plan, tmp_path):
    law = AdaptiveController(hand, Gains.create(hand.nv, hand.n_parameters))
    res = simulate(hand, law, plan, SimulationOptions(duration=0.1), metadata={"note": "round trip"})
    back = SimulationResult.load(res.save(tmp_path / "r.npz"))
    np.testing.assert_array_equal(back.q, res.q)
    np.testing.assert_array_equal(back.state, res.state)
    assert back.joint_names == res.joint_names and back.metadata["note"] == "round trip"
    table = np.loadtxt(res.to_csv(tmp_path / "r.csv"), delimiter=",", skiprows=3)  # 2 comment lines, the column row
    np.testing.assert_allclose(table[:, 1:1 + hand.nv], res.q, rtol=1e-9, atol=1e-12)


def test_atomic_write_leaves_nothing_on_interrupt(tmp_path, monkeypatch):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")

    import builtins

    real_open = builtins.open
    monkeypatch.setattr("os.fdopen", lambda fd, mode: _Interrupting(real_open(fd, mode, closefd=True)))
    with pytest.raises(KeyboardInterrupt):
        write_atomic(target, b"new data")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]
    monkeypatch.undo()
    with pytest.raises(OutputError, match="does not exist"):
        write_atomic(tmp_path / "missing" / "x.bin", b"x")


class _Interrupting:
    def __init__(self, f) -> None:
        self.f = f

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.f.close()
        return False

    def write(self, data):
        self.f.write(data[:3])
        raise KeyboardInterrupt


def test_computed_torque_error_follows_the_analytic_solution(hand, plan):
    """With the true model, e_ddot + 2 Lambda e_dot + Lambda^2 e = 0: e(t) = (e0 + (e_dot0 + Lambda e0) t) exp(-Lambda t).
    The plan starts at rest (e_dot0 = 0) and the hand at q = 0."""
    from prosthand.control import ComputedTorqueController

    lam = 7.0
    res = simulate(hand, ComputedTorqueController(hand, Lambda=lam), plan,
                   SimulationOptions(duration=1.0, tolerance=1e-8))
    e0 = plan.sample(0.0)[0][0]
    analytic = (e0[None, :] * (1.0 + lam * res.t[:, None])) * np.exp(-lam * res.t[:, None])
    np.testing.assert_allclose(res.error, analytic, atol=2e-6 * np.abs(e0).max())
