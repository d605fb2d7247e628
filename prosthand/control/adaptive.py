"""The paper's adaptive law, eqs. 34-39, on any parameterisation of the dynamics.

With e = q_desired - q, r = e_dot + Lambda e, qr_dot = q_dot_desired + Lambda e and
qr_ddot = q_ddot_desired + Lambda e_dot (eqs. 34-35), the law is

    tau      = Y(q, q_dot, qr_dot, qr_ddot) pi_hat + K_D r          (eq. 38)
    pi_hat'  = Gamma^-1 Y^T r                                       (eq. 39, sign restored)

where Y pi = M(q) qr_ddot + C(q, q_dot) qr_dot + g(q) is the Slotine-Li regressor
of the backend it is given: ``Hand`` (Pinocchio, 10 standard parameters per body)
or ``ClosedFormHand`` (the closed-form base parameters). With the Christoffel C,
V = 1/2 r^T M r + 1/2 pi_tilde^T Gamma pi_tilde has V_dot = -r^T K_D r <= 0.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .._arrays import vector
from ..errors import ConfigError
from .base import Controller, Gains, LinearPart, central_differences, digit_groups, torque_jacobians

__all__ = ["AdaptiveController", "RegressorDynamics"]


class RegressorDynamics(Protocol):
    """What the adaptive law needs of a dynamics backend (``Hand`` and ``ClosedFormHand`` have it)."""

    nv: int
    digits: dict[str, tuple[int, ...]]

    @property
    def n_parameters(self) -> int: ...

    def parameters(self) -> np.ndarray: ...

    def parameter_names(self) -> list[str]: ...

    def slotine_li_unchecked(self, q: np.ndarray, v: np.ndarray, vr: np.ndarray,
                             ar: np.ndarray) -> np.ndarray: ...

    def tracking_regressor(self, q: np.ndarray, v: np.ndarray, r: np.ndarray, ar: np.ndarray) -> np.ndarray:
        """Y(q, v, v + r, ar): the Slotine-Li regressor from the filtered error r."""


class AdaptiveController(Controller):
    """Adaptive tracking control (eqs. 34-39); the internal state is the estimate pi_hat.

    Args:
        dynamics: The model whose regressor the law uses. Only its structure is
            used: its own parameter values are never read (pi_hat starts at `pi0`).
        gains: :class:`Gains` (Lambda, K_D per joint; Gamma^-1 per parameter).
        pi0: (n_parameters,) initial estimate, default zeros (the paper's premise).
    """

    name = "adaptive"

    def __init__(self, dynamics: RegressorDynamics, gains: Gains, pi0=None) -> None:
        self.dynamics = dynamics
        self.nv = dynamics.nv
        self.gains = gains
        n = dynamics.n_parameters
        self.pi0 = np.zeros(n) if pi0 is None else vector("pi0", pi0, n)
        if gains.Gamma_inv.shape not in ((n,), (n, n)):
            raise ConfigError("gains.Gamma_inv", f"has shape {gains.Gamma_inv.shape} for {n} parameters")
        self.state_names = dynamics.parameter_names()
        self._Lambda, self._KD = gains.Lambda, gains.KD
        self._Gamma_inv = gains.Gamma_inv
        self._regressor = dynamics.tracking_regressor
        self._groups = digit_groups(dynamics.digits, self.nv)
        self._diagonal_gain = self._Gamma_inv.ndim == 1

    def initial_state(self) -> np.ndarray:
        return self.pi0.copy()

    def _regressor_and_r(self, q, v, q_desired, q_dot_desired, q_ddot_desired):
        """Y(q, q_dot, qr_dot, qr_ddot) and r (tracking_errors() inlined: this is the closed loop's hot path,
        with qr_dot = q_dot + r and qr_ddot = q_ddot_desired + Lambda e_dot)."""
        lam = self._Lambda
        e_dot = q_dot_desired - v
        r = e_dot + lam * (q_desired - q)
        return self._regressor(q, v, r, q_ddot_desired + lam * e_dot), r

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        lam = self._Lambda  # _regressor_and_r() inlined: one Python call less on the hot path
        e_dot = q_dot_desired - v
        r = e_dot + lam * (q_desired - q)
        y = self._regressor(q, v, r, q_ddot_desired + lam * e_dot)
        return y @ state + self._KD * r, self._Gamma_inv * (r @ y) if self._diagonal_gain else self._gain(r @ y)

    def _gain(self, x: np.ndarray) -> np.ndarray:
        """Gamma^-1 x for a vector or a matrix x (rows = parameters): a diagonal gain scales rows."""
        gamma = self._Gamma_inv
        if gamma.ndim == 2:
            return gamma @ x
        return gamma * x if x.ndim == 1 else gamma[:, None] * x

    def linearize(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state, *, torque_jacobian=True):
        """Also the law's linear part, for the integrator's implicit stages.

        d tau/d(q, v) by digit-parallel finite differences: the estimate makes the
        loop stiffer than K_D alone, because tau contains M_hat(q) qr_ddot with
        qr_ddot = q_ddot_desired + Lambda (q_dot_desired - q_dot), a velocity feedback Lambda M_hat
        whose estimated inertia M_hat can be hundreds of times the true one (the
        inertial parameters are poorly excited). d tau/d s = Y exactly; with Y frozen,
        s_dot ~ -Gamma^-1 Y^T (q_dot + Lambda q): the adaptation loop, whose rate
        Gamma^-1 |Y|^2 / K_D reaches thousands of 1/s while the errors are large.
        """
        y, r = self._regressor_and_r(q, v, q_desired, q_dot_desired, q_ddot_desired)
        tau = y @ state + self._KD * r

        def torque(q_, v_):
            y_, r_ = self._regressor_and_r(q_, v_, q_desired, q_dot_desired, q_ddot_desired)
            return y_ @ state + self._KD * r_

        Tq, Tv = torque_jacobians(torque, q, v, tau, self._groups, positions=torque_jacobian != "velocity") \
            if torque_jacobian else (None, None)
        gy_t = self._gain(y.T)
        sv = -gy_t
        return tau, gy_t @ r, LinearPart(Tq=Tq, Tv=Tv, Ts=y, Sq=sv * self._Lambda, Sv=sv)

    def jacobian(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        """The full Jacobian (see ``Controller.jacobian``): d tau/d s = Y and d s_dot/d s = 0 exactly (the
        law is affine in the estimate), the rest by central differences in q and v (4 nv regressor calls)."""
        nv = self.nv
        y, _ = self._regressor_and_r(q, v, q_desired, q_dot_desired, q_ddot_desired)

        def law(x):
            y_, r_ = self._regressor_and_r(x[:nv], x[nv:], q_desired, q_dot_desired, q_ddot_desired)
            return np.concatenate([y_ @ state + self._KD * r_, self._gain(r_ @ y_)])

        d = central_differences(law, np.concatenate([q, v]))
        ns = state.size
        return LinearPart(Tq=d[:nv, :nv], Tv=d[:nv, nv:], Ts=y, Sq=d[nv:, :nv], Sv=d[nv:, nv:], Ss=np.zeros((ns, ns)))
