"""The natural (Bregman, log-det) adaptive law: estimates that stay physical rigid bodies.

The paper's gradient law (:mod:`.adaptive`) moves the standard parameters pi_hat along
Gamma^-1 Y^T r, a flat metric that knows nothing of physics: its estimates leave the set
of rigid bodies (negative inertias, impossible centres of mass). The natural law moves them
along the same signal in the metric of the log-det barrier of each body's 4x4 pseudo-inertia

    J_k = [[Sigma_k, h_k], [h_k^T, m_k]],   Sigma_k = tr(I_k)/2 1 - I_k,

which is positive definite exactly when body k is physically consistent:

    pi_hat' = gamma H(pi_hat)^-1 Y^T r,   H = Hessian of  -sum_k log det J_k(pi_hat),

per body in closed form J_k' = gamma J_k G_k J_k, with G_k the symmetric 4x4 matrix
whose trace pairing with the pseudo-inertia map is Y^T r: tr(G_k J_k(pi)) = (Y^T r)_k . pi_k.
With the Bregman divergence D of -log det, V = 1/2 r^T M r + D(pi || pi_hat) / gamma has
V' = -r^T K_D r, as the gradient law's quadratic V has (docs/model.md, "Physically
consistent adaptation").

The internal state is not pi_hat but each body's log-Cholesky parameters (Pinocchio's
``pin.LogCholeskyParameters``: J = U U^T, U = e^alpha [[e^d1, s12, s13, t1], [0, e^d2,
s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]). Every real state is a positive definite J, so
the estimate is physical at every integration step by construction, whatever the
integrator does; the flow J' = gamma J G J is carried to the factor exactly
(U' = U X with X + X^T = gamma U^T G U, X upper triangular).

The update is multiplicative (J' is quadratic in J): in the initial transient, where r is
large, an estimate can grow exponentially before the tracking error has shrunk (unbounded,
the law blows up from gamma = 1e4 on the paper's scenario). The law therefore runs at
gamma_eff = gamma w(t) with a trust factor w in [0, 1] (the state's last entry) that starts at
0 and rises toward 1 / (1 + rate / sigma) at beta = 10 max(Lambda) per second, never falling:

    w' = beta max(0, 1 / (1 + rate / sigma) - w),   rate = gamma max_k |U_k^T G_k U_k|_F,

where rate is the relative rate of change of the pseudo-inertias at full trust (1/s) and sigma
(``trust_rate``, default 10/s) the largest one the transient is allowed: whatever gamma, an
estimate changes by at most about e^(sigma t) while the target keeps w small. Because gamma_eff
never decreases, the Lyapunov argument survives: V = 1/2 r^T M r + D / gamma_eff(t) has
V' = -r^T K_D r + D d(1/gamma_eff)/dt <= -r^T K_D r (for t > 0, once w > 0). A later transient
meets the full rate (w does not fall back). The law reads w clipped to [0, 1]: an integrator whose
stage weights are not all positive (the simulator's IMEX pair has one negative weight) overshoots the
fast rise of w (measured on the paper's 20 s before the clip: w between -9 and 2.1), and a negative w
would run the law backwards.

The controller's step runs as one compiled kernel for all bodies (numba, :mod:`._natural_kernel`,
compiled on the law's first step in each process), or as the numpy fused step: see ``USE_COMPILED_STEP``.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from .._arrays import vector
from ..errors import ConfigError, InputError, SimulationError
from .base import Controller, Gains, digit_groups

__all__ = ["NaturalAdaptiveController", "DEFAULT_GAMMA", "LOG_CHOLESKY_NAMES", "pseudo_inertias",
           "parameters_from_pseudo_inertias", "log_cholesky", "parameters_from_log_cholesky",
           "dual_matrices", "flow_of_factors", "log_det_divergence", "min_pseudo_inertia_eigenvalues"]

DEFAULT_GAMMA = 1e4
"""Default rate gamma of the natural law (units: 1 / (N m rad), so that gamma J G J is a rate of J)."""
DEFAULT_TRUST_RATE = 10.0
"""sigma, 1/s: the largest relative rate of change of a pseudo-inertia that the trust factor lets through."""
MAX_GAMMA = 1e6
"""Largest gamma accepted (the default is 1e4)."""

LOG_CHOLESKY_NAMES = ("alpha", "d1", "d2", "d3", "s12", "s23", "s13", "t1", "t2", "t3")
"""Names of Pinocchio's ten log-Cholesky parameters of one body, in its order."""

_UPPER_POSITIONS = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))  # s12, s23, s13, t1, t2, t3 in U
_OFF_ROWS = np.array([p[0] for p in _UPPER_POSITIONS])
_OFF_COLS = np.array([p[1] for p in _UPPER_POSITIONS])
_DIAG = np.arange(3)
_LOG_BOUND = 150.0  # |alpha|, |d_i| beyond this: a factor whose square under- or overflows (J singular)
USE_COMPILED_STEP = True
"""Whether :meth:`NaturalAdaptiveController.output` runs its step as one compiled kernel (numba, module
``prosthand.control._natural_kernel``, compiled on the law's first step in each process and cached on disk) or
as the numpy fused step (False; also used whatever this flag when numba does not import). Both give the same
numbers to rounding (tests/test_natural_kernel.py); the kernel makes the law's step about 2.5 times faster
(benchmarks/bench_adaptation.py)."""


def _linear_maps() -> dict[str, np.ndarray]:
    """Constant matrices of the law's linear steps on flattened 4x4 matrices (row-major, 16 entries), so that
    the hot path is a few batched products instead of many small array operations (each map is checked
    against its definition in tests/test_natural.py through the functions that use it)."""
    eye16 = np.eye(16).reshape(16, 4, 4)
    to_pi = np.array([parameters_from_pseudo_inertias(m[None])  # J (16) -> pi (10): linear
                      for m in 0.5 * (eye16 + eye16.transpose(0, 2, 1))])
    dual = np.array([dual_matrices(e).reshape(16) for e in np.eye(10)])  # y (10) -> G (16)
    z = np.zeros((16, 16))  # S (16) -> Z = triu(S, 1) + diag(S)/2 - S_33/2 1 (16), S symmetric
    for i in range(4):
        for j in range(4):
            if j > i:
                z[4 * i + j, 4 * i + j] = 1.0
            elif i == j:
                z[5 * i, 5 * i] += 0.5
                z[15, 5 * i] -= 0.5
    diag_u = np.zeros((3, 16))
    diag_u[np.arange(3), 5 * np.arange(3)] = 1.0
    off_u = np.zeros((6, 16))
    off_u[np.arange(6), 4 * _OFF_ROWS + _OFF_COLS] = 1.0
    e33 = np.zeros(16)
    e33[15] = 1.0
    rates = np.zeros((32, 10))  # [S, V Z] (32) -> theta': alpha' = S_33/2, d_i' = Z_ii = (S_ii - S_33)/2, rest V Z
    rates[15, 0] = 0.5
    rates[5 * np.arange(3), 1 + np.arange(3)] = 0.5
    rates[15, 1:4] = -0.5
    rates[16 + 4 * _OFF_ROWS + _OFF_COLS, 4 + np.arange(6)] = 1.0
    return {"to_pi": to_pi, "dual": dual, "z": z, "diag_u": diag_u, "off_u": off_u, "e33": e33, "rates": rates}


def pseudo_inertias(pi: np.ndarray) -> np.ndarray:
    """(n, 4, 4) pseudo-inertias of (10 n,) standard parameters (layout of :mod:`prosthand.model.parameters`)."""
    p = np.asarray(pi, dtype=float).reshape(-1, 10)
    m, h = p[:, 0], p[:, 1:4]
    ixx, ixy, iyy, ixz, iyz, izz = (p[:, k] for k in range(4, 10))
    half = 0.5 * (ixx + iyy + izz)
    j = np.empty((p.shape[0], 4, 4))
    j[:, 0, 0], j[:, 1, 1], j[:, 2, 2] = half - ixx, half - iyy, half - izz
    j[:, 0, 1] = j[:, 1, 0] = -ixy
    j[:, 0, 2] = j[:, 2, 0] = -ixz
    j[:, 1, 2] = j[:, 2, 1] = -iyz
    j[:, :3, 3] = j[:, 3, :3] = h
    j[:, 3, 3] = m
    return j


def parameters_from_pseudo_inertias(j: np.ndarray) -> np.ndarray:
    """(10 n,) standard parameters of (n, 4, 4) pseudo-inertias (the inverse of :func:`pseudo_inertias`)."""
    sigma = j[:, :3, :3]
    trace = sigma[:, 0, 0] + sigma[:, 1, 1] + sigma[:, 2, 2]  # tr(Sigma) = tr(I) / 2, I = tr(Sigma) 1 - Sigma
    out = np.empty((j.shape[0], 10))
    out[:, 0] = j[:, 3, 3]
    out[:, 1:4] = j[:, :3, 3]
    out[:, 4], out[:, 6], out[:, 9] = trace - sigma[:, 0, 0], trace - sigma[:, 1, 1], trace - sigma[:, 2, 2]
    out[:, 5], out[:, 7], out[:, 8] = -sigma[:, 0, 1], -sigma[:, 0, 2], -sigma[:, 1, 2]
    return out.reshape(-1)


def _factors(theta: np.ndarray) -> np.ndarray:
    """(n, 4, 4) upper-triangular factors U (J = U U^T) of (n, 10) log-Cholesky parameters (Pinocchio's)."""
    m = _MAPS
    ex = np.exp(theta[:, :4])
    return ((ex[:, 1:4] @ m["diag_u"] + theta[:, 4:] @ m["off_u"] + m["e33"]) * ex[:, :1]).reshape(-1, 4, 4)


def parameters_from_log_cholesky(theta: np.ndarray) -> np.ndarray:
    """(10 n,) standard parameters of (10 n,) log-Cholesky parameters (as ``pin.LogCholeskyParameters``,
    batched): always a physically consistent vector."""
    u = _factors(np.asarray(theta, dtype=float).reshape(-1, 10))
    return parameters_from_pseudo_inertias(u @ u.transpose(0, 2, 1))


def log_cholesky(pi: np.ndarray, body_names: list[str] | None = None) -> np.ndarray:
    """(10 n,) log-Cholesky parameters of (10 n,) standard parameters (Pinocchio has only the other way).

    Raises:
        InputError: A body whose pseudo-inertia is not positive definite (named, with its smallest
            eigenvalue): it has no log-Cholesky parameters.
    """
    p = np.asarray(pi, dtype=float).reshape(-1, 10)
    j = pseudo_inertias(p)
    names = body_names or [f"body {k}" for k in range(p.shape[0])]
    out = np.empty((p.shape[0], 10))
    flip = np.eye(4)[::-1]
    for k, jk in enumerate(j):
        scale = float(np.abs(jk).max()) if np.all(np.isfinite(jk)) else math.nan
        try:
            if not scale > 0:
                raise np.linalg.LinAlgError
            low = np.linalg.cholesky(flip @ jk @ flip / scale)  # J = U U^T, U upper = flip L flip
        except np.linalg.LinAlgError:
            eig = float(np.linalg.eigvalsh(jk)[0]) if np.all(np.isfinite(jk)) else math.nan
            raise InputError("pi0", f"body '{names[k]}' is not a physical rigid body (pseudo-inertia eigenvalue "
                             f"{eig:.3g}; expected positive definite: positive mass, triangle inequality, a centre "
                             "of mass inside its body)", p[k].tolist()) from None
        u = flip @ low @ flip * math.sqrt(scale)
        alpha = math.log(u[3, 3])
        w = u / u[3, 3]
        out[k, 0] = alpha
        out[k, 1:4] = np.log(np.diag(w)[:3])
        out[k, 4:10] = w[_OFF_ROWS, _OFF_COLS]
    return out.reshape(-1)


def dual_matrices(y: np.ndarray) -> np.ndarray:
    """(n, 4, 4) symmetric G_k with tr(G_k J_k(pi)) = y_k . pi_k for every pi: the (10 n,) covector y
    (e.g. Y^T r) as matrices paired with the pseudo-inertias."""
    p = np.asarray(y, dtype=float).reshape(-1, 10)
    g = np.empty((p.shape[0], 4, 4))
    # y_I paired with I as a symmetric matrix Y_I (off-diagonals halved); I = tr(Sigma) 1 - Sigma gives
    # the Sigma block tr(Y_I) 1 - Y_I; h's block is y_h / 2 (it appears twice in J), m's is y_m.
    yxx, yyy, yzz = p[:, 4], p[:, 6], p[:, 9]
    trace = yxx + yyy + yzz
    g[:, 0, 0], g[:, 1, 1], g[:, 2, 2] = trace - yxx, trace - yyy, trace - yzz
    g[:, 0, 1] = g[:, 1, 0] = -0.5 * p[:, 5]
    g[:, 0, 2] = g[:, 2, 0] = -0.5 * p[:, 7]
    g[:, 1, 2] = g[:, 2, 1] = -0.5 * p[:, 8]
    g[:, :3, 3] = g[:, 3, :3] = 0.5 * p[:, 1:4]
    g[:, 3, 3] = p[:, 0]
    return g


def log_det_divergence(pi: np.ndarray, pi_hat: np.ndarray) -> np.ndarray:
    """(n,) Bregman divergences of -log det J between the bodies of `pi` and `pi_hat` (both (10 n,), physical):
    D_k = tr(J_hat^-1 J) - log det(J_hat^-1 J) - 4 >= 0, zero only where the bodies are equal."""
    j, jh = pseudo_inertias(pi), pseudo_inertias(pi_hat)
    ratio = np.linalg.solve(jh, j)
    logdet = np.linalg.slogdet(ratio)[1]  # J_hat^-1 J has a positive determinant (both positive definite)
    return np.trace(ratio, axis1=1, axis2=2) - logdet - 4.0


def min_pseudo_inertia_eigenvalues(pi: np.ndarray) -> np.ndarray:
    """(n,) smallest eigenvalue of each body's pseudo-inertia, kg m^2 (positive: physically consistent);
    `pi` is (10 n,) or a history (N, 10 n), giving (N, n)."""
    p = np.asarray(pi, dtype=float)
    lead = p.shape[:-1]
    return np.linalg.eigvalsh(pseudo_inertias(p.reshape(-1))).reshape(*lead, -1, 4)[..., 0]


class NaturalAdaptiveController(Controller):
    """Adaptive tracking control with the natural (log-det Bregman) update (see the module docstring).

    tau = Y pi_hat + K_D r as in the paper's law; the estimate moves by J_k' = gamma w J_k G_k J_k.

    Args:
        hand: The model whose regressor the law uses (a :class:`~prosthand.model.Hand`: Pinocchio's
            standard parameters, 10 per body). Its own parameter values are never read.
        gains: :class:`~prosthand.control.Gains` (Lambda, K_D per joint; Gamma^-1 is not used).
        pi0: (10 nv,) initial estimate, a physical body per joint (e.g.
            :func:`prosthand.identification.geometry_prior`): the log-det divergence is infinite outside
            the physical set, so zero (the gradient law's start) is not allowed.
        gamma: The rate, in (0, MAX_GAMMA] (units 1/(N m rad)).
        trust_rate: sigma of the trust factor, 1/s (> 0; ``math.inf``: w = 1 from the start, no bound).

    State: per body its ten log-Cholesky parameters (``pin.LogCholeskyParameters`` order), then w.

    Raises:
        ConfigError: A gamma or trust_rate that is not a positive number (gamma at most MAX_GAMMA).
        InputError: `pi0` of the wrong shape, or a body of it that is not physical (named).
    """

    name = "adaptive-natural"

    def __init__(self, hand, gains: Gains, pi0, *, gamma: float = DEFAULT_GAMMA,
                 trust_rate: float = DEFAULT_TRUST_RATE) -> None:
        self.gamma = _rate("gains.gamma", gamma, MAX_GAMMA)
        self.trust_rate = _rate("gains.trust_rate", trust_rate, math.inf)
        self.dynamics = hand
        self.nv = hand.nv
        self.gains = gains
        self.body_names = list(hand.body_names)
        self.pi0 = vector("pi0", pi0, 10 * self.nv)
        self.theta0 = log_cholesky(self.pi0, self.body_names)
        self._Lambda, self._KD = gains.Lambda, gains.KD
        self._regressor = hand.tracking_regressor
        self._groups = digit_groups(hand.digits, self.nv)
        self._inv_sigma = 0.0 if math.isinf(self.trust_rate) else 1.0 / self.trust_rate
        self._rise = 10.0 * float(np.max(gains.Lambda))  # beta, 1/s
        self._n = 10 * self.nv
        self.state_names = [f"{b}.{p}" for b in self.body_names for p in LOG_CHOLESKY_NAMES] + ["trust"]
        self._step = _step_maps(self.gamma, self.nv)

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.theta0, [1.0 if self._inv_sigma == 0.0 else 0.0]])

    def estimate(self, state: np.ndarray) -> np.ndarray:
        """(10 nv,) standard parameters of a state (ns,), or (N, 10 nv) of a history (N, ns)."""
        s = np.asarray(state, dtype=float)
        n = self._n
        if s.ndim == 2:
            return parameters_from_log_cholesky(s[:, :n].reshape(-1)).reshape(s.shape[0], n)
        return parameters_from_log_cholesky(s[:n])

    def _pseudo_factors(self, t: float, state: np.ndarray) -> np.ndarray:
        """The factors U (nv, 4, 4) of the state; a SimulationError naming the body if one has left the
        cone numerically (a factor's diagonal that overflowed or underflowed: J singular or infinite)."""
        theta = state[:self._n].reshape(-1, 10)
        logs = theta[:, :4]  # the logs of the factor's scale and diagonal: J's entries ~ e^(2 (alpha + d_i))
        if not (logs.min() > -_LOG_BOUND and logs.max() < _LOG_BOUND):  # NaN included
            k = int(np.argmax(~((logs > -_LOG_BOUND) & (logs < _LOG_BOUND)).all(axis=1)))
            law, hint = self._blow_up_words()
            raise SimulationError(f"the {law}'s estimate of body '{self.body_names[k]}' left the physical "
                                  f"set at t = {t:.6g} s (log-Cholesky parameters {theta[k].tolist()}): a factor of "
                                  f"its pseudo-inertia under- or overflowed ({hint})", time=t)
        return _factors(theta)

    def _blow_up_words(self) -> tuple[str, str]:
        """(the law's name in a message, what to change) for an estimate that left the physical set numerically."""
        return "natural law", "lower gains.gamma"

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        lam = self._Lambda
        e_dot = q_dot_desired - v
        r = e_dot + lam * (q_desired - q)
        y = self._regressor(q, v, r, q_ddot_desired + lam * e_dot)
        step = _compiled_step() if USE_COMPILED_STEP else None
        if step is None:
            return self._numpy_step(t, r, y, state)
        n = self._n
        w = min(max(float(state[n]), 0.0), 1.0)  # the integrator overshoots the rise of w (module docstring)
        pi, out, bad = step(state[:n].reshape(-1, 10), r @ y, self.gamma, w, self._inv_sigma, self._rise,
                            _LOG_BOUND)
        if bad >= 0:
            return self._numpy_step(t, r, y, state)  # its exact check raises, naming the body and the time
        return y @ pi + self._KD * r, out

    def _numpy_step(self, t: float, r: np.ndarray, y: np.ndarray, state: np.ndarray):
        """output()'s step in numpy, from r (nv,) and the regressor y (nv, 10 nv): the reference of the compiled
        kernel and its fallback without numba (tests/test_natural_kernel.py compares them)."""
        # _pseudo_factors, _parameters and _flow fused into fewer numpy calls (their per-call overhead, not
        # arithmetic, is the cost on 4x4 matrices); the same numbers (tests/test_natural.py checks them).
        n, m = self._n, self._step
        theta = state[:n]
        if not theta @ theta < _LOG_BOUND * _LOG_BOUND:  # sufficient for the logs' bounds (NaN fails it too)
            self._pseudo_factors(t, state)  # the exact check: raises, naming the body, if a log is out of bounds
        row = m.template.copy()  # per body [c (10) | e^alpha, e^d1, e^d2, e^d3 | s12 ... t3 | 1]
        row[:, :10] = (r @ y).reshape(-1, 10)
        row[:, 10:20] = theta.reshape(-1, 10)
        logs = row[:, 10:14]
        np.exp(logs, out=logs)
        lifted = row @ m.lift  # [G(gamma c) | V | V | V^T | V at flow_v], V = U / e^alpha
        lifted[:, 16:64] *= row[:, 10:11]  # V -> U
        mats = lifted[:, :64].reshape(-1, 4, 4, 4)
        products = mats[:, :2] @ mats[:, 2:]  # [G U, U U^T]
        rel = (mats[:, 3] @ products[:, 0]).reshape(-1, 16)  # gamma U^T G U: relative rates at full trust
        out = np.empty(n + 1)  # fresh: the caller may keep it
        w = min(max(float(state[n]), 0.0), 1.0)  # the integrator overshoots the rise of w (module docstring)
        rates = out[:n].reshape(-1, 10)
        np.matmul(lifted[:, 64:] * rel[:, m.flow_rel], m.flow, out=rates)  # flow_of_factors(U, rel)
        rates *= w
        out[n] = self._fast_trust_rate(rel, w)
        pi = (products[:, 1].reshape(-1, 16) @ _MAPS["to_pi"]).reshape(-1)
        return y @ pi + self._KD * r, out

    def _fast_trust_rate(self, rel: np.ndarray, w: float) -> float:
        """:meth:`_trust_rate` of `rel` flattened to (n, 16) (the same number), without the norm when w cannot
        rise (w >= 1: the target is at most 1)."""
        if self._inv_sigma == 0.0 or w >= 1.0:
            return 0.0
        squares = np.einsum("ij,ij->i", rel, rel).tolist()  # (np.vecdot needs numpy >= 2)
        largest = max(squares) if math.isfinite(sum(squares)) else math.nan  # a NaN or inf propagates, as in numpy
        target = 1.0 / (1.0 + math.sqrt(largest) * self._inv_sigma)
        return self._rise * (target - w) if target > w else 0.0

    @staticmethod
    def _parameters(u: np.ndarray) -> np.ndarray:
        """(10 n,) standard parameters of the factors (n, 4, 4)."""
        return ((u @ u.transpose(0, 2, 1)).reshape(-1, 16) @ _MAPS["to_pi"]).reshape(-1)

    def _flow(self, u: np.ndarray, covector: np.ndarray, w: float, extra: np.ndarray | None = None) -> np.ndarray:
        """(10 n + 1,) the state's rate: log-Cholesky rates under `covector` (10 n,) at gamma w (plus `extra`
        relative rates S, (n, 4, 4), untouched by the trust factor), then w'."""
        out = np.empty(self._n + 1)
        w = min(max(w, 0.0), 1.0)  # the integrator overshoots the rise of w (see the module docstring)
        g = (covector.reshape(-1, 10) @ _MAPS["dual"]).reshape(-1, 4, 4)
        rel = self.gamma * (u.transpose(0, 2, 1) @ g @ u)  # relative rates at full trust
        out[:-1] = flow_of_factors(u, w * rel if extra is None else w * rel + extra).reshape(-1)
        out[-1] = self._trust_rate(rel, w)
        return out

    def _trust_rate(self, rel: np.ndarray, w: float) -> float:
        """w' for the relative rates `rel` (n, 4, 4) at full trust: up toward 1 / (1 + |rel| / sigma) only."""
        if self._inv_sigma == 0.0:
            return 0.0
        target = 1.0 / (1.0 + math.sqrt(float((rel * rel).sum(axis=(1, 2)).max())) * self._inv_sigma)
        return self._rise * (target - w) if target > w else 0.0


@functools.cache
def _compiled_step():
    """The compiled kernel of output()'s step (:func:`._natural_kernel.natural_step`: compiled, or loaded from
    numba's disk cache, on this first call: the natural law's first step), None when numba does not import."""
    try:
        from ._natural_kernel import natural_step
    except ImportError:
        return None
    return natural_step()


def _rate(key: str, value, largest: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= largest:
        raise ConfigError(key, f"expected a positive number (at most {largest:g}), got {value!r}", value)
    return float(value)


def flow_of_factors(u: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(n, 10) log-Cholesky rates of factors `u` (n, 4, 4) for the relative rates s = gamma U^T G(y) U
    (n, 4, 4): the flow J' = gamma J G J = U s U^T carried to the factor exactly (U' = U X, X + X^T = s,
    X upper triangular).

    With U = e^alpha V (V_33 = 1): alpha' = X_33, and V' = V Z with Z = X - X_33 1, so d_i' = Z_ii and
    the off-diagonal parameters move as the entries of V Z."""
    m = _MAPS
    sv = s.reshape(-1, 16)
    vz = (u @ (sv @ m["z"]).reshape(-1, 4, 4)) / u[:, 3:4, 3:4]
    return np.concatenate([sv, vz.reshape(-1, 16)], axis=1) @ m["rates"]


_MAPS = _linear_maps()


class _StepMaps(NamedTuple):
    """The constant maps of :meth:`NaturalAdaptiveController.output`'s fused step (see :func:`_step_maps`)."""

    template: np.ndarray  # (n, 21) the step's per-body row, zero but for its constant 1
    lift: np.ndarray  # (21, 64 + p) the row to [G | V | V | V^T | V at flow_v]
    flow_rel: np.ndarray  # (p,) entries of rel (flattened) in the flow's bilinear form
    flow: np.ndarray  # (p, 10) the form's coefficients: theta' / w = (V[flow_v] * rel[flow_rel]) @ flow


def _step_maps(gamma: float, n: int) -> _StepMaps:
    """The fused step's maps for `n` bodies at rate `gamma`, built from :func:`_linear_maps`' (one source).

    A body's row is [c (10) | e^alpha, e^d1, e^d2, e^d3 | s12, s23, s13, t1, t2, t3 | 1]; V = U / e^alpha
    (V_33 = 1) is linear in its last ten entries, G(gamma c) in its first ten. The flow of factors is
    bilinear in (V, S): its linear part in S is V_33 S, so theta' = sum over pairs V_a S_b T[a, b]."""
    m = _MAPS
    to_v, flow_v, flow_rel, flow = _flow_form()
    transpose = np.arange(16).reshape(4, 4).T.reshape(-1)
    lift = np.zeros((21, 64 + flow_v.size))
    lift[:10, :16] = gamma * m["dual"]
    lift[11:, 16:32] = lift[11:, 32:48] = to_v
    lift[11:, 48:64] = to_v[:, transpose]
    lift[11:, 64:] = to_v[:, flow_v]
    template = np.zeros((n, 21))
    template[:, 20] = 1.0
    return _StepMaps(template, lift, flow_rel, flow)


@functools.cache
def _flow_form() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(10, 16) map of (e^d, off-diagonals, 1) to V, and flow_of_factors as a bilinear form in the entries
    of V and S: the pairs (flow_v, flow_rel) it couples and their (p, 10) coefficients."""
    m = _MAPS
    to_v = np.vstack([m["diag_u"], m["off_u"], m["e33"]])
    eye = np.eye(16)
    # T[a, b]: theta' for V = E_a, S = E_b (one entry each), from the maps flow_of_factors uses
    form = np.array([[np.concatenate([eye[b] * eye[a, 15], (eye[a].reshape(4, 4) @ (eye[b] @ m["z"]).reshape(4, 4))
                                      .reshape(16)]) @ m["rates"] for b in range(16)] for a in range(16)])
    flow_v, flow_rel = np.nonzero(np.abs(form).sum(axis=2) * (np.abs(to_v).sum(axis=0) > 0)[:, None])
    return to_v, flow_v, flow_rel, form[flow_v, flow_rel]
