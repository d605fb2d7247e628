"""The controller interface: measured state and reference in, torque out.

A controller is a pure function of the measured state, the reference and its own
internal state (the parameter estimate of the adaptive law; empty for the
others). The simulator owns and integrates the internal state, so continuous-time
control (the default, as in the paper) and sampled control share one law:

    tau, state_dot = controller.output(q, v, qd, qd_dot, qd_ddot, state)

Controllers see only what a real controller would: measurements, the plan, and
the model they were built with. They never import the simulator.

``linearize()`` returns the torque and state derivative with their dominant linear
dependence on (q, v, state), a :class:`LinearPart`: the simulator's IMEX integrator
treats exactly this part implicitly, because it is what makes the closed loop stiff,
and the sampled-control stability check uses it. A law decoupled by digit gets it by
finite differences (set ``self._groups``); a linear law may instead give its gains
in ``feedback_gains()``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from .._arrays import numbers, vector
from ..errors import ConfigError, InputError

__all__ = ["DEFAULT_LAMBDA", "DEFAULT_KD", "DEFAULT_GAMMA_INV", "MAX_GAIN", "Controller", "Gains", "LinearPart",
           "check_gain", "tracking_errors", "digit_groups", "torque_jacobians"]


# The default gains, the one place they are written (docs/model.md, Gains): Lambda (1/s) and K_D (N m s/rad) as
# the paper's reproduction; Gamma^-1 the faster adaptation that keeps every joint below 1 degree after
# 1 s with the plant's masses from x0.5 to x2 (the slower 1e-3 leaves 1.06 degrees at x2).
DEFAULT_LAMBDA = 10.0
DEFAULT_KD = 0.01
DEFAULT_GAMMA_INV = 3e-3
MAX_GAIN = 1e6
"""Largest entry of any gain in its own units (Lambda 1/s, K_D N m s/rad, Gamma^-1, Kp, Kv), where the
defaults are 10, 0.01 and 3e-3: a million puts a closed-loop pole at microseconds (no actuator follows),
and beyond it products in the law (Lambda e, K_D r, Lambda M_hat) head for overflow."""


def check_gain(key: str, value, *, matrix: bool = False) -> np.ndarray:
    """`value` (a number, a list, or with `matrix` a nested list) as a float array of gain entries.

    Entries must be finite and at most :data:`MAX_GAIN` in magnitude, and positive (a matrix gain's
    entries may have either sign: its definiteness is checked where its size is known).

    Raises:
        ConfigError: Named by `key`: text, booleans, non-finite, non-positive or too large entries.
    """
    a = numbers(key, value, ConfigError)
    if a.ndim > (2 if matrix else 1):
        raise ConfigError(key, f"expected a number or a list of numbers, got shape {a.shape}", value)
    if not np.all(np.isfinite(a)) or (a.ndim < 2 and np.any(a <= 0)):
        raise ConfigError(key, f"expected positive finite numbers, got {a.tolist()}", value)
    if np.any(np.abs(a) > MAX_GAIN):
        raise ConfigError(key, f"{np.abs(a).max():g} is above the largest gain {MAX_GAIN:g} (the defaults: Lambda "
                          f"{DEFAULT_LAMBDA:g}, KD {DEFAULT_KD:g}, Gamma_inv {DEFAULT_GAMMA_INV:g})", value)
    return a


def _check_count(name: str, n, minimum: int = 1) -> None:
    """An integer argument (a number of joints or parameters) of at least `minimum`."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < minimum:
        raise InputError(name, f"expected an integer >= {minimum}, got {n!r}", n)


def _positive(key: str, value, n: int) -> np.ndarray:
    """A scalar or (n,) sequence of positive gains (see :func:`check_gain`) as an (n,) array."""
    a = check_gain(key, value)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ConfigError(key, f"expected a number or {n} numbers, got shape {a.shape}", value)
    return a


def _gamma(value, n: int) -> np.ndarray:
    """Gamma^-1 as an (n,) positive diagonal or an (n, n) symmetric positive semi-definite matrix."""
    a = check_gain("gains.Gamma_inv", value, matrix=True)
    if a.ndim < 2:
        return _positive("gains.Gamma_inv", value, n)
    if a.shape != (n, n):
        raise ConfigError("gains.Gamma_inv", f"expected a number, {n} numbers or an ({n}, {n}) matrix", a.shape)
    scale = max(float(np.abs(a).max()), 1e-300)
    if np.abs(a - a.T).max() > 1e-12 * scale or np.linalg.eigvalsh(0.5 * (a + a.T))[0] < -1e-12 * scale:
        raise ConfigError("gains.Gamma_inv", "a matrix gain must be symmetric positive semi-definite", a.shape)
    return 0.5 * (a + a.T)


@dataclass(frozen=True)
class Gains:
    """Gains of the adaptive law, eqs. 34-39 (defaults: docs/model.md, Gains).

    Attributes:
        Lambda: (nv,) diagonal of Lambda, 1/s (filtered error r = e_dot + Lambda e).
        KD: (nv,) diagonal of K_D, N m s/rad.
        Gamma_inv: (n_parameters,) diagonal of Gamma^-1, the adaptation rate in
            dpi_hat/dt = Gamma^-1 Y^T r (units: parameter unit squared per N m rad), or a
            full symmetric positive semi-definite (n_parameters, n_parameters) matrix
            (e.g. a gain mapped from another parameterisation).

    Use :meth:`create` to broadcast scalars and check values.
    """

    Lambda: np.ndarray
    KD: np.ndarray
    Gamma_inv: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def create(cls, nv: int, n_parameters: int, *, Lambda=DEFAULT_LAMBDA, KD=DEFAULT_KD,
               Gamma_inv=DEFAULT_GAMMA_INV) -> "Gains":
        """Gains from scalars or per-joint / per-parameter sequences (see :func:`check_gain`).

        Raises:
            InputError: `nv` or `n_parameters` is not an integer (>= 1, >= 0).
            ConfigError: A gain of the wrong length, not positive or above :data:`MAX_GAIN`.
        """
        _check_count("nv", nv)
        _check_count("n_parameters", n_parameters, 0)
        gamma = _gamma(Gamma_inv, n_parameters) if n_parameters else np.zeros(0)
        return cls(_positive("gains.Lambda", Lambda, nv), _positive("gains.KD", KD, nv), gamma)


def tracking_errors(q, v, qd, qd_dot, qd_ddot, Lambda):
    """Tracking error e = qd - q, its rate, filtered error r = e_dot + Lambda e, and the
    reference velocity and acceleration qr_dot = qd_dot + Lambda e, qr_ddot = qd_ddot + Lambda e_dot.

    All arrays (nv,); rad, rad/s, rad/s^2.
    """
    e = qd - q
    e_dot = qd_dot - v
    return e, e_dot, e_dot + Lambda * e, qd_dot + Lambda * e, qd_ddot + Lambda * e_dot


@dataclass(frozen=True)
class LinearPart:
    """The stiff, linear part of a law at one state: tau ~ Tq q + Tv v + Ts s,  s_dot ~ Sq q + Sv v.

    Attributes:
        Tq, Tv: (nv, nv), N m/rad and N m s/rad (``None`` when not computed, see
            ``Controller.linearize``). Ts: (nv, ns). Sq, Sv: (ns, nv).
    """

    Tq: np.ndarray | None
    Tv: np.ndarray | None
    Ts: np.ndarray
    Sq: np.ndarray
    Sv: np.ndarray


def digit_groups(digits: dict[str, tuple[int, ...]], nv: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Column groups for digit-parallel finite differences of a law decoupled across digits.

    Group j holds the j-th joint of every digit: perturbing them together and
    reading each digit's own rows gives column j of every digit's block at once
    (a fixed-base tree's digits are dynamically decoupled, and prosthand's laws
    have diagonal gains and per-digit regressors). Returns (columns, mask) pairs,
    mask (nv, nv) with mask[i, k] = 1 where joint k is in the group and in i's digit.
    """
    digit_of = np.empty(nv, dtype=int)
    for d, idx in enumerate(digits.values()):
        digit_of[list(idx)] = d
    groups = []
    for j in range(max(len(idx) for idx in digits.values())):
        cols = np.array([idx[j] for idx in digits.values() if len(idx) > j])
        mask = np.zeros((nv, nv))
        for k in cols:
            mask[digit_of == digit_of[k], k] = 1.0
        groups.append((cols, mask))
    return groups


def torque_jacobians(torque, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                     groups: list[tuple[np.ndarray, np.ndarray]], *,
                     positions: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
    """(d tau/d q, d tau/d v), each (nv, nv), by digit-parallel forward differences of ``torque(q, v)``;
    d tau/d q is ``None`` (and not computed) when `positions` is false."""
    jv = np.zeros((q.size, q.size))
    jq = np.zeros((q.size, q.size)) if positions else None
    for x, jacobian, shifted in ((v, jv, lambda dx: torque(q, v + dx)), (q, jq, lambda dx: torque(q + dx, v))):
        if jacobian is None:
            continue
        for cols, mask in groups:
            eps = 1e-7 * np.maximum(1.0, np.abs(x[cols]))
            dx, step = np.zeros_like(x), np.ones_like(x)
            dx[cols], step[cols] = eps, eps
            jacobian += mask * ((shifted(dx) - tau)[:, None] / step[None, :])
    return jq, jv


class Controller(ABC):
    """A joint-torque control law (see the module docstring).

    Attributes:
        name: Short name used in results ("adaptive", "computed-torque", "pd").
        nv: Number of joints.
        state_names: Names of the internal state's entries (empty when stateless).
    """

    name: str = "controller"
    nv: int
    state_names: list[str]

    def initial_state(self) -> np.ndarray:
        """The internal state at t0 (empty for stateless laws)."""
        return np.zeros(0)

    @abstractmethod
    def output(self, q: np.ndarray, v: np.ndarray, qd: np.ndarray, qd_dot: np.ndarray,
               qd_ddot: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque (nv,) N m and internal-state derivative for measured ``q`` (rad), ``v`` (rad/s)
        and reference ``qd, qd_dot, qd_ddot`` (rad, rad/s, rad/s^2). No argument checks (hot path)."""

    def feedback_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(Kq, Kv), each (nv, nv): the law's linear feedback tau = -Kq q - Kv v + (rest).

        Only :meth:`linearize`'s fallback for laws without digit groups uses it."""
        raise NotImplementedError(f"{type(self).__name__} declares neither digit groups (self._groups) for "
                                  "finite differences nor feedback_gains(); linearize() needs one of them")

    def linearize(self, q: np.ndarray, v: np.ndarray, qd: np.ndarray, qd_dot: np.ndarray,
                  qd_ddot: np.ndarray, state: np.ndarray, *,
                  torque_jacobian: bool | str = True) -> tuple[np.ndarray, np.ndarray, LinearPart]:
        """:meth:`output` and the law's :class:`LinearPart` at this state.

        Default: d tau/d(q, v) by digit-parallel finite differences of :meth:`output` when
        the law declares its digit groups (``self._groups``, see :func:`digit_groups`),
        else the feedback gains; no internal-state coupling. With
        ``torque_jacobian=False`` Tq and Tv are ``None`` (the caller keeps its previous
        ones: they are the costly part); with ``"velocity"`` only Tq is ``None`` (half the
        cost: the stiff feedback is in Tv)."""
        tau, s_dot = self.output(q, v, qd, qd_dot, qd_ddot, state)
        Tq = Tv = None
        if torque_jacobian:
            groups = getattr(self, "_groups", None)
            if groups is not None:
                Tq, Tv = torque_jacobians(lambda q_, v_: self.output(q_, v_, qd, qd_dot, qd_ddot, state)[0],
                                          q, v, tau, groups, positions=torque_jacobian != "velocity")
            else:
                Kq, Kv = self.feedback_gains()
                Tq, Tv = (None if torque_jacobian == "velocity" else -Kq), -Kv
        ns = state.size
        return tau, s_dot, LinearPart(Tq, Tv, np.zeros((self.nv, ns)), np.zeros((ns, self.nv)), np.zeros((ns, self.nv)))

    def __call__(self, q, v, qd, qd_dot, qd_ddot, state=None) -> np.ndarray:
        """Checked single evaluation: the torque (nv,) N m."""
        n = self.nv
        args = [vector(name, x, n) for name, x in
                (("q", q), ("v", v), ("qd", qd), ("qd_dot", qd_dot), ("qd_ddot", qd_ddot))]
        state = self.initial_state() if state is None else vector("state", state, len(self.state_names))
        return self.output(*args, state)[0]
