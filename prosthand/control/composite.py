"""Composite adaptation: the tracking error and a torque prediction error drive the estimate.

The tracking laws (:mod:`.adaptive`, :mod:`.natural`) learn only what the tracking error r
needs: once r is small the estimate stops, wherever it is. A composite law adds the error of
predicting the torque it applies, e_p = Y_f pi_hat - tau_f, where tau_f and Y_f are the torque
and the regressor seen through one first-order filter W = lambda_f / (s + lambda_f). The plant
obeys tau = Y(q, q_dot, q_ddot) pi, so tau_f = Y_f pi exactly, and e_p = -Y_f pi_tilde is an
error in the parameters themselves. No acceleration is measured: with the momentum p = M(q) q_dot,

    M q_ddot + C q_dot + g = d/dt p - M_dot q_dot + C q_dot + g = d/dt p - C^T q_dot + g,

and W[d/dt p] = lambda_f (p - W[p]) (p(0) = 0: the plant starts at rest), so with Y_p the
regressor of M(q) q_dot and Y_h that of -C^T q_dot + g,

    Y_f = lambda_f Y_p - Z,   Z' = lambda_f (lambda_f Y_p - Y_h - Z),   tau_f' = lambda_f (tau - tau_f).

Y_p(q, q_dot) is Pinocchio's regressor at zero velocity with q_dot as acceleration, without gravity;
Y_h = Y(q, q_dot, 0) - d/dt Y_p along q_dot (M_dot q_dot = C q_dot + C^T q_dot), the derivative by
a central difference of Y_p in q along q_dot (second order, relative error ~1e-10). Z is kept only
on the structurally non-zero entries of the regressors.

The update's covector becomes y = Y^T r - kappa Y_f^T e_p: the gradient law moves pi_hat by
Gamma^-1 y; the natural law, with the plan's information metric Q, by (Q + c H)^-1 y, a Bregman
flow whose log-det barrier keeps every body physical (:class:`CompositeNaturalController`). With V
as for the tracking law, V' <= -r^T K_D r - kappa |e_p|^2.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, SimulationError
from .adaptive import AdaptiveController
from .base import Gains, LinearPart, torque_jacobians
from .natural import (DEFAULT_GAMMA, DEFAULT_TRUST_RATE, NaturalAdaptiveController, _factors, _rate,
                      dual_matrices, flow_of_factors, pseudo_inertias)

__all__ = ["RegressorFilter", "CompositeGradientController", "CompositeNaturalController",
           "DEFAULT_FILTER_RATE", "DEFAULT_PREDICTION_GAIN"]

DEFAULT_FILTER_RATE = 5.0
"""lambda_f, 1/s: the filters' bandwidth (above the excitation plan's highest frequency, 1 Hz)."""
DEFAULT_BARRIER = 0.01
"""The composite natural law's final barrier weight, relative to its information metric's slowest base rate at
the prior (floored at the fastest over DEFAULT_BARRIER_SPREAD; see the class)."""
DEFAULT_BARRIER_BOOST = 1e3
"""The composite natural law's barrier weight at the start over its final one (it decays from there)."""
DEFAULT_BARRIER_SPREAD = 1e6
"""The largest ratio of a digit's fastest base rate to its slowest (lambda_max / lambda_min of Lam P at the prior)
the barrier's weight follows; on a digit spread wider, the weight is set by lambda_max / spread (see the class)."""
DEFAULT_BARRIER_TIME = 2.0
"""s: the time constant of the barrier weight's decay."""
DEFAULT_PREDICTION_GAIN = 100.0
"""kappa, rad/s per N m: the prediction error's weight against the tracking error's (with the default
information gain of rate 5e-3, the prediction term moves every base direction at about 0.5/s)."""


class RegressorFilter:
    """The filtered regressor Y_f and torque tau_f of a hand's standard parameters (module docstring).

    Args:
        hand: A :class:`~prosthand.model.Hand`. rate: lambda_f, 1/s (> 0).

    Attributes:
        n_states: Entries of the filter state (the masked Z, then tau_f).
    """

    def __init__(self, hand, rate: float = DEFAULT_FILTER_RATE) -> None:
        self.rate = _rate("gains.filter_rate", rate, 1e6)
        self.nv = hand.nv
        self._model = pin.Model(hand.model)
        self._still = pin.Model(hand.model)
        self._still.gravity = pin.Motion.Zero()
        self._data, self._data_still = self._model.createData(), self._still.createData()
        self._zero = np.zeros(hand.nv)
        rng = np.random.default_rng(20110505)
        pattern = np.zeros((hand.nv, hand.n_parameters), dtype=bool)
        for _ in range(4):  # the structural non-zeros: entries non-zero at random states
            q = rng.uniform(hand.lower, hand.upper)
            v = rng.standard_normal(hand.nv)
            pattern |= np.abs(self.momentum(q, v)) > 0
            pattern |= np.abs(self.rest(q, v)) > 0
        self._rows, self._cols = np.nonzero(pattern)
        self.n_states = self._rows.size + hand.nv

    def _regressor(self, model, data, q, v, a) -> np.ndarray:
        y = pin.computeJointTorqueRegressor(model, data, q, v, a)
        return y if y.ndim == 2 else y.reshape(1, -1)

    def momentum(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Y_p(q, q_dot), (nv, 10 nv): Y_p pi = M(q) q_dot, kg m^2/s per parameter unit."""
        return self._regressor(self._still, self._data_still, q, self._zero, v)

    def rest(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Y_h(q, q_dot), (nv, 10 nv): Y_h pi = -C(q, q_dot)^T q_dot + g(q)."""
        speed = float(np.abs(v).max())
        eps = 1e-5 / max(speed, 1e-3)
        m_dot = (self.momentum(q + eps * v, v) - self.momentum(q - eps * v, v)) / (2.0 * eps)
        return self._regressor(self._model, self._data, q, v, self._zero) - m_dot

    def initial_state(self) -> np.ndarray:
        """Filters at rest: Z = 0, tau_f = 0 (exact for a plant that starts at rest at t0)."""
        return np.zeros(self.n_states)

    def filtered(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, state: np.ndarray):
        """(Y_f (nv, 10 nv), tau_f (nv,), state_dot): the filtered regressor and torque at this state,
        and the filters' derivative for the commanded torque `tau` (N m)."""
        lam = self.rate
        nz = self._rows.size
        y_p = self.momentum(q, v)
        z_dense = np.zeros_like(y_p)
        z_dense[self._rows, self._cols] = state[:nz]
        y_f = lam * y_p - z_dense
        tau_f = state[nz:]
        d = np.empty(state.size)
        d[:nz] = lam * ((lam * y_p - self.rest(q, v))[self._rows, self._cols] - state[:nz])
        d[nz:] = lam * (tau - tau_f)
        return y_f, tau_f, d


def _gain(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
        raise ConfigError(key, f"expected a number >= 0, got {value!r}", value)
    return float(value)


class CompositeGradientController(AdaptiveController):
    """The paper's gradient law plus the prediction error: pi_hat' = Gamma^-1 (Y^T r - kappa Y_f^T e_p).

    Args:
        hand: A :class:`~prosthand.model.Hand` (standard parameters). gains: :class:`Gains`.
        pi0: (10 nv,) initial estimate (default zeros). filter_rate: lambda_f, 1/s.
        prediction_gain: kappa >= 0 (0: the tracking law with an idle filter).

    State: pi_hat (10 nv), then the filter's (see :class:`RegressorFilter`).
    """

    name = "composite-gradient"

    def __init__(self, hand, gains: Gains, pi0=None, *, filter_rate: float = DEFAULT_FILTER_RATE,
                 prediction_gain: float = DEFAULT_PREDICTION_GAIN) -> None:
        super().__init__(hand, gains, pi0)
        self.filter = RegressorFilter(hand, filter_rate)
        self.kappa = _gain("gains.prediction_gain", prediction_gain)
        self._n = hand.n_parameters
        self.state_names = self.state_names + [f"filter.{k}" for k in range(self.filter.n_states)]

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.pi0, self.filter.initial_state()])

    def estimate(self, state: np.ndarray) -> np.ndarray:
        """(10 nv,) standard parameters of a state, or (N, 10 nv) of a history (N, ns)."""
        return np.asarray(state)[..., :self._n]

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        n, lam = self._n, self._Lambda
        e_dot = q_dot_desired - v
        r = e_dot + lam * (q_desired - q)
        y = self._regressor(q, v, r, q_ddot_desired + lam * e_dot)
        pi_hat = state[:n]
        tau = y @ pi_hat + self._KD * r
        y_f, tau_f, d_filter = self.filter.filtered(q, v, tau, state[n:])
        covector = r @ y - self.kappa * ((y_f @ pi_hat - tau_f) @ y_f)
        return tau, np.concatenate([self._gain(covector), d_filter])

    def linearize(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state, *, torque_jacobian=True):
        """The tracking law's linear part (its state coupling padded with zeros for the filter)."""
        n = self._n
        tau, _, lin = super().linearize(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state[:n],
                                        torque_jacobian=torque_jacobian)
        _, s_dot = self.output(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state)
        extra = state.size - n
        pad = np.zeros((extra, self.nv))
        return tau, s_dot, type(lin)(Tq=lin.Tq, Tv=lin.Tv, Ts=np.hstack([lin.Ts, np.zeros((self.nv, extra))]),
                                     Sq=np.vstack([lin.Sq, pad]), Sv=np.vstack([lin.Sv, pad]))

    def jacobian(self, *args):
        return super(AdaptiveController, self).jacobian(*args)


class CompositeNaturalController(NaturalAdaptiveController):
    """The natural law plus the prediction error, physically consistent by construction.

    Without `information` the update is the natural law's closed form on the composite covector,
    J' = gamma w J G(Y^T r - kappa Y_f^T e_p) J (with its trust factor w).

    With an information metric Q (:func:`prosthand.identification.information_metric`: K^T I_b K / rho, the
    excitation plan's) the estimate follows the mirror flow of the Bregman function

        psi_t(pi) = 1/2 pi^T Q pi + c_d(t) sum_k (-log det J_k(pi))   (per digit d, bodies k of d),

    (Q + c H(pi_hat)) pi_hat' = y,  y = Y^T r - kappa Y_f^T e_p,  H the log-det Hessian. Q alone (c = 0) gives the
    base parameters the composite gradient law's rates rho I_b^-1 (every base direction at kappa rho on the
    plan); Q is zero on the unidentifiable directions, where the barrier alone decides: it moves them to keep
    every body inside the physical set. The system is solved in each digit's base coordinates (T the
    orthonormal range of Q_d = T Lam T^T, P = T^T H^-1 T): z = (Lam P + c)^-1 T^T y, pi' = H^-1 T z, H^-1 in
    closed form (H^-1 x = pi(J G(x) J)); so c may be tiny without an ill-conditioned solve (Q + c H itself has a
    condition number near 1e18), and the rate is carried to the log-Cholesky state exactly.

    The barrier's weight decays: c_d(t) = barrier (1 + barrier_boost e^(-t / barrier_time)) s_d, s_d the slowest
    rate lambda_min(Lam P) at the prior, but not below lambda_max(Lam P) / barrier_spread. The floor matters on a
    digit whose rates spread wider than barrier_spread (1e6; the paper's digits spread 7.5e5 to 1.03e6, so it
    raises one weight there by 3 %; the Allegro hand's spread 6e9 to 8e10). There a weight from lambda_min
    alone (1.3e-13 on the Allegro thumb, against 5e-10 to 1.4e-9 on the paper's digits) hardly bounds the
    flow's log-det speed (|pi'|_H up to about |y_b| / (2 sqrt(c Lam)) per base direction): two thumb bodies fell
    to 4e-8 and 4e-11 of their prior's smallest eigenvalue within 11 ms, and a factor overflowed at 0.5 s.
    Large at first, the weight keeps the bodies away from the boundary while the x3 prior's transient
    throws the least-squares directions about (with a small weight from the start the bodies of three digits
    came within 1e-3 of singular and then hardly moved: 96 % worst base error after 30 s); small later, it lets
    the base parameters converge at the least-squares rates (0.23 % worst after 30 s of the excitation plan
    from the x3 prior, every body physical: README). Because c never increases,
    V = 1/2 r^T M r + D_psi_t(pi || pi_hat) has V' = -r^T K_D r - kappa |e_p|^2 + c'(t) D_logdet <= both.

    The integrator sees the adaptation loop (:meth:`linearize`): d tau / d theta = Y d pi / d theta and
    d theta' / d(q, q_dot) through r, so the loop is implicit and the estimate's error enters the step control
    (without them the simulator integrated the state blind, and a near-boundary excursion overflowed it).

    Args: as :class:`~prosthand.control.natural.NaturalAdaptiveController` (gamma and trust_rate serve only
    without `information`), plus filter_rate (lambda_f, 1/s), prediction_gain (kappa >= 0), information (Q,
    (10 nv, 10 nv) symmetric PSD, or None), barrier (>= 0), barrier_boost (>= 0), barrier_time (s, > 0),
    barrier_spread (> 0; inf: the slowest rate alone).

    State: each body's log-Cholesky parameters, then the trust factor (without `information`) or the
    barrier's clock (elapsed time, s, with it), then the filter's.
    """

    name = "composite-natural"

    def __init__(self, hand, gains: Gains, pi0, *, gamma: float = DEFAULT_GAMMA,
                 trust_rate: float = DEFAULT_TRUST_RATE, filter_rate: float = DEFAULT_FILTER_RATE,
                 prediction_gain: float = DEFAULT_PREDICTION_GAIN, information=None,
                 barrier: float = DEFAULT_BARRIER, barrier_boost: float = DEFAULT_BARRIER_BOOST,
                 barrier_time: float = DEFAULT_BARRIER_TIME, barrier_spread: float = DEFAULT_BARRIER_SPREAD) -> None:
        super().__init__(hand, gains, pi0, gamma=gamma, trust_rate=trust_rate)
        self.filter = RegressorFilter(hand, filter_rate)
        self.kappa = _gain("gains.prediction_gain", prediction_gain)
        self._blocks = None
        self.barrier = _gain("barrier", barrier)
        self.barrier_spread = _rate("barrier_spread", barrier_spread, math.inf)
        if information is not None:
            q = np.asarray(information, dtype=float)
            if q.shape != (self._n, self._n) or not np.all(np.isfinite(q)):
                raise ConfigError("information", f"expected a finite ({self._n}, {self._n}) matrix, got {q.shape}",
                                  q.shape)
            self._blocks = []
            h_inv = self._inverse_hessians(self._factors0())
            for digit, joints in hand.digits.items():
                bodies = np.array(joints)
                idx = (10 * bodies[:, None] + np.arange(10)[None, :]).reshape(-1)
                lam, vec = np.linalg.eigh(0.5 * (q[np.ix_(idx, idx)] + q[np.ix_(idx, idx)].T))
                if not lam.max() > 0:
                    raise ConfigError("information", f"the metric is zero on digit '{digit}' (expected a "
                                      "symmetric positive semi-definite matrix with some information on every digit)",
                                      float(lam.max()))
                keep = lam > 1e-9 * lam.max()
                basis = vec[:, keep].reshape(bodies.size, 10, -1)  # T_R: Q's range, (bodies, 10, nbase)
                p0 = np.einsum("kia,kij,kjb->ab", basis, h_inv[bodies], basis)
                rates = np.linalg.eigvals(lam[keep][:, None] * p0).real
                slowest = max(float(rates.min()), float(rates.max()) / self.barrier_spread)
                self._blocks.append((bodies, idx, basis, lam[keep], self.barrier * slowest))
            self._pad = _padded(self._blocks, self._n, self.nv)
            self.state_names[self._n] = "barrier_clock"
        self._own = self._n + 1
        self.barrier_boost = _gain("barrier_boost", barrier_boost)
        self.barrier_time = _rate("barrier_time", barrier_time, math.inf)
        self.state_names = self.state_names + [f"filter.{k}" for k in range(self.filter.n_states)]

    def initial_state(self) -> np.ndarray:
        own = super().initial_state()
        if self._blocks is not None:
            own[-1] = 0.0  # no trust factor with the information metric: the entry is the barrier's clock
        return np.concatenate([own, self.filter.initial_state()])

    def estimate(self, state: np.ndarray) -> np.ndarray:
        return super().estimate(np.asarray(state)[..., :self._own])

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        own = self._own
        lam = self._Lambda
        e_dot = q_dot_desired - v
        r = e_dot + lam * (q_desired - q)
        y = self._regressor(q, v, r, q_ddot_desired + lam * e_dot)
        u = self._pseudo_factors(t, state)
        pi_hat = self._parameters(u)
        tau = y @ pi_hat + self._KD * r
        y_f, tau_f, d_filter = self.filter.filtered(q, v, tau, state[own:])
        covector = r @ y - self.kappa * ((y_f @ pi_hat - tau_f) @ y_f)
        if self._blocks is None:
            w = min(max(state[own - 1], 0.0), 1.0)  # clipped as in the natural law
            return tau, np.concatenate([self._flow(u, covector, w), d_filter])
        out = np.empty(own)
        out[:-1] = self._checked_rates(t, u, covector[None], self._boost(state[own - 1]))[0]
        out[-1] = 1.0  # the barrier's clock
        return tau, np.concatenate([out, d_filter])

    BLOW_UP_HINT = ("lower gains.information_rate, or give the law a stronger barrier: CompositeNaturalController's "
                    "barrier, barrier_boost or barrier_spread")
    """What a run whose estimate left the physical set numerically should change (with the information metric the
    law has no gamma: the natural law's hint would name a knob it does not use)."""

    def _blow_up_words(self) -> tuple[str, str]:
        """This law's own knobs in the error (:attr:`BLOW_UP_HINT`); without the information metric, the natural
        law's closed form: gains.gamma is the knob."""
        return super()._blow_up_words() if self._blocks is None else ("composite natural law", self.BLOW_UP_HINT)

    def _boost(self, elapsed: float) -> float:
        """c(t) / c: the barrier's weight over its final one after `elapsed` seconds (never increasing)."""
        return 1.0 + self.barrier_boost * math.exp(-max(elapsed, 0.0) / self.barrier_time)

    def linearize(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state, *, torque_jacobian=True):
        """Also the adaptation loop's linear part (with the information metric): d tau / d theta = Y d pi/d theta
        and, with Y frozen, d theta' / d(q, v) through r alone (theta' is linear in the covector); d tau/d(q, v)
        by digit-parallel differences of the torque alone (the estimate held)."""
        if self._blocks is None:
            return super().linearize(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state,
                                     torque_jacobian=torque_jacobian)
        tau, s_dot = self.output(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state)
        lam = self._Lambda
        u = self._pseudo_factors(t, state)
        pi_hat = self._parameters(u)

        def torque(q_, v_):
            e_dot = q_dot_desired - v_
            r_ = e_dot + lam * (q_desired - q_)
            return self._regressor(q_, v_, r_, q_ddot_desired + lam * e_dot) @ pi_hat + self._KD * r_

        Tq, Tv = torque_jacobians(torque, q, v, tau, self._groups, positions=torque_jacobian != "velocity") \
            if torque_jacobian else (None, None)
        e_dot = q_dot_desired - v
        y = self._regressor(q, v, e_dot + lam * (q_desired - q), q_ddot_desired + lam * e_dot)
        n, nb, ns = self._n, self.nv, state.size
        ts = np.zeros((nb, ns))
        ts[:, :n] = np.einsum("jkp,kpt->jkt", y.reshape(nb, nb, 10), self._parameter_jacobian(u)).reshape(nb, n)
        sv = np.zeros((ns, nb))
        sv[:n] = -self._checked_rates(t, u, y, self._boost(state[self._own - 1])).T  # column j: theta' of Y_j
        return tau, s_dot, LinearPart(Tq=Tq, Tv=Tv, Ts=ts, Sq=sv * lam, Sv=sv)

    def _checked_rates(self, t: float, u: np.ndarray, covectors: np.ndarray, boost: float) -> np.ndarray:
        """:meth:`_theta_rates`, or a SimulationError naming the body (the one whose factor's diagonal spans the
        most decades: the most nearly singular) and the time when the solve fails or its rates are not finite
        (an estimate degenerating before its log-Cholesky parameters reach their bound)."""
        try:
            with np.errstate(all="ignore"):
                rates = self._theta_rates(u, covectors, boost)
            if np.all(np.isfinite(rates)):
                return rates
        except np.linalg.LinAlgError:
            pass
        with np.errstate(all="ignore"):
            logs = np.log(np.abs(np.diagonal(u, axis1=1, axis2=2)))
        k = int(np.argmax(np.nan_to_num(logs.max(axis=1) - logs.min(axis=1), nan=np.inf, posinf=np.inf)))
        law, hint = self._blow_up_words()
        raise SimulationError(f"the {law}'s estimate of body '{self.body_names[k]}' degenerated at "
                              f"t = {t:.6g} s (its metric's solve failed or gave non-finite rates; the diagonal of its "
                              f"pseudo-inertia's factor spans {np.ptp(logs[k]) / math.log(10):.3g} decades): "
                              f"{hint}", time=t)

    def _theta_rates(self, u: np.ndarray, covectors: np.ndarray, boost: float = 1.0) -> np.ndarray:
        """(m, 10 n) log-Cholesky rates for each of the covectors (m, 10 n): pi' = (c H + Q)^-1 y, solved in each
        digit's base coordinates (class docstring; all digits at once, padded to the largest) and carried to
        the factors exactly."""
        m, nb = covectors.shape[0], u.shape[0]
        pad = self._pad
        h_inv = np.concatenate([self._inverse_hessians(u), np.zeros((1, 10, 10))])[pad.bodies]  # (D, B, 10, 10)
        p = (pad.basis_t @ h_inv @ pad.basis).sum(axis=1) + pad.filler  # P = T^T H^-1 T, (D, R, R)
        d = np.sqrt(p[:, pad.diagonal, pad.diagonal])  # (D, R)
        a = (d * pad.lam)[:, :, None] * (p / d[:, None, :])  # D Lam D P_n, P_n = D^-1 P D^-1
        a[:, pad.diagonal, pad.diagonal] += pad.weight[:, None] * boost
        y = np.concatenate([covectors, np.zeros((m, 1))], axis=1)[:, pad.entries]  # (m, D, B 10)
        y_b = np.einsum("dxa,mdx->dam", pad.flat, y)  # T^T y
        z = np.linalg.solve(a, d[:, :, None] * y_b) / d[:, :, None]  # (D, R, m)
        xi = np.zeros((m, self._n + 1))
        xi[:, pad.entries] = np.einsum("dxa,dam->mdx", pad.flat, z)
        g = np.einsum("mki,iab->mkab", xi[:, :-1].reshape(m, nb, 10), _DUAL)
        s = u.transpose(0, 2, 1)[None] @ g @ u[None]  # J' = J G(xi) J = U S U^T
        return flow_of_factors(np.broadcast_to(u, (m, nb, 4, 4)).reshape(-1, 4, 4),
                               s.reshape(-1, 4, 4)).reshape(m, -1)

    @staticmethod
    def _inverse_hessians(u: np.ndarray) -> np.ndarray:
        """(n, 10, 10) inverse Hessians of -log det J_k in pi_k, from the factors U (n, 4, 4): column i is
        pi(J G(e_i) J) (H^-1 y = pi(J G(y) J), the natural law's closed form)."""
        j = u @ u.transpose(0, 2, 1)
        return (j[:, None] @ _DUAL[None] @ j[:, None]).reshape(-1, 10, 16) @ _TO_PI

    @staticmethod
    def _parameter_jacobian(u: np.ndarray) -> np.ndarray:
        """(n, 10, 10) d pi_k / d theta_k at the factors U (n, 4, 4) (row: parameter, column: log-Cholesky entry):
        dU/d alpha = U, dU/d d_i = U_ii e_i e_i^T, dU/d (s, t) = U_33 times their unit pattern; dJ = dU U^T + U dU^T."""
        d = np.zeros((u.shape[0], 10, 4, 4))
        d[:, 0] = u
        for i in range(3):
            d[:, 1 + i, i, i] = u[:, i, i]
        d[:, 4:] = u[:, 3, 3, None, None, None] * _OFF_PATTERN[None]
        dj = d @ u.transpose(0, 2, 1)[:, None]
        return ((dj + dj.transpose(0, 1, 3, 2)).reshape(-1, 10, 16) @ _TO_PI).transpose(0, 2, 1)

    def _factors0(self) -> np.ndarray:
        return _factors(self.theta0.reshape(-1, 10))


class _Padded(NamedTuple):
    """The digits' base coordinates stacked, padded to the largest digit (D digits, B bodies, R base directions);
    padded entries point at a zero body (index n) and a zero covector entry (index 10 n)."""

    bodies: np.ndarray  # (D, B) body indices
    entries: np.ndarray  # (D, 10 B) parameter indices
    basis: np.ndarray  # (D, B, 10, R) T per body
    basis_t: np.ndarray  # (D, B, R, 10)
    flat: np.ndarray  # (D, 10 B, R)
    lam: np.ndarray  # (D, R) Lam (1 where padded)
    filler: np.ndarray  # (D, R, R) 1 on the padded diagonal (keeps P invertible; its z is 0)
    weight: np.ndarray  # (D,) the final barrier weight c_d
    diagonal: np.ndarray  # (R,)


def _padded(blocks, n: int, nb: int) -> _Padded:
    d = len(blocks)
    b = max(blk[0].size for blk in blocks)
    r = max(blk[3].size for blk in blocks)
    bodies = np.full((d, b), nb)
    entries = np.full((d, 10 * b), n)
    basis = np.zeros((d, b, 10, r))
    lam = np.ones((d, r))
    filler = np.zeros((d, r, r))
    for i, (bod, idx, t, lm, _) in enumerate(blocks):
        bodies[i, :bod.size] = bod
        entries[i, :idx.size] = idx
        basis[i, :bod.size, :, :lm.size] = t
        lam[i, :lm.size] = lm
        filler[i, np.arange(lm.size, r), np.arange(lm.size, r)] = 1.0
    return _Padded(bodies, entries, basis, basis.transpose(0, 1, 3, 2).copy(), basis.reshape(d, 10 * b, r), lam,
                   filler, np.array([blk[4] for blk in blocks]), np.arange(r))


_DUAL = dual_matrices(np.eye(10).reshape(-1))  # G(e_i), (10, 4, 4)
_TO_PI = np.linalg.pinv(pseudo_inertias(np.eye(10).reshape(-1)).reshape(10, 16).T).T  # J (16) -> pi (10), (16, 10)
_OFF_PATTERN = _factors(np.eye(10)[4:]) - _factors(np.zeros((1, 10)))  # dU / d(s12 .. t3) at alpha = 0, (6, 4, 4)
