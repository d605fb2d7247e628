r"""Trajectory planning, eqs. (1)-(7): cubic plans, joint references, limit reports, the paper's scenario.

A cubic p(t) = w0 + w1 t + w2 t^2 + w3 t^3 through given positions and velocities
at t0 and tf solves T Omega = Phi (eqs. 4-7)::

    [[1, t0, t0^2,   t0^3 ],            [w0]     [p0 ]
     [0, 1,  2 t0,   3 t0^2],     *     [w1]  =  [p0']
     [1, tf, tf^2,   tf^3 ],            [w2]     [pf ]
     [0, 1,  2 tf,   3 tf^2]]           [w3]     [pf']

:func:`cubic` solves it for many coordinates at once. (It is solved, and
evaluated, in the normalised time s = (t - t0)/(tf - t0), where T is well
conditioned for any t0; :attr:`Cubic.omega` gives the paper's coefficients in t.)

Joint references. :func:`paper_plan` plans each digit's tip (X, Y) (and phi for
3-link fingers) with cubics in the digit's plane, and turns them into joint
references by inverse kinematics and differential kinematics (docs/model.md, Kinematics and planning)::

    qd = IK(xd),   qd' = J^-1 xd',   qd'' = J^-1 (xd'' - J' qd').

:class:`JointCubicPlan` is a joint-space cubic for any URDF. Both are
:class:`JointPlan`\ s: ``sample(t)`` is vectorised over times, and
``limit_report(hand)`` lists the joint-limit violations along the plan (joint,
time interval, worst excess), never clamping anything.

``paper_plan(hand, scenario, ik="numerical")`` solves the same cubics by Pinocchio IK, and
``limits="respect"`` moves end points that leave the joint limits inside (both in
:mod:`prosthand.fingertips`, which also plans fingertip cubics for any hand).

The paper's scenario (Table 1, signs restored) is :data:`PAPER`;
:meth:`PaperScenario.from_dict` builds one from a plain dict such as the
``[plan]`` table of a TOML configuration::

    [plan]
    t0 = 0.0                      # s (default 0)
    tf = 20.0                     # s (default 20)
    [plan.index]                  # one table per digit; keys left out keep PAPER's value
    start = [0.065, 0.080]        # tip (X, Y) at t0 in the digit's plane, m
    end = [0.010, 0.060]          # tip (X, Y) at tf, m
    phi_start_deg = 75.0          # tip orientation at t0 (3-link digits), deg; or phi_start in rad
    phi_end_deg = 160.0           # at tf; or phi_end in rad
    elbow = "down"                # "up" (beta <= 0) or "down" (beta >= 0); default: up for 2 links, down for 3
    start_velocity = [0, 0, 0]    # task velocity at t0: X', Y' (m/s)[, phi' (rad/s)]; default zeros
    end_velocity = [0, 0, 0]      # at tf
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from . import kinematics as kin
from ._arrays import vector
from ._reading import expect_type
from .dynamics.chain import planar_chains
from .errors import ConfigError, InputError, WorkspaceError
from .model import Hand

__all__ = ["Cubic", "cubic", "DigitTarget", "PaperScenario", "PAPER", "MAX_TIME", "MIN_SPAN", "LimitViolation",
           "JointPlan", "TaskSpacePlan", "JointCubicPlan", "paper_plan"]

_LIMIT_TOL = 1e-12  # rad: excursions beyond a limit smaller than this are round-off, not violations
_SINGULAR = 1e-6  # |sin beta| below this on a plan: the task Jacobian is (nearly) singular

MAX_TIME = 1e5
"""Largest |t0|, |tf| and tf - t0 of a plan, s (about 28 hours; the simulator's longest run too)."""
MIN_SPAN = 1e-6
"""Shortest tf - t0 of a plan, s: the accelerations divide by its square."""


def _times_problem(t0: float, tf: float) -> str | None:
    """What is wrong with the times (t0, tf) of a plan, or None."""
    if not (math.isfinite(t0) and math.isfinite(tf) and tf > t0):
        return f"expected finite times with t0 < tf, got t0={t0}, tf={tf}"
    if max(abs(t0), abs(tf)) > MAX_TIME or not MIN_SPAN <= tf - t0 <= MAX_TIME:
        return (f"t0={t0:g}, tf={tf:g} s: expected times within +-{MAX_TIME:g} s and a duration tf - t0 in "
                f"[{MIN_SPAN:g}, {MAX_TIME:g}] s")
    return None


# ------------------------------------------------------------------------------------------------
# Cubics
# ------------------------------------------------------------------------------------------------

def _t_matrix(t0: float, tf: float) -> np.ndarray:
    """T of eq. (5)."""
    return np.array([[1.0, t0, t0**2, t0**3], [0.0, 1.0, 2 * t0, 3 * t0**2],
                     [1.0, tf, tf**2, tf**3], [0.0, 1.0, 2 * tf, 3 * tf**2]])


@dataclass(frozen=True, eq=False)
class Cubic:
    """Cubics in time for m coordinates, from positions and velocities at t0 and tf.

    Attributes:
        t0, tf: Start and end times, s.
        p0, v0, pf, vf: (m,) positions and velocities at t0 and tf (units of the coordinate, per s).
        normalised: (4, m) coefficients in s = (t - t0) / (tf - t0).
    """

    t0: float
    tf: float
    p0: np.ndarray
    v0: np.ndarray
    pf: np.ndarray
    vf: np.ndarray
    normalised: np.ndarray = field(repr=False)

    @property
    def omega(self) -> np.ndarray:
        """(4, m) the paper's Omega = T^-1 Phi (eqs. 4-7): coefficients of 1, t, t^2, t^3."""
        phi = np.vstack([self.p0, self.v0, self.pf, self.vf])
        return np.linalg.solve(_t_matrix(self.t0, self.tf), phi)

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at times `t` (scalar or (N,)), each (N, m).

        Before t0 and after tf the end point is held with zero velocity and acceleration.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        span = self.tf - self.t0
        s = np.clip((t - self.t0) / span, 0.0, 1.0)[:, None]
        w0, w1, w2, w3 = self.normalised
        p = w0 + s * (w1 + s * (w2 + s * w3))
        v = (w1 + s * (2 * w2 + 3 * s * w3)) / span
        a = (2 * w2 + 6 * s * w3) / span**2
        before, after = (t <= self.t0)[:, None], (t >= self.tf)[:, None]
        p = np.where(before, self.p0, np.where(after, self.pf, p))  # the end points exactly
        outside = ((t < self.t0) | (t > self.tf))[:, None]
        return p, np.where(outside, 0.0, v), np.where(outside, 0.0, a)


def cubic(t0: float, tf: float, p0, v0, pf, vf) -> Cubic:
    """The cubics through (t0, p0, v0) and (tf, pf, vf), solved from T Omega = Phi (eqs. 4-7).

    Args:
        t0, tf: Times, s, with t0 < tf, both within +-MAX_TIME and tf - t0 in [MIN_SPAN, MAX_TIME].
        p0, v0, pf, vf: Scalars or (m,) arrays of positions and velocities (per s).

    Raises:
        InputError: Non-finite values, mismatched shapes, or times out of range or t0 >= tf.
    """
    try:
        t0, tf = float(t0), float(tf)
    except (TypeError, ValueError):
        raise InputError("tf", f"expected numbers for t0 and tf, got {t0!r} and {tf!r}", (t0, tf)) from None
    problem = _times_problem(t0, tf)
    if problem:
        raise InputError("tf", problem, (t0, tf))
    p0a = np.atleast_1d(np.asarray(p0, dtype=float))
    m = p0a.size
    p0a = vector("p0", p0a, m)
    v0a, pfa, vfa = (vector(name, np.atleast_1d(np.asarray(x, dtype=float)), m)
                     for name, x in (("v0", v0), ("pf", pf), ("vf", vf)))
    span = tf - t0
    phi = np.vstack([p0a, span * v0a, pfa, span * vfa])  # Phi in normalised time
    normalised = np.linalg.solve(_t_matrix(0.0, 1.0), phi)
    return Cubic(t0, tf, p0a, v0a, pfa, vfa, normalised)


# ------------------------------------------------------------------------------------------------
# The scenario
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class DigitTarget:
    """One digit's task-space plan (Table 1 row).

    Attributes:
        start, end: Tip (X, Y) in the digit's plane at t0 and tf, m.
        phi_start, phi_end: Tip orientation at t0 and tf, rad (3-link digits; None for 2-link).
        elbow: ``"up"`` or ``"down"`` (see :mod:`prosthand.kinematics`); None: the paper's choice for
            the chain's length (up for 2 links, down for 3).
        start_velocity, end_velocity: Task velocities (X', Y'[, phi']) at t0 and tf, m/s and rad/s.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    phi_start: float | None = None
    phi_end: float | None = None
    elbow: str | None = None
    start_velocity: tuple[float, ...] | None = None
    end_velocity: tuple[float, ...] | None = None

    @property
    def dimension(self) -> int:
        """2 (X, Y) or 3 (X, Y, phi)."""
        return 2 if self.phi_start is None else 3

    def task_start(self) -> np.ndarray:
        """(m,) the task-space start point."""
        return np.array(self.start + (() if self.phi_start is None else (self.phi_start,)), dtype=float)

    def task_end(self) -> np.ndarray:
        """(m,) the task-space end point."""
        return np.array(self.end + (() if self.phi_end is None else (self.phi_end,)), dtype=float)


_DIGIT_KEYS = ("start", "end", "phi_start", "phi_end", "phi_start_deg", "phi_end_deg", "elbow",
               "start_velocity", "end_velocity")


def _pair(key: str, value: Any) -> tuple[float, float]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, f"expected two numbers (m), got {value!r}", value) from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ConfigError(key, f"expected two finite numbers (m), got {value!r}", value)
    return float(a[0]), float(a[1])


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(key, f"expected a finite number, got {value!r}", value)
    return float(value)


def _digit_from_dict(prefix: str, table: Mapping[str, Any], base: DigitTarget | None) -> DigitTarget:
    if not isinstance(table, Mapping):
        raise ConfigError(prefix, f"expected a table of {', '.join(_DIGIT_KEYS)}, got {table!r}", table)
    unknown = sorted(set(table) - set(_DIGIT_KEYS))
    if unknown:
        raise ConfigError(f"{prefix}.{unknown[0]}", f"unknown key; expected one of {', '.join(_DIGIT_KEYS)}",
                          table[unknown[0]])
    values: dict[str, Any] = {} if base is None else dict(base.__dict__)
    for key in ("start", "end"):
        if key in table:
            values[key] = _pair(f"{prefix}.{key}", table[key])
        elif key not in values:
            raise ConfigError(f"{prefix}.{key}", "missing (tip (X, Y) in the digit's plane, m)")
    for key in ("phi_start", "phi_end"):
        if key in table and f"{key}_deg" in table:
            raise ConfigError(f"{prefix}.{key}", f"give {key} (rad) or {key}_deg, not both", table[key])
        if key in table:
            values[key] = _number(f"{prefix}.{key}", table[key])
        elif f"{key}_deg" in table:
            values[key] = math.radians(_number(f"{prefix}.{key}_deg", table[f"{key}_deg"]))
    if (values.get("phi_start") is None) != (values.get("phi_end") is None):
        raise ConfigError(f"{prefix}.phi_end", "give both phi_start and phi_end, or neither")
    if "elbow" in table:
        if table["elbow"] not in kin.ELBOWS:
            raise ConfigError(f"{prefix}.elbow", f"expected 'up' or 'down', got {table['elbow']!r}", table["elbow"])
        values["elbow"] = table["elbow"]
    m = 2 if values.get("phi_start") is None else 3
    for key in ("start_velocity", "end_velocity"):
        if key in table:
            try:
                a = np.asarray(table[key], dtype=float)
            except (TypeError, ValueError):
                a = np.array([np.nan])
            if a.shape != (m,) or not np.all(np.isfinite(a)):
                raise ConfigError(f"{prefix}.{key}", f"expected {m} finite numbers (m/s{', rad/s' if m == 3 else ''})",
                                  table[key])
            values[key] = tuple(float(x) for x in a)
        elif values.get(key) is not None and len(values[key]) != m:
            values[key] = None  # the base's velocity no longer fits the task dimension
    return DigitTarget(**values)


@dataclass(frozen=True)
class PaperScenario:
    """The task-space scenario: times and one :class:`DigitTarget` per digit.

    Attributes:
        t0, tf: Start and end of the motion, s (t0 < tf).
        digits: Digit name to its target (read-only mapping).
    """

    t0: float
    tf: float
    digits: Mapping[str, DigitTarget]

    def __post_init__(self) -> None:
        for key in ("t0", "tf"):
            _number(f"plan.{key}", getattr(self, key))
        problem = _times_problem(self.t0, self.tf)
        if problem:
            key = "plan.t0" if abs(self.t0) > MAX_TIME else "plan.tf"
            raise ConfigError(key, problem, getattr(self, key[5:]))
        if not isinstance(self.digits, Mapping) or not all(isinstance(d, DigitTarget) for d in self.digits.values()):
            raise ConfigError("plan", "expected digit names mapped to DigitTargets", self.digits)
        object.__setattr__(self, "digits", MappingProxyType(dict(self.digits)))

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], base: "PaperScenario | None" = None) -> "PaperScenario":
        """A scenario from a plain dict (the ``[plan]`` table; keys in the module docstring).

        Args:
            table: ``t0``, ``tf`` and one sub-table per digit; what is left out keeps `base`'s value.
            base: The scenario to override, default :data:`PAPER`.

        Raises:
            ConfigError: An unknown key or a bad value (named as ``plan.<digit>.<key>``).
        """
        base = PAPER if base is None else base
        if not isinstance(table, Mapping):
            raise ConfigError("plan", f"expected a table, got {table!r}", table)
        t0 = _number("plan.t0", table["t0"]) if "t0" in table else base.t0
        tf = _number("plan.tf", table["tf"]) if "tf" in table else base.tf
        digits = dict(base.digits)
        for key, value in table.items():
            if key in ("t0", "tf"):
                continue
            digits[key] = _digit_from_dict(f"plan.{key}", value, base.digits.get(key))
        return cls(t0, tf, digits)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a plain dict that :meth:`from_dict` reads back (angles in rad)."""
        out: dict[str, Any] = {"t0": self.t0, "tf": self.tf}
        for name, d in self.digits.items():
            out[name] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.__dict__.items() if v is not None}
        return out


_FINGER = dict(phi_start=math.radians(75.0), phi_end=math.radians(160.0), elbow="down")
PAPER = PaperScenario(t0=0.0, tf=20.0, digits={
    "thumb": DigitTarget(start=(0.035, 0.060), end=(0.0495, 0.060), elbow="up"),
    "index": DigitTarget(start=(0.065, 0.080), end=(0.010, 0.060), **_FINGER),
    "middle": DigitTarget(start=(0.065, 0.080), end=(0.005, 0.060), **_FINGER),
    "ring": DigitTarget(start=(0.065, 0.080), end=(0.010, 0.060), **_FINGER),
    "little": DigitTarget(start=(0.055, 0.080), end=(0.020, 0.060), **_FINGER),
})
"""The paper's Table 1 with the signs the extraction lost (docs/model.md, Table 1): t0 = 0, tf = 20 s."""


# ------------------------------------------------------------------------------------------------
# Joint plans
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LimitViolation:
    """A joint outside its limits over a time interval of a plan.

    Attributes:
        joint: The joint's name.
        bound: ``"lower"`` or ``"upper"``.
        limit: The violated limit, rad (m for a prismatic joint).
        t_start, t_end: The interval, s (refined to 1e-9 s where it starts or ends inside the plan).
        worst_excess: Largest distance beyond the limit on the sampled times, rad or m (> 0).
        worst_time: When it occurs, s.
        prismatic: The joint is prismatic (printed in mm instead of degrees).
    """

    joint: str
    bound: str
    limit: float
    t_start: float
    t_end: float
    worst_excess: float
    worst_time: float
    prismatic: bool = False

    def __str__(self) -> str:
        scale, unit = (1e3, "mm") if self.prismatic else (180.0 / math.pi, "deg")
        return (f"{self.joint}: beyond its {self.bound} limit {self.limit * scale:.2f} {unit} from "
                f"{self.t_start:.3f} s to {self.t_end:.3f} s, by up to {self.worst_excess * scale:.2f} {unit} "
                f"(at {self.worst_time:.3f} s)")


class JointPlan(abc.ABC):
    """Joint references qd(t), qd'(t), qd''(t) in a hand's joint order.

    Attributes:
        joint_names: The joints, in the order of the sampled columns.
        t0, tf: Start and end of the motion, s.
    """

    joint_names: list[str]
    t0: float
    tf: float

    @abc.abstractmethod
    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """qd (rad), qd' (rad/s), qd'' (rad/s^2) at times `t` (scalar or (N,), s), each (N, nq).

        Before t0 and after tf the plan holds its end points with zero velocity and acceleration.
        """

    def tabulate(self, t0: float | None = None, t_end: float | None = None, spacing: float = 0.02):
        """The plan sampled once on knots `spacing` s apart over [t0, t_end] (default the plan's
        [t0, tf]) and interpolated by quintic Hermite: a :class:`prosthand.simulation.ReferenceTable`,
        whose ``table(t)`` gives (q_desired, q_dot_desired, q_ddot_desired), each (nq,), in about a
        microsecond (``sample(t)`` solves the plan at every call), and ``table.sample(t)`` the
        vectorised (N, nq) arrays. The simulator integrates against such a table.

        Raises:
            InputError: A bad span or spacing, or non-finite references (see ``ReferenceTable``).
        """
        from .simulation.reference import ReferenceTable  # lazily: simulation imports planning's users

        return ReferenceTable(self, self.t0 if t0 is None else t0, self.tf if t_end is None else t_end, spacing)

    def limit_report(self, hand: Hand, samples: int = 2001) -> list[LimitViolation]:
        """The joint-limit violations along the plan, on `samples` times from t0 to tf.

        Nothing is clamped: the plan is reported as it is. Interval ends are refined by
        bisection between samples. Limits come from `hand` by joint name.

        Raises:
            InputError: `hand` is not a Hand, a plan joint is not a joint of `hand`, or `samples` < 2.
        """
        expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
        if not isinstance(samples, int) or samples < 2:
            raise InputError("samples", f"expected an integer >= 2, got {samples!r}", samples)
        missing = [j for j in self.joint_names if j not in hand.joint_names]
        if missing:
            raise InputError("hand", f"joint '{missing[0]}' of the plan is not a joint of {hand.urdf_path}", missing)
        cols = [hand.joint_names.index(j) for j in self.joint_names]
        lower, upper = hand.lower[cols], hand.upper[cols]
        times = np.linspace(self.t0, self.tf, samples)
        q = self.sample(times)[0]
        out = []
        for k, name in enumerate(self.joint_names):
            for bound, excess in (("lower", lower[k] - q[:, k]), ("upper", q[:, k] - upper[k])):
                limit = float(lower[k] if bound == "lower" else upper[k])
                out += self._intervals(name, k, bound, limit, times, excess,
                                       hand.joint_types[cols[k]] == "prismatic")
        return sorted(out, key=lambda v: (v.t_start, v.joint))

    def _intervals(self, name: str, col: int, bound: str, limit: float, times: np.ndarray,
                   excess: np.ndarray, prismatic: bool) -> list[LimitViolation]:
        outside = excess > _LIMIT_TOL
        if not outside.any():
            return []
        change = np.diff(np.concatenate([[0], outside.astype(int), [0]]))
        runs = zip(np.flatnonzero(change == 1), np.flatnonzero(change == -1) - 1)
        sign = 1.0 if bound == "upper" else -1.0

        def beyond(t: np.ndarray) -> np.ndarray:
            return sign * (self.sample(t)[0][:, col] - limit) > _LIMIT_TOL

        found = []
        for start, end in runs:
            t_start = times[0] if start == 0 else _bisect(beyond, times[start - 1], times[start])
            t_end = times[-1] if end == len(times) - 1 else _bisect(beyond, times[end + 1], times[end])
            worst = start + int(np.argmax(excess[start:end + 1]))
            found.append(LimitViolation(name, bound, limit, float(t_start), float(t_end), float(excess[worst]),
                                        float(times[worst]), prismatic))
        return found


def _bisect(beyond, t_in: float, t_out: float, tol: float = 1e-9, points: int = 64) -> float:
    """The time between t_in (not beyond) and t_out (beyond) where the plan crosses the limit.

    A bracketing search as bisection's, `points` samples at a time (one vectorised call of `beyond`,
    (N,) times -> (N,) bools): each round keeps the first sub-interval, from t_in's side, that ends
    beyond the limit, so the bracket shrinks `points` + 1 times a round (4 rounds from a sample
    spacing of 0.01 s to `tol`; a plan sample costs nearly as much for one time as for 64).
    """
    for _ in range(200):  # ends at `tol` long before; the bound for when the times' round-off exceeds it
        if abs(t_out - t_in) <= tol:
            break
        inner = np.linspace(t_in, t_out, points + 2)[1:-1]
        hit = np.flatnonzero(beyond(inner))
        if hit.size:
            t_out, t_in = float(inner[hit[0]]), (t_in if hit[0] == 0 else float(inner[hit[0] - 1]))
        else:
            t_in = float(inner[-1])
    return 0.5 * (t_in + t_out)


class JointCubicPlan(JointPlan):
    """A joint-space cubic from q0 at t0 to qf at tf with zero end velocities (any URDF).

    Args:
        joint_names: The joints (e.g. ``hand.joint_names``), in the order of q0 and qf.
        q0, qf: (nq,) start and end angles, rad (or m for prismatic joints).
        t0, tf: Times, s, t0 < tf.

    Raises:
        InputError: Mismatched shapes, non-finite values or t0 >= tf.
    """

    def __init__(self, joint_names: Sequence[str], q0, qf, t0: float, tf: float) -> None:
        self.joint_names = list(joint_names)
        n = len(self.joint_names)
        q0, qf = vector("q0", q0, n), vector("qf", qf, n)
        self._cubic = cubic(t0, tf, q0, np.zeros(n), qf, np.zeros(n))
        self.t0, self.tf = self._cubic.t0, self._cubic.tf
        self.q0, self.qf = q0, qf

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._cubic.sample(t)


class TaskSpacePlan(JointPlan):
    """Task-space cubics per digit, turned into joint references (see the module docstring).

    Build it with :func:`paper_plan`. Attributes besides :class:`JointPlan`'s:
    ``scenario``, ``chains`` (digit to :class:`~prosthand.dynamics.chain.PlanarChain`) and
    ``cubics`` (digit to its task-space :class:`Cubic`).
    """

    def __init__(self, hand: Hand, scenario: PaperScenario, check_samples: int = 2001) -> None:
        chains = planar_chains(hand)
        for name in scenario.digits:
            if name not in chains:
                raise ConfigError(f"plan.{name}", f"{hand.urdf_path} has no digit '{name}'; digits: {list(chains)}")
        for name, chain in chains.items():
            if name not in scenario.digits:
                raise ConfigError("plan", f"the scenario has no target for digit '{name}' of {hand.urdf_path}")
            target = scenario.digits[name]
            if target.dimension != kin.task_dimension(chain):
                raise ConfigError(f"plan.{name}", f"digit '{name}' has {chain.n} links: its task is "
                                  f"{'(X, Y)' if chain.n == 2 else '(X, Y, phi)'}; give "
                                  f"{'no' if chain.n == 2 else 'both'} phi_start/phi_end")
        self.scenario, self.chains = scenario, chains
        self.joint_names = list(hand.joint_names)
        self.t0, self.tf, self.nq = scenario.t0, scenario.tf, hand.nq
        self.cubics: dict[str, Cubic] = {}
        for name, chain in chains.items():
            target = scenario.digits[name]
            m = target.dimension
            v0 = np.zeros(m) if target.start_velocity is None else target.start_velocity
            vf = np.zeros(m) if target.end_velocity is None else target.end_velocity
            self.cubics[name] = cubic(self.t0, self.tf, target.task_start(), v0, target.task_end(), vf)
        self._check_path(np.linspace(self.t0, self.tf, check_samples))

    def _check_path(self, times: np.ndarray) -> None:
        """Refuse a plan that leaves the workspace or crosses a singular posture (J^-1 undefined),
        and keep the path's angles made continuous in time (IK gives them wrapped to (-pi, pi])."""
        self._times, self._continuous = times, {}
        for name, chain in self.chains.items():
            x = self.cubics[name].sample(times)[0]
            q = kin.inverse(chain, x, self.scenario.digits[name].elbow)  # WorkspaceError if out of reach
            psi = np.cumsum(chain.joint_signs * q, axis=1) + chain.link_offsets
            sin_beta = np.abs(np.sin(psi[:, 1] - psi[:, 0]))
            if sin_beta.min() < _SINGULAR:
                i = int(np.argmin(sin_beta))
                raise WorkspaceError(name, x[i].tolist(), chain.reach(),
                                     f"digit '{name}': the plan passes a singular posture (links 1 and 2 aligned, "
                                     f"|sin beta| = {sin_beta[i]:.2g}) at t = {times[i]:.4g} s, target "
                                     f"{np.array2string(x[i], precision=6)}; J^-1 is undefined there")
            self._continuous[name] = np.unwrap(q, axis=0)

    def _unwrapped(self, name: str, times: np.ndarray, q: np.ndarray) -> np.ndarray:
        """`q` (wrapped) moved by multiples of 2 pi onto the continuous path sampled at construction."""
        path = self._continuous[name]
        near = np.column_stack([np.interp(times, self._times, path[:, j]) for j in range(path.shape[1])])
        return q + 2 * np.pi * np.round((near - q) / (2 * np.pi))

    def task_sample(self, t) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Digit to its task-space references (xd, xd', xd''), each (N, m) (m, m/s, m/s^2; rad for phi)."""
        return {name: c.sample(t) for name, c in self.cubics.items()}

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        times = np.atleast_1d(np.asarray(t, dtype=float))
        out = [np.zeros((times.size, self.nq)) for _ in range(3)]
        for name, chain in self.chains.items():
            x, xd, xdd = self.cubics[name].sample(times)
            q = kin.inverse(chain, x, self.scenario.digits[name].elbow)
            jac = kin.task_jacobian(chain, q)
            v = np.linalg.solve(jac, xd[..., None])[..., 0]
            a = np.linalg.solve(jac, (xdd - np.einsum("bij,bj->bi", kin.task_jacobian_dot(chain, q, v), v))[..., None])
            cols = list(chain.joint_indices)
            out[0][:, cols] = self._unwrapped(name, np.clip(times, self.t0, self.tf), q)
            out[1][:, cols], out[2][:, cols] = v, a[..., 0]
        return out[0], out[1], out[2]


def paper_plan(hand: Hand, scenario: PaperScenario = PAPER, *, ik: str = "closed-form",
               limits: str = "report") -> TaskSpacePlan:
    """The joint references of `scenario` (default: the paper's Table 1) on `hand`.

    Args:
        ik: ``"closed-form"`` (eqs. 10-18, the default) or ``"numerical"`` (Pinocchio, see
            :mod:`prosthand.fingertips`; equal to the closed form on planar digits).
        limits: ``"report"`` (the default: the scenario as given, which on the paper's hand takes
            little_dip beyond its limits; see :meth:`JointPlan.limit_report`) or ``"respect"``: the
            end points that leave the limits moved inside, as little as the limits allow
            (:func:`prosthand.fingertips.within_limits`).

    Raises:
        InputError: `hand` is not a Hand or `scenario` not a PaperScenario.
        ConfigError: The scenario's digits do not match the hand's, a task dimension is wrong, or an
            unknown `ik` or `limits`.
        WorkspaceError: A target on the path is out of reach, or the path crosses a singular posture.
        ChainError: A digit is not a planar chain.
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    expect_type("scenario", scenario, PaperScenario, "a PaperScenario (e.g. PaperScenario.from_dict(table))")
    from . import fingertips  # it builds on this module

    fingertips.plan_options({"ik": ik, "limits": limits})
    if limits == "respect":
        scenario = fingertips.within_limits(hand, scenario)[0]
    if ik == "numerical":
        return fingertips.numerical_paper_plan(hand, scenario, limits=limits)
    return TaskSpacePlan(hand, scenario)
