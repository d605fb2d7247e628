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
Gamma^-1 y, the natural law by J' = gamma J G(y) J. With V as for the tracking law,
V' = -r^T K_D r - kappa |e_p|^2.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from .adaptive import AdaptiveController
from .base import Gains
from .natural import (DEFAULT_GAMMA, DEFAULT_TRUST_RATE, NaturalAdaptiveController, _rate, dual_matrices,
                      flow_of_factors, pseudo_inertias)

__all__ = ["RegressorFilter", "CompositeGradientController", "CompositeNaturalController",
           "DEFAULT_FILTER_RATE", "DEFAULT_PREDICTION_GAIN"]

DEFAULT_FILTER_RATE = 5.0
"""lambda_f, 1/s: the filters' bandwidth (above the excitation plan's highest frequency, 1 Hz)."""
DEFAULT_BARRIER = 0.01
"""The composite natural law's barrier weight relative to its information metric (see the class)."""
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
    J' = gamma w J G(Y^T r - kappa Y_f^T e_p) J. With an information metric Q (e.g. the excitation plan's,
    :func:`prosthand.identification.information_metric`) the Bregman function becomes
    psi = -sum_k c_k log det J_k / w + 1/2 pi^T Q pi: the update is pi' = (c H / w + Q)^-1 y, solved per
    digit (Q couples a digit's bodies), and carried to the log-Cholesky state exactly (J' = U S U^T,
    S = U^-1 J(pi') U^-T). The barrier keeps every body inside the physical set (its divergence is
    infinite on the boundary) while Q makes the base directions converge at the plan's least-squares
    rates; V = 1/2 r^T M r + D_psi(pi || pi_hat) has V' <= -r^T K_D r - kappa |e_p|^2. The barrier's
    weight c is per digit `barrier` times tr(Q_d) / tr(H_d) at the prior (scale-free: 1 % by default),
    and takes the place of 1/gamma, also in the trust factor (c / w). Measured, this law stays physical and
    stable but hardly converges: while r is not small the trust factor stays near 0 and c / w slows every
    direction; without the trust factor (w = 1) it blows up in the transient (the log-Cholesky state's
    rates near the boundary outrun the integrator).

    Args: as :class:`~prosthand.control.natural.NaturalAdaptiveController`, plus filter_rate (lambda_f,
    1/s), prediction_gain (kappa >= 0) and information (Q, (10 nv, 10 nv) symmetric PSD, or None).

    State: the natural law's (log-Cholesky parameters, trust), then the filter's.
    """

    name = "composite-natural"

    def __init__(self, hand, gains: Gains, pi0, *, gamma: float = DEFAULT_GAMMA,
                 trust_rate: float = DEFAULT_TRUST_RATE, filter_rate: float = DEFAULT_FILTER_RATE,
                 prediction_gain: float = DEFAULT_PREDICTION_GAIN, information=None,
                 barrier: float = DEFAULT_BARRIER) -> None:
        super().__init__(hand, gains, pi0, gamma=gamma, trust_rate=trust_rate)
        self.filter = RegressorFilter(hand, filter_rate)
        self.kappa = _gain("gains.prediction_gain", prediction_gain)
        self._blocks = None
        if information is not None:
            q = np.asarray(information, dtype=float)
            if q.shape != (self._n, self._n) or not np.all(np.isfinite(q)):
                raise ConfigError("information", f"expected a finite ({self._n}, {self._n}) matrix, got {q.shape}",
                                  q.shape)
            self._blocks = []
            self._basis = pseudo_inertias(np.eye(10).reshape(-1))  # E_i = J(e_i), (10, 4, 4)
            h0 = self._log_det_hessian(np.linalg.inv(self._factors0()))
            self._weight = np.empty(self.nv)  # c_k, the barrier's weight per body
            for joints in hand.digits.values():
                bodies = np.array(joints)
                idx = (10 * bodies[:, None] + np.arange(10)[None, :]).reshape(-1)
                q_d = q[np.ix_(idx, idx)]
                self._weight[bodies] = _gain("barrier", barrier) * np.trace(q_d) / np.trace(h0[bodies], axis1=1,
                                                                                          axis2=2).sum()
                self._blocks.append((bodies, idx, q_d))
        self._own = self._n + 1
        self.state_names = self.state_names + [f"filter.{k}" for k in range(self.filter.n_states)]

    def initial_state(self) -> np.ndarray:
        return np.concatenate([super().initial_state(), self.filter.initial_state()])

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
        w = min(max(state[own - 1], 0.0), 1.0)  # clipped as in the natural law
        if self._blocks is None:
            return tau, np.concatenate([self._flow(u, covector, w), d_filter])
        out = np.empty(own)
        tracking = (u.transpose(0, 2, 1) @ dual_matrices(r @ y) @ u) / self._weight[:, None, None]
        out[-1] = self._trust_rate(tracking, w)
        out[:-1] = flow_of_factors(u, self._relative_rates(u, covector, w)).reshape(-1)
        return tau, np.concatenate([out, d_filter])

    def _relative_rates(self, u: np.ndarray, covector: np.ndarray, w: float) -> np.ndarray:
        """S (n, 4, 4) with J' = U S U^T for pi' = (H / (gamma w) + Q)^-1 covector, digit by digit."""
        u_inv = np.linalg.inv(u)
        hessian = self._log_det_hessian(u_inv) * (self._weight / max(w, 1e-12))[:, None, None]
        pi_dot = np.empty(self._n)
        for bodies, idx, q in self._blocks:
            m = q.copy()
            for k, b in enumerate(bodies):
                m[10 * k:10 * k + 10, 10 * k:10 * k + 10] += hessian[b]
            pi_dot[idx] = np.linalg.solve(m, covector[idx])
        return u_inv @ pseudo_inertias(pi_dot) @ u_inv.transpose(0, 2, 1)

    def _factors0(self) -> np.ndarray:
        from .natural import _factors

        return _factors(self.theta0.reshape(-1, 10))

    def _log_det_hessian(self, u_inv: np.ndarray) -> np.ndarray:
        """(n, 10, 10) Hessians of -log det J_k in pi_k: tr(J^-1 E_i J^-1 E_j), from U^-1 (n, 4, 4)."""
        j_inv = u_inv.transpose(0, 2, 1) @ u_inv
        a = np.einsum("kab,ibc->kiac", j_inv, self._basis)
        return np.einsum("kiab,kjba->kij", a, a)
