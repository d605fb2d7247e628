"""A user's own control law through the public Controller contract: no private attributes, the default
finite-difference linearize() and jacobian(), and the time reaching output()."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from prosthand.control import Controller, PDController
from prosthand.errors import InputError
from prosthand.planning import paper_plan
from prosthand.simulation import ClosedLoop, SimulationOptions, simulate


@pytest.fixture(scope="module")
def plan(hand):
    return paper_plan(hand)


class PDGravity(Controller):
    """The README's law: PD plus gravity from the model the law was built with (public API only)."""

    name = "pd-gravity"

    def __init__(self, hand, kp=0.1, kd=0.01):
        self.hand, self.nv, self.kp, self.kd = hand, hand.nv, kp, kd

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        return self.kp * (q_desired - q) + self.kd * (q_dot_desired - v) + self.hand.gravity(q), state


class Linear(Controller):
    """tau = A q + B v + F s + c t,  s_dot = C q + D v + E s: dense, coupled gains (no digit structure)."""

    name = "linear"

    def __init__(self, nv: int, ns: int, rng) -> None:
        self.nv, self.state_names = nv, [f"s{k}" for k in range(ns)]
        self.A, self.B, self.F = (rng.normal(size=shape) for shape in ((nv, nv), (nv, nv), (nv, ns)))
        self.C, self.D, self.E = (rng.normal(size=shape) for shape in ((ns, nv), (ns, nv), (ns, ns)))
        self.c = rng.normal(size=nv)

    def initial_state(self):
        return np.zeros(len(self.state_names))

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        return (self.A @ q + self.B @ v + self.F @ state + self.c * t,
                self.C @ q + self.D @ v + self.E @ state)


class Scheduled(Controller):
    """PD whose stiffness grows with time, Kp(t) = kp (1 + t / 0.1 s): only right if t reaches output()."""

    name = "scheduled"

    def __init__(self, nv: int, kp: float = 0.1, kd: float = 0.01) -> None:
        self.nv, self.kp, self.kd = nv, kp, kd
        self.times: list[float] = []

    def gain(self, t):
        return self.kp * (1.0 + t / 0.1)

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        self.times.append(t)
        return self.gain(t) * (q_desired - q) + self.kd * (q_dot_desired - v), state


def test_a_user_law_without_private_attributes_runs_and_tracks(hand, plan):
    """PD plus gravity, written against the public contract only, through simulate (IMEX, the default FD
    linearize over every column): it agrees with scipy's Radau on the same law within 0.01 deg over 0.5 s, and
    gravity compensation beats plain PD of the same gains after 0.25 s."""
    law = PDGravity(hand)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = simulate(hand, law, plan, SimulationOptions(duration=0.5, output_rate=100.0))
    assert not hasattr(law, "_groups")
    reference = simulate(hand, law, plan, SimulationOptions(duration=0.5, output_rate=100.0, method="scipy-radau"))
    assert np.degrees(np.abs(result.q - reference.q)).max() < 0.01
    pd = simulate(hand, PDController(hand.nv, Kp=0.1, Kd=0.01), plan, SimulationOptions(duration=0.5, output_rate=100.0))
    late = [m.max_abs_err_after_deg for m in result.metrics(after=0.25)]
    late_pd = [m.max_abs_err_after_deg for m in pd.metrics(after=0.25)]
    assert max(late) < max(late_pd)


def test_default_linearize_and_jacobian_of_a_linear_law_are_its_gains(rng):
    """The defaults by finite differences on a dense linear law: linearize()'s Tq, Tv are A, B (forward
    differences, exact up to round-off for a linear law: 1e-6 relative); jacobian() gives all six blocks."""
    nv, ns = 5, 3
    law = Linear(nv, ns, rng)
    q, v, s = rng.normal(size=nv), rng.normal(size=nv), rng.normal(size=ns)
    ref = tuple(rng.normal(size=nv) for _ in range(3))
    tau, s_dot, lin = law.linearize(0.3, q, v, *ref, s)
    want_tau, want_s_dot = law.output(0.3, q, v, *ref, s)
    np.testing.assert_array_equal(tau, want_tau)
    np.testing.assert_array_equal(s_dot, want_s_dot)
    np.testing.assert_allclose(lin.Tq, law.A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(lin.Tv, law.B, rtol=1e-6, atol=1e-6)
    assert lin.Ts.shape == (nv, ns) and lin.Sq.shape == (ns, nv) and not lin.Ts.any()
    _, _, only_v = law.linearize(0.3, q, v, *ref, s, torque_jacobian="velocity")
    assert only_v.Tq is None
    np.testing.assert_allclose(only_v.Tv, law.B, rtol=1e-6, atol=1e-6)
    full = law.jacobian(0.3, q, v, *ref, s)
    for got, want in ((full.Tq, law.A), (full.Tv, law.B), (full.Ts, law.F), (full.Sq, law.C), (full.Sv, law.D),
                      (full.Ss, law.E)):
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8)


def test_the_time_reaches_output_in_continuous_and_sampled_control(hand, plan):
    """A gain schedule Kp(t): sampled control logs tau and the state at the control instants, so
    tau_k = Kp(t_k) e_k + Kd e_dot_k holds exactly; continuous control calls output() at times spanning the run,
    and the schedule changes the motion (against the same law at t frozen to 0)."""
    law = Scheduled(hand.nv)
    sampled = simulate(hand, law, plan, SimulationOptions(duration=0.05, control="sampled", rate=10000.0))
    t = sampled.t
    error, error_dot = sampled.q_desired - sampled.q, sampled.q_dot_desired - sampled.v
    want = law.gain(t)[:, None] * error + law.kd * error_dot
    np.testing.assert_allclose(sampled.tau, want, rtol=1e-9, atol=1e-14)

    law.times.clear()
    continuous = simulate(hand, law, plan, SimulationOptions(duration=0.3))
    assert min(law.times) == plan.t0 and max(law.times) == pytest.approx(plan.t0 + 0.3)
    assert all(plan.t0 <= s <= plan.t0 + 0.3 + 1e-12 for s in law.times)

    class Frozen(Scheduled):
        def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
            return super().output(0.0, q, v, q_desired, q_dot_desired, q_ddot_desired, state)

    frozen = simulate(hand, Frozen(hand.nv), plan, SimulationOptions(duration=0.3))
    assert np.degrees(np.abs(continuous.q - frozen.q)).max() > 0.01


def test_closed_loop_takes_a_user_law(hand, plan):
    """ClosedLoop's Jacobian with a user law uses the default central-difference jacobian(): its law block
    equals -Kp, -Kd minus nothing else (checked through d q_ddot / d q_dot = dFD/dv + M^-1 dtau/dv)."""
    law = PDGravity(hand)
    loop = ClosedLoop(hand, law, plan)
    x = loop.x0()
    jac = loop.jacobian(plan.t0, x)
    nv = hand.nv
    m_inv = np.linalg.inv(hand.mass_matrix(x[:nv]))
    # at v = 0 the plant's dFD/dv vanishes (C(q, v) v is quadratic in v): the block is M^-1 (-kd I)
    np.testing.assert_allclose(jac[nv:, nv:], m_inv @ (-law.kd * np.eye(nv)), rtol=1e-6,
                               atol=1e-6 * np.abs(m_inv).max() * law.kd)


class _Hold:
    """A plan holding the pose `target` (nv,) rad from t0 = 0 to tf."""

    def __init__(self, target, tf):
        self.target, self.t0, self.tf = np.asarray(target, dtype=float), 0.0, float(tf)

    def sample(self, t):
        n = np.atleast_1d(t).size
        return np.tile(self.target, (n, 1)), np.zeros((n, self.target.size)), np.zeros((n, self.target.size))


class PIDIntegral(Controller):
    """PD plus integral action on the error, tau = kp e + kd e_dot + ki s, s_dot = e: a law with internal state."""

    name = "pid"

    def __init__(self, nv, kp=1.0, kd=0.01, ki=5.0):
        self.nv, self.kp, self.kd, self.ki = nv, kp, kd, ki
        self.state_names = [f"integral_{k}" for k in range(nv)]

    def initial_state(self):
        return np.zeros(self.nv)

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        e = q_desired - q
        return self.kp * e + self.kd * (q_dot_desired - v) + self.ki * state, e


def test_holding_a_pose_pd_settles_where_its_spring_carries_gravity_and_gravity_compensation_removes_it(hand):
    """A held pose q*: PD alone comes to rest where Kp (q* - q) = g(q) (the static equilibrium, checked with
    Pinocchio's generalised gravity at the final pose: the sign of the gravity term and of the law); PD plus
    gravity (the README's law) and PD plus integral action (internal state, the default linearize() and
    jacobian()) come to rest at q* itself, by IMEX and by Radau alike."""
    target = 0.5 * (hand.lower + hand.upper)
    plan = _Hold(target, 3.0)
    options = SimulationOptions(duration=3.0, q0=target + 0.1, output_rate=20.0)
    pd = simulate(hand, PDController(hand.nv, Kp=1.0, Kd=0.01), plan, options)
    q_end = pd.q[-1]
    gravity = hand.gravity(q_end)
    assert np.abs(gravity).max() > 1e-3  # gravity loads the pose: the offset is measurable
    np.testing.assert_allclose(1.0 * (target - q_end), gravity, rtol=1e-4, atol=1e-7)
    assert np.abs(pd.v[-1]).max() < 1e-5
    compensated = simulate(hand, PDGravity(hand, kp=1.0, kd=0.01), plan, options)
    assert np.abs(compensated.q[-1] - target).max() < 1e-6
    integral = simulate(hand, PIDIntegral(hand.nv), plan, options)
    radau = simulate(hand, PIDIntegral(hand.nv), plan, replace(options, method="scipy-radau"))
    assert np.abs(integral.q[-1] - target).max() < 2e-3 * np.abs(target - q_end).max()
    assert np.degrees(np.abs(integral.q - radau.q)).max() < 0.01
    np.testing.assert_allclose(integral.state[-1], radau.state[-1], rtol=1e-3)


def test_a_law_with_state_but_no_state_names_is_refused_by_name(hand, plan):
    class Unnamed(PIDIntegral):
        def __init__(self, nv):
            super().__init__(nv)
            self.state_names = []

    for run in (lambda law: simulate(hand, law, plan, SimulationOptions(duration=0.1)),
                lambda law: ClosedLoop(hand, law, plan)):
        with pytest.raises(InputError, match=r"Unnamed.initial_state\(\) gives shape \(14,\) for 0 state_names"):
            run(Unnamed(hand.nv))
