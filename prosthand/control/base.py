"""The controller interface: time, measured state and reference in, torque out.

The contract
------------
A control law subclasses :class:`Controller`, sets ``name``, ``nv`` and, for a law with internal
state, ``state_names`` and :meth:`Controller.initial_state` (the defaults: none), and implements one
method::

    tau, state_dot = controller.output(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state)

- ``t``: time, s, on the plan's time axis (a float; the laws shipped here ignore it, a gain
  schedule or a time-varying law uses it).
- ``q``, ``v``: (nv,) measured joint angles, rad, and speeds, rad/s (with the plant's
  measurement noise, if any). ``q_desired``, ``q_dot_desired``, ``q_ddot_desired``: (nv,) the
  reference at ``t``, rad, rad/s, rad/s^2. ``state``: (ns,) the law's internal state
  (``ns = len(state_names)``; for the adaptive law the parameter estimate), starting at
  :meth:`Controller.initial_state`.
- Returns ``tau``, (nv,) float, the commanded joint torque, N m (N for a prismatic joint), and
  ``state_dot``, (ns,) float, the time derivative of the internal state (its units per second).
  The inputs must not be modified (the simulator reuses them); no argument checks (hot path).
- ``output()`` must be a pure function of its arguments: the integrators call it at trial times
  and states (stages, rejected steps, finite differences), not only along the accepted
  trajectory, so anything the law remembers belongs in ``state`` (with its derivative).

The simulator owns and integrates the internal state, so continuous-time control (the
default, as in the paper) and sampled control share one law: continuous control integrates
``d[q, v, state]/dt = [v, M(q)^-1 (tau - C v - g), state_dot]`` (tau saturated at the URDF's
effort with ``torque_limit``, plus the plant's disturbance); sampled control holds ``tau``
over a control period (zero-order hold) and steps the state by forward Euler,
``state += period * state_dot``. Controllers see only what a real controller would:
measurements, the plan, and the model they were built with. They never import the simulator.

``linearize(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state, *, torque_jacobian=True)``
returns ``(tau, state_dot, LinearPart)``: the output and its dominant linear dependence on
(q, v, state), tau ~ Tq q + Tv v + Ts state, state_dot ~ Sq q + Sv v (:class:`LinearPart`:
Tq, Tv (nv, nv), N m/rad and N m s/rad; Ts (nv, ns); Sq, Sv (ns, nv)). The simulator's IMEX
integrator treats exactly this part implicitly, because it is what makes the closed loop stiff,
and the sampled-control stability check uses Tq and Tv. It does not change the solution (the
split is exact whatever the matrices are), only how large the steps can be. Every law has it
by default: finite differences of ``output()`` in every column of q and v (2 nv evaluations),
or digit-parallel differences when the law sets ``self._groups`` (see :func:`digit_groups`:
a law decoupled by digit, as the shipped ones), or ``-feedback_gains()`` when the law is
linear and overrides :meth:`Controller.feedback_gains`; no state coupling (Ts, Sq, Sv zero),
which a stateful stiff law should override.

``jacobian(...)``, the same arguments, returns the full Jacobian of ``(tau, state_dot)`` in
(q, v, state) as a :class:`LinearPart` with ``Ss`` (central differences by default):
:class:`prosthand.simulation.ClosedLoop` uses it for the closed loop's Jacobian.

A law written for the old interface, ``output(q, v, qd, qd_dot, qd_ddot, state)`` without
``t`` (and the same ``linearize``), still works for one release: the signature is read once
when the class is defined (its own methods, or a mixin's), one :class:`DeprecationWarning` per
method says so, pointing at the class statement, and ``t`` is dropped for it (a call with the
old six arguments, as an old subclass's ``super().output(q, v, ...)``, is passed on as it is).
Read as the new signature: a first parameter named ``t`` or ``time``, ``*args``, anything that
is not a plain function, staticmethod or classmethod. An old law's calls to a new parent's
method (prosthand's own laws) must pass ``t`` too: the warning says so.
"""

from __future__ import annotations

import functools
import inspect
import warnings
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .._arrays import numbers, vector
from .._deprecation import renamed_keywords
from ..errors import ConfigError, InputError

__all__ = ["DEFAULT_LAMBDA", "DEFAULT_KD", "DEFAULT_GAMMA_INV", "MAX_GAIN", "Controller", "Gains", "LinearPart",
           "check_gain", "tracking_errors", "digit_groups", "torque_jacobians", "central_differences",
           "checked_initial_state"]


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


@renamed_keywords()
def tracking_errors(q, v, q_desired, q_dot_desired, q_ddot_desired, Lambda):
    """Tracking error e = q_desired - q, its rate, filtered error r = e_dot + Lambda e, and the reference
    velocity and acceleration qr_dot = q_dot_desired + Lambda e, qr_ddot = q_ddot_desired + Lambda e_dot.

    All arrays (nv,); rad, rad/s, rad/s^2 (``Lambda`` (nv,) or scalar, 1/s). The old keywords ``qd``,
    ``qd_dot``, ``qd_ddot`` are accepted with a DeprecationWarning (for one release).
    """
    e = q_desired - q
    e_dot = q_dot_desired - v
    return e, e_dot, e_dot + Lambda * e, q_dot_desired + Lambda * e, q_ddot_desired + Lambda * e_dot


@dataclass(frozen=True)
class LinearPart:
    """The linear part of a law at one state: tau ~ Tq q + Tv v + Ts s,  s_dot ~ Sq q + Sv v (+ Ss s).

    Attributes:
        Tq, Tv: (nv, nv), N m/rad and N m s/rad (``None`` when not computed, see
            ``Controller.linearize``). Ts: (nv, ns). Sq, Sv: (ns, nv).
        Ss: (ns, ns), the state's own coupling: set by ``Controller.jacobian`` (the full Jacobian),
            ``None`` from ``linearize`` (the integrator's stiff part has none).
    """

    Tq: np.ndarray | None
    Tv: np.ndarray | None
    Ts: np.ndarray
    Sq: np.ndarray
    Sv: np.ndarray
    Ss: np.ndarray | None = None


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


_OLD_ARGS = ("q", "v", "qd", "qd_dot", "qd_ddot", "state")
"""The arguments of ``output`` and ``linearize`` before ``t`` came first (the release before this one)."""
_ADAPTED = ("output", "linearize")  # the methods that had the old signature (jacobian() is new)


def _function_and_skip(attribute) -> tuple[object, int] | None:
    """(the function, the leading parameters it binds: 1 for self/cls, 0 for a staticmethod), or None."""
    if isinstance(attribute, staticmethod):
        return attribute.__func__, 0
    if isinstance(attribute, classmethod):
        return attribute.__func__, 1
    if inspect.isfunction(attribute):
        return attribute, 1
    return None  # a partialmethod, a callable object, ...: not read (taken as written for t first)


def _is_old_signature(attribute) -> bool:
    """Whether `attribute` (a class's ``output`` or ``linearize``) is written without ``t``: six positional
    parameters after self, or six required ones of which the first is ``q`` (``linearize(..., state,
    torque_jacobian=True)``). ``*args``, a first parameter named ``t`` or ``time``, and what cannot be read
    are the new signature."""
    found = _function_and_skip(attribute)
    if found is None or getattr(found[0], "_prosthand_old_signature", False):
        return False
    function, skip = found
    try:
        params = list(inspect.signature(function).parameters.values())[skip:]
    except (TypeError, ValueError):
        return False
    if any(p.kind is p.VAR_POSITIONAL for p in params):
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if not positional or positional[0].name in ("t", "time"):
        return False
    required = [p for p in positional if p.default is p.empty]
    return len(positional) == len(_OLD_ARGS) or (len(required) == len(_OLD_ARGS) and positional[0].name == "q")


def _without_time(cls: type, name: str, attribute, owner: type, parent_is_new: bool):
    """`attribute` (found on `owner`, `cls` or a mixin), written without t, as a method taking t first,
    after a DeprecationWarning naming `cls`. A call with the old six arguments (``super().output(q, v,
    ...)`` from an old-style subclass) is passed on as it is."""
    where = f"{cls.__module__}.{cls.__qualname__}.{name}({', '.join(_OLD_ARGS)})"
    if owner is not cls:
        where += f", inherited from {owner.__module__}.{owner.__qualname__},"
    note = ""
    if parent_is_new:
        note = (f"; its calls to the parent's {name}() (super().{name}(...)) must then pass t first too, as "
                f"prosthand's own laws take it")
    keyword = ", *, torque_jacobian=True" if name == "linearize" else ""
    warnings.warn(f"{where} has the old signature without the time: write {name}(self, t, q, v, q_desired, "
                  f"q_dot_desired, q_ddot_desired, state{keyword}) (t in s){note}. The old one is accepted until "
                  "the next release, with t dropped", DeprecationWarning, stacklevel=4)
    function, _ = _function_and_skip(attribute)
    old = len(_OLD_ARGS)

    @functools.wraps(function)
    def method(self, *args, **kwargs):
        call = attribute.__get__(self, type(self))  # bound as written (method, staticmethod, classmethod)
        if len(args) == old + 1:
            return call(*args[1:], **kwargs)  # (t, q, v, ...): the new call, t dropped
        return call(*args, **kwargs)  # the old call (q, v, ...), e.g. from an old subclass's super()

    method._prosthand_old_signature = True
    return method


def _defining_class(cls: type, name: str) -> type | None:
    """The class of `cls`'s MRO whose own namespace defines `name` (None: nowhere)."""
    return next((klass for klass in cls.__mro__ if name in klass.__dict__), None)


@functools.lru_cache(maxsize=64)
def _every_column(nv: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Finite-difference groups of one column each (a law with no digit structure declared)."""
    return digit_groups({"all": tuple(range(nv))}, nv)


class Controller(ABC):
    """A joint-torque control law (the contract: see the module docstring).

    Subclass it and implement :meth:`output`; :meth:`linearize` and :meth:`jacobian` have defaults
    by finite differences for any law.

    Attributes:
        name: Short name used in results ("adaptive", "computed-torque", "pd").
        nv: Number of joints.
        state_names: Names of the internal state's entries (empty when stateless).
    """

    name: str = "controller"
    nv: int
    state_names: Sequence[str] = ()

    def __init_subclass__(cls, **kwargs) -> None:
        """Read `output` and `linearize`'s signatures once per class: an old one (no t) is adapted, with one
        DeprecationWarning per method (pointing at the class statement). Methods the class inherits from
        another Controller were read with that class; those from a mixin that is no Controller are read here."""
        super().__init_subclass__(**kwargs)
        for name in _ADAPTED:
            owner = _defining_class(cls, name)
            if owner is None or (owner is not cls and issubclass(owner, Controller)):
                continue
            attribute = owner.__dict__[name]
            if _is_old_signature(attribute):
                parent = next((k for k in cls.__mro__[1:] if name in k.__dict__), None) if owner is cls else None
                parent_is_new = parent is not None and parent is not Controller and issubclass(parent, Controller) \
                    and not getattr(parent.__dict__[name], "_prosthand_old_signature", False)
                setattr(cls, name, _without_time(cls, name, attribute, owner, parent_is_new))

    def initial_state(self) -> np.ndarray:
        """The internal state at t0, (ns,) (empty for stateless laws)."""
        return np.zeros(0)

    @abstractmethod
    def output(self, t: float, q: np.ndarray, v: np.ndarray, q_desired: np.ndarray, q_dot_desired: np.ndarray,
               q_ddot_desired: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque (nv,) N m and internal-state derivative (ns,) at time ``t`` (s) for measured ``q`` (rad),
        ``v`` (rad/s) and the reference ``q_desired, q_dot_desired, q_ddot_desired`` (rad, rad/s, rad/s^2),
        each (nv,), and the internal ``state`` (ns,). No argument checks (hot path); inputs not modified."""

    def feedback_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(Kq, Kv), each (nv, nv): a linear law's feedback tau = -Kq q - Kv v + (rest), N m/rad, N m s/rad.

        Optional: when a law overrides it (and sets no digit groups), :meth:`linearize` uses
        Tq = -Kq, Tv = -Kv instead of finite differences."""
        raise NotImplementedError(f"{type(self).__name__} gives no feedback gains (linearize() uses finite "
                                  "differences of output() instead)")

    def _difference_groups(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The law's digit groups (``self._groups``), else every column on its own."""
        groups = getattr(self, "_groups", None)
        return _every_column(int(self.nv)) if groups is None else groups

    def linearize(self, t: float, q: np.ndarray, v: np.ndarray, q_desired: np.ndarray, q_dot_desired: np.ndarray,
                  q_ddot_desired: np.ndarray, state: np.ndarray, *,
                  torque_jacobian: bool | str = True) -> tuple[np.ndarray, np.ndarray, LinearPart]:
        """:meth:`output` and the law's stiff :class:`LinearPart` at this state (the arguments of :meth:`output`).

        Default: d tau/d(q, v) by forward differences of :meth:`output`, digit-parallel when the law
        declares its digit groups (``self._groups``, see :func:`digit_groups`), else column by column
        (2 nv evaluations) unless the law overrides :meth:`feedback_gains` (then -Kq, -Kv); no
        internal-state coupling (Ts, Sq, Sv zero). With ``torque_jacobian=False`` Tq and Tv are
        ``None`` (the caller keeps its previous ones: they are the costly part); with ``"velocity"``
        only Tq is ``None`` (half the cost: the stiff feedback is in Tv)."""
        tau, s_dot = self.output(t, q, v, q_desired, q_dot_desired, q_ddot_desired, state)
        Tq = Tv = None
        if torque_jacobian:
            if getattr(self, "_groups", None) is None and type(self).feedback_gains is not Controller.feedback_gains:
                Kq, Kv = self.feedback_gains()
                Tq, Tv = (None if torque_jacobian == "velocity" else -Kq), -Kv
            else:
                Tq, Tv = torque_jacobians(
                    lambda q_, v_: self.output(t, q_, v_, q_desired, q_dot_desired, q_ddot_desired, state)[0],
                    q, v, tau, self._difference_groups(), positions=torque_jacobian != "velocity")
        ns = state.size
        return tau, s_dot, LinearPart(Tq, Tv, np.zeros((self.nv, ns)), np.zeros((ns, self.nv)), np.zeros((ns, self.nv)))

    def jacobian(self, t: float, q: np.ndarray, v: np.ndarray, q_desired: np.ndarray, q_dot_desired: np.ndarray,
                 q_ddot_desired: np.ndarray, state: np.ndarray) -> LinearPart:
        """The full Jacobian of ``output()``'s (tau, state_dot) in (q, v, state), with ``Ss`` set.

        Default: central differences of :meth:`output` in every column of q, v and state
        (2 (2 nv + ns) evaluations; steps 6e-6 max(1, |x|), relative error ~1e-10 for a smooth law).
        Used by :class:`prosthand.simulation.ClosedLoop` (not by the IMEX integrator)."""
        def law(x):
            return np.concatenate(self.output(t, x[:nv], x[nv:2 * nv], q_desired, q_dot_desired, q_ddot_desired,
                                              x[2 * nv:]))

        nv = self.nv
        d = central_differences(law, np.concatenate([q, v, state]))
        return _split_jacobian(d, nv)

    @renamed_keywords()
    def __call__(self, q, v, q_desired, q_dot_desired, q_ddot_desired, state=None, *, t: float = 0.0) -> np.ndarray:
        """Checked single evaluation: the torque (nv,) N m (``state`` default :meth:`initial_state`, ``t`` in s).

        The old keywords ``qd``, ``qd_dot``, ``qd_ddot`` are accepted with a DeprecationWarning (one release)."""
        n = self.nv
        args = [vector(name, x, n) for name, x in (("q", q), ("v", v), ("q_desired", q_desired),
                                                   ("q_dot_desired", q_dot_desired),
                                                   ("q_ddot_desired", q_ddot_desired))]
        state = self.initial_state() if state is None else vector("state", state, len(self.state_names))
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) or not np.isfinite(t):
            raise InputError("t", f"expected a finite time in s, got {t!r}", t)
        return self.output(float(t), *args, state)[0]


def checked_initial_state(controller: Controller) -> np.ndarray:
    """``controller.initial_state()`` as a finite (ns,) float array, ns = len(controller.state_names).

    Raises:
        InputError: Named "controller": not a finite 1-D array, or not one entry per ``state_names``
            (a law with internal state names it, so that results, CSV columns and plots can).
    """
    try:
        state = np.asarray(controller.initial_state(), dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError("controller", f"{type(controller).__name__}.initial_state() is not an array of numbers "
                         f"({exc})") from None
    names = len(controller.state_names)
    if state.ndim != 1 or state.size != names or not np.isfinite(state).all():
        raise InputError("controller", f"{type(controller).__name__}.initial_state() gives shape {state.shape} "
                         f"for {names} state_names: expected ({names},) finite numbers (set state_names to one "
                         "name per entry of the internal state)")
    return state


def central_differences(function, x: np.ndarray, scale: float = 6e-6) -> np.ndarray:
    """d function / d x, (m, n), by central differences of ``function`` ((n,) -> (m,)) in every column of x,
    with steps ``scale * max(1, |x_k|)`` (2 n evaluations)."""
    columns = []
    for k in range(x.size):
        step = scale * max(1.0, abs(float(x[k])))
        up, down = x.copy(), x.copy()
        up[k] += step
        down[k] -= step
        columns.append((function(up) - function(down)) / (up[k] - down[k]))
    return np.column_stack(columns) if columns else np.zeros((0, 0))


def _split_jacobian(d: np.ndarray, nv: int) -> LinearPart:
    """A (nv + ns, 2 nv + ns) Jacobian of (tau, state_dot) in (q, v, state) as a full LinearPart."""
    return LinearPart(Tq=d[:nv, :nv], Tv=d[:nv, nv:2 * nv], Ts=d[:nv, 2 * nv:], Sq=d[nv:, :nv],
                      Sv=d[nv:, nv:2 * nv], Ss=d[nv:, 2 * nv:])
