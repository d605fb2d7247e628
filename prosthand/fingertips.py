r"""Fingertip plans by numerical inverse kinematics, for any hand; plans kept inside the joint limits.

Fingertip plans (``[plan] kind = "fingertip"``). For a hand whose digits are not
planar chains (example-robot-data's Allegro hand: four joints per digit, an
abduction axis), each fingertip follows a Cartesian cubic in the hand's root
frame from ``start`` to ``end`` (eqs. 1-7, with zero end velocities unless
given), and the joint references come from :class:`~prosthand.ik.InverseKinematics`:

* IK of every fingertip at knots every 40 ms (:data:`KNOT_SPACING`), each warm-started
  from the previous knots, so that the path stays on one continuous branch;
* qd(t) is the C2 cubic spline through the knots (clamped at t0 and tf: J qd' = xd' exactly,
  the null-space part of qd' the IK path's own, from the knots), and qd', qd'' are its
  derivatives, so that the three are consistent by construction. The spline meets the task to
  interpolation error: J qd' = xd' and J qd'' + J' qd' = xd'' hold to O(h^3) and O(h^2) (the
  tests measure both, and qd' against finite differences of the IK), except where a joint
  reaches a limit: the IK path has a corner there, which the spline rounds over about two knots
  (docs/model.md gives the numbers);
* at 1/4, 1/2 and 3/4 of every knot interval the spline is checked against the targets: a miss
  above :data:`BETWEEN_TOL` (the IK changed branch between two knots, or the motion is too fast
  for them) refuses the plan (WorkspaceError); with bounded IK, a joint beyond its limit (the
  spline rounding a corner where the IK path reaches a limit) re-runs the IK further inside (the
  margin widened by twice the overshoot, up to three times), then refuses the plan.

The default fingertip plan of a hand (:func:`default_fingertip_scenario`): each
fingertip from where it is at the joint-space cubic's start posture (25 % of every
joint's range) to where it is at its end posture (75 %), over [t0, tf]: the same end
postures as ``kind = "joint-cubic"``, with straight fingertip paths between.

Joint limits (``[plan] limits``). ``"report"`` (the default of the paper's plan, which it
reproduces) plans the targets as given and :meth:`~prosthand.planning.JointPlan.limit_report`
lists what leaves the limits. ``"respect"`` (the default of fingertip plans) keeps the plan inside: an end point that no posture inside the
limits reaches is moved to the nearest one that does (fingertip position first, then
orientation: :func:`within_limits`), and the IK of fingertip plans is bounded; a plan whose
path still leaves them (a reachable end point, an unreachable middle) is refused.
:func:`within_limits` does the same for the paper's task-space scenario, whose closed form
stays the plan (``paper_plan(hand, limits="respect")``).

The paper's scenario by numerical IK (``[plan] ik = "numerical"``,
:func:`numerical_paper_plan`): the paper's (X, Y, phi) cubics, turned into fingertip
placements in the hand frame and solved numerically (position and orientation). On the
paper's hand it equals the closed form (the tests: to 1e-10 rad at the knots).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from . import kinematics as kin
from ._arrays import vector
from ._reading import expect_type
from .errors import ConfigError, WorkspaceError
from .ik import InverseKinematics, closest_within_limits
from .model import Hand
from .planning import _LIMIT_TOL, Cubic, JointPlan, PaperScenario, TaskSpacePlan, _number, _times_problem, cubic

__all__ = ["KNOT_SPACING", "REACH_TOL", "BETWEEN_TOL", "LIMIT_MODES", "LIMIT_MARGIN", "FingertipTarget", "FingertipScenario", "IKPlan",
           "FingertipPlan", "NumericalTaskSpacePlan", "default_fingertip_scenario", "start_posture",
           "fingertip_plan", "numerical_paper_plan", "within_limits", "PLAN_KINDS", "IK_METHODS", "PLAN_OPTIONS",
           "plan_options"]

KNOT_SPACING = 0.04
"""s: the IK knots of a plan (at most :data:`_MAX_KNOTS` over a plan; more for short ones)."""
REACH_TOL = 1e-9
"""m: an IK residual above this at a knot means the target is out of reach (the plan is refused)."""
BETWEEN_TOL = 1e-4
"""m: the spline between two knots missing the targets by more than this (a change of IK branch, or a motion
too fast for the knots) refuses the plan (orientation weighted as in the IK)."""
LIMIT_MODES = ("report", "respect")
LIMIT_MARGIN = 1e-3
"""rad: with ``limits = "respect"`` a fingertip plan's IK keeps this far inside every limit, which covers the
spline's overshoot between knots where a joint runs along a limit."""
PLAN_KINDS = ("paper", "fingertip", "joint-cubic")
IK_METHODS = ("closed-form", "numerical")
PLAN_OPTIONS = ("kind", "ik", "limits")
"""The ``[plan]`` keys that choose the plan (the others are t0, tf and digit tables)."""
_MAX_KNOTS = 4001
_MIN_KNOTS = 51
_MARGIN_TRIES = 4  # fingertip plans: IK margins tried (LIMIT_MARGIN, then wider by twice the overshoot)
_CLOSEST_ANGLE_LENGTH = 1e-5  # m per rad: re-planned end points keep the position first, then the orientation


# ------------------------------------------------------------------------------------------------
# Scenario
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FingertipTarget:
    """One fingertip's Cartesian plan in the hand's root frame.

    Attributes:
        start, end: (3,) positions at t0 and tf, m.
        start_velocity, end_velocity: (3,) velocities at t0 and tf, m/s (None: zero).
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    start_velocity: tuple[float, float, float] | None = None
    end_velocity: tuple[float, float, float] | None = None


_TARGET_KEYS = ("start", "end", "start_velocity", "end_velocity")


def _triple(key: str, value: Any, unit: str) -> tuple[float, float, float]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        a = np.array([np.nan])
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(key, f"expected three finite numbers (x, y, z in the hand's root frame, {unit}), "
                          f"got {value!r}", value)
    return float(a[0]), float(a[1]), float(a[2])


@dataclass(frozen=True)
class FingertipScenario:
    """Times and one :class:`FingertipTarget` per digit (``hand.digits`` names).

    Attributes:
        t0, tf: Start and end of the motion, s.
        digits: Digit name to its target (read-only mapping).
    """

    t0: float
    tf: float
    digits: Mapping[str, FingertipTarget] = field(default_factory=dict)

    def __post_init__(self) -> None:
        problem = _times_problem(float(self.t0), float(self.tf))
        if problem:
            raise ConfigError("plan.tf", problem, self.tf)
        if not isinstance(self.digits, Mapping) or not all(isinstance(d, FingertipTarget)
                                                           for d in self.digits.values()):
            raise ConfigError("plan", "expected digit names mapped to FingertipTargets", self.digits)
        object.__setattr__(self, "digits", MappingProxyType(dict(self.digits)))

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], base: "FingertipScenario") -> "FingertipScenario":
        """`base` with the digit tables of `table` (keys start, end, start_velocity, end_velocity; m, m/s).

        Keys other than digits of `base` and t0, tf are the caller's (kind, ik, limits are skipped).

        Raises:
            ConfigError: An unknown digit or key, or a bad value (named ``plan.<digit>.<key>``).
        """
        digits = dict(base.digits)
        for name, sub in table.items():
            if name in ("t0", "tf", "kind", "ik", "limits"):
                continue
            if name not in digits:
                raise ConfigError(f"plan.{name}", f"unknown key; expected t0, tf, kind, ik, limits or a digit "
                                  f"({', '.join(digits)})", name)
            if not isinstance(sub, Mapping):
                raise ConfigError(f"plan.{name}", f"expected a table of {', '.join(_TARGET_KEYS)}", sub)
            unknown = [k for k in sub if k not in _TARGET_KEYS]
            if unknown:
                raise ConfigError(f"plan.{name}.{unknown[0]}", f"unknown key; a fingertip plan's digit takes "
                                  f"{', '.join(_TARGET_KEYS)}", sub[unknown[0]])
            values = {k: _triple(f"plan.{name}.{k}", v, "m" if k in ("start", "end") else "m/s")
                      for k, v in sub.items()}
            digits[name] = replace(digits[name], **values)
        return cls(base.t0, base.tf, digits)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as plain data (``kind = "fingertip"``, times, digit tables)."""
        out: dict[str, Any] = {"kind": "fingertip", "t0": self.t0, "tf": self.tf}
        for name, d in self.digits.items():
            out[name] = {k: list(v) for k, v in d.__dict__.items() if v is not None}
        return out


def start_posture(hand: Hand) -> np.ndarray:
    """(nq,) the joint-space cubic's start posture, 25 % of every joint's range: the default plan's start, rad."""
    return hand.lower + 0.25 * (hand.upper - hand.lower)


def default_fingertip_scenario(hand: Hand, t0: float = 0.0, tf: float = 20.0) -> FingertipScenario:
    """Each fingertip from its position at 25 % of every joint's range to its position at 75 % (see the module).

    Both end points are reached inside the joint limits (the IK at t0 starts at the 25 % posture).
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    lo, hi = hand.lower, hand.upper
    start, end = hand.fingertip_positions(start_posture(hand)), hand.fingertip_positions(lo + 0.75 * (hi - lo))
    return FingertipScenario(t0, tf, {d: FingertipTarget(tuple(start[d]), tuple(end[d])) for d in hand.digits})


# ------------------------------------------------------------------------------------------------
# Plans tabulated by IK
# ------------------------------------------------------------------------------------------------

class _BeyondLimits(WorkspaceError):
    """The spline between the knots leaves a joint limit by `excess` (rad or m)."""

    def __init__(self, excess: float, *args: Any) -> None:
        self.excess = excess
        super().__init__(*args)


def _knots(t0: float, tf: float) -> np.ndarray:
    n = int(np.clip(math.ceil((tf - t0) / KNOT_SPACING - 1e-9), _MIN_KNOTS - 1, _MAX_KNOTS - 1)) + 1
    return np.linspace(t0, tf, n)


class IKPlan(JointPlan):
    """Joint references from IK at knots, as a clamped C2 cubic spline (base of the plans here).

    Attributes besides :class:`JointPlan`'s: ``knots`` (K,) s, ``knot_angles`` (K, nq) rad, ``solver``
    (the :class:`~prosthand.ik.InverseKinematics`; ``solver.limits``: the IK kept the limits),
    ``between_error`` (the spline's worst miss of the targets between the knots, m).
    """

    def _tabulate(self, hand: Hand, solver: InverseKinematics, targets, start: np.ndarray,
                  end_twists: tuple[np.ndarray, np.ndarray], digits: list[str]) -> None:
        """Solve the knots' targets (``targets(times)``: (N, k, 3) positions and (N, k, 3, 3) rotations or None),
        refuse what is out of reach, build the spline (end velocities: least-squares joint rates of the
        (k * rows,) twists), and refuse a spline that leaves the targets or the limits between the knots."""
        positions, rotations = targets(self.knots)
        q, residual = solver.track(positions, rotations, start)
        worst = int(np.argmax(residual))
        if residual[worst] > REACH_TOL:
            self._refuse(hand, solver, q[worst], positions[worst], None if rotations is None else rotations[worst],
                         float(self.knots[worst]), digits)
        self.joint_names, self.nq, self.knot_angles, self.solver = list(hand.joint_names), hand.nq, q, solver
        # End rates: J q' = x' exactly, and on a redundant digit the null-space part of the IK path's own
        # rate (the knots' not-a-knot spline), so that the first and last intervals follow the IK's posture
        # choice; zero where the twist is zero (the IK posture is a function of the target).
        from scipy.interpolate import CubicSpline  # here: scipy costs every command ~0.8 s of start-up

        data_rates = CubicSpline(self.knots, q, axis=0)(self.knots[[0, -1]], 1)
        rates = []
        for k, twist in zip((0, -1), end_twists):
            qdot = np.zeros(hand.nq)
            if np.any(twist != 0):
                jac, guess = solver.jacobian(q[k]), data_rates[k][solver.joints]
                qdot[solver.joints] = guess + np.linalg.lstsq(jac, twist - jac @ guess, rcond=None)[0]
            rates.append(qdot)
        self._spline = CubicSpline(self.knots, q, axis=0, bc_type=((1, rates[0]), (1, rates[1])))
        self._check_between(hand, solver, targets, digits)

    def _check_between(self, hand: Hand, solver: InverseKinematics, targets, digits: list[str]) -> None:
        """Refuse the plan where the spline, at 1/4, 1/2 and 3/4 of every knot interval, misses the targets by
        more than :data:`BETWEEN_TOL` (the IK changed branch between two knots, or the motion is too fast for
        them), or, with bounded IK, leaves a joint limit; ``between_error`` keeps the worst miss, m."""
        h = np.diff(self.knots)
        times = (self.knots[:-1, None] + h[:, None] * np.array([0.25, 0.5, 0.75])).reshape(-1)
        positions, rotations = targets(times)
        q = self._spline(times)
        rows = np.cumsum([6 if o else 3 for o in solver.orientation])[:-1]
        miss = np.array([[np.linalg.norm(p) for p in np.split(solver.error(qi, positions[i], None if rotations is None
                                                                             else rotations[i])[0], rows)]
                         for i, qi in enumerate(q)])  # (N, k), m (orientation weighted as in the IK)
        i, k = np.unravel_index(int(np.argmax(miss)), miss.shape)
        self.between_error = float(miss[i, k])
        if miss[i, k] > BETWEEN_TOL:
            jump = np.abs(self.knot_angles[i // 3 + 1] - self.knot_angles[i // 3])[solver.joints]
            joint = hand.joint_names[int(solver.joints[int(np.argmax(jump))])]
            raise WorkspaceError(digits[k], positions[i, k].tolist(), (0.0, float("inf")),
                                 f"digit '{digits[k]}': between the IK knots at {self.knots[i // 3]:.4g} s and "
                                 f"{self.knots[i // 3 + 1]:.4g} s the joint path misses the fingertip target by "
                                 f"{miss[i, k] * 1e3:.3g} mm ({joint} moves {math.degrees(float(jump.max())):.3g} "
                                 "deg in one knot interval): the IK changes branch there (a singular posture on "
                                 "the path?) or the motion is too fast; move the targets or lengthen the plan")
        if solver.limits:
            lo, hi = hand.lower[solver.joints], hand.upper[solver.joints]
            out = np.maximum(lo - q[:, solver.joints], q[:, solver.joints] - hi)
            i, j = np.unravel_index(int(np.argmax(out)), out.shape)
            if out[i, j] > _LIMIT_TOL:
                joint = hand.joint_names[int(solver.joints[j])]
                raise _BeyondLimits(float(out[i, j]), hand.digit_of_joint(int(solver.joints[j])), None,
                                    (0.0, float("inf")),
                                    f"between the IK knots the spline takes {joint} {math.degrees(out[i, j]):.3g} "
                                    f"deg beyond its limit at t = {times[i]:.4g} s (the IK kept "
                                    f"{solver.margin_used:.3g} rad inside); move the targets or lengthen the plan")

    def _refuse(self, hand: Hand, solver: InverseKinematics, q: np.ndarray, positions: np.ndarray,
                rotations: np.ndarray | None, t: float, digits: list[str]) -> None:
        e = solver.error(q, positions, rotations)[0]
        rows = [6 if o else 3 for o in solver.orientation]
        parts = np.split(e, np.cumsum(rows)[:-1])
        k = int(np.argmax([np.linalg.norm(p) for p in parts]))
        at_limit = [hand.joint_names[i] for i in solver.joints
                    if q[i] <= hand.lower[i] + 1e-12 or q[i] >= hand.upper[i] - 1e-12]
        within = "inside the joint limits" if solver.limits else "at all"
        wide = [f"{hand.joint_names[i]} ({hand.upper[i] - hand.lower[i]:.4g})" for i in solver.joints
                if hand.upper[i] - hand.lower[i] > 2 * math.pi]
        raise WorkspaceError(digits[k], positions[k].tolist(), (0.0, float("inf")),
                             f"digit '{digits[k]}': fingertip target {np.array2string(positions[k], precision=6)} m "
                             f"at t = {t:.4g} s cannot be reached {within} (the nearest posture misses it by "
                             f"{np.linalg.norm(parts[k][:3]) * 1e3:.3g} mm"
                             + (f"; at a limit: {', '.join(at_limit)}" if at_limit else "")
                             + "); move the targets (the straight path between them must stay in reach)"
                             + ("" if solver.limits else ", or set [plan] limits = \"respect\" to move unreachable "
                                                          "end points inside")
                             + (f"; joints spanning more than a turn, rad: {', '.join(wide)} (the default targets, "
                                "at 25 % and 75 % of each range, then fall anywhere on the circle: give the "
                                "digits' start and end)" if wide else ""))

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        times = np.atleast_1d(np.asarray(t, dtype=float))
        inside = np.clip(times, self.t0, self.tf)
        q = self._spline(inside)
        q[times <= self.t0], q[times >= self.tf] = self.knot_angles[0], self.knot_angles[-1]
        outside = ((times < self.t0) | (times > self.tf))[:, None]
        return q, np.where(outside, 0.0, self._spline(inside, 1)), np.where(outside, 0.0, self._spline(inside, 2))


class FingertipPlan(IKPlan):
    """Cartesian cubics of the fingertips, joint references by numerical IK (see the module docstring).

    Args:
        hand: The model. scenario: The targets; digits left out hold their start posture.
        limits: ``"respect"`` (the default: end points out of reach inside the limits moved to the nearest
            reachable, IK bounded) or ``"report"`` (IK unbounded, the targets as given, excursions reported).
        start: (nq,) the posture the first knot's IK starts from (default :func:`start_posture`).

    Attributes besides :class:`IKPlan`'s: ``scenario`` (as planned: with ``"respect"``, the moved end points),
    ``cubics`` (digit to its (3-D) :class:`~prosthand.planning.Cubic`), ``moved`` (digit to the distances its
    start and end were moved, m).

    Raises:
        ConfigError: An unknown digit or limits mode. InputError: A `start` that is not (nq,) finite angles
            inside the limits. WorkspaceError: A target out of reach, or the spline between knots leaving the
            targets (a change of IK branch) or the limits (see the module docstring).
    """

    def __init__(self, hand: Hand, scenario: FingertipScenario, *, limits: str = "respect", start=None) -> None:
        expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
        expect_type("scenario", scenario, FingertipScenario, "a FingertipScenario")
        _check_limits_mode(limits)
        unknown = [d for d in scenario.digits if d not in hand.digits]
        if unknown:
            raise ConfigError(f"plan.{unknown[0]}", f"{hand.urdf_path} has no digit '{unknown[0]}'; digits: "
                              f"{', '.join(hand.digits)}", unknown[0])
        digits = list(scenario.digits)
        start = start_posture(hand) if start is None else vector("start", start, hand.nq)
        frames = [hand.fingertip_frames[d] for d in digits]
        solver = InverseKinematics(hand, frames, limits=limits == "respect", margin=LIMIT_MARGIN)
        self.moved: dict[str, list[float]] = {}
        if limits == "respect":
            scenario, self.moved = self._moved_inside(hand, scenario, digits, start)
        self.scenario, self.t0, self.tf = scenario, scenario.t0, scenario.tf
        self.cubics: dict[str, Cubic] = {}
        for d in digits:
            target = scenario.digits[d]
            zero = np.zeros(3)
            self.cubics[d] = cubic(self.t0, self.tf, target.start, target.start_velocity or zero, target.end,
                                   target.end_velocity or zero)
        self.knots = _knots(self.t0, self.tf)
        twists = tuple(np.concatenate([np.asarray(getattr(scenario.digits[d], key) or np.zeros(3)) for d in digits])
                       for key in ("start_velocity", "end_velocity"))
        margin = LIMIT_MARGIN
        for attempt in range(_MARGIN_TRIES):
            try:
                self._tabulate(hand, solver, lambda t: (np.stack([self.cubics[d].sample(t)[0] for d in digits],
                                                                 axis=1), None), start, twists, digits)
                break
            except _BeyondLimits as overshoot:  # the spline rounds a corner beyond a limit: keep further inside
                if attempt == _MARGIN_TRIES - 1:
                    raise
                margin += 2.0 * overshoot.excess
                solver = InverseKinematics(hand, frames, limits=True, margin=margin)

    @staticmethod
    def _moved_inside(hand: Hand, scenario: FingertipScenario, digits: list[str],
                      start: np.ndarray) -> tuple[FingertipScenario, dict[str, list[float]]]:
        """Each digit's start and end moved to the nearest point reachable inside the limits (kept where reachable).

        Per digit (their chains are independent; one joint fit of all digits stalls where one digit's does),
        from the start posture, the middle and 75 % of the ranges: the bounded IK, and where none of them
        reaches the point, the best of bounded least-squares fits from the same guesses.
        """
        targets, moved = dict(scenario.digits), {}
        lo, hi = hand.lower, hand.upper
        guesses = [np.clip(start, lo, hi), 0.5 * (lo + hi), lo + 0.75 * (hi - lo)]
        for d in digits:
            solver = InverseKinematics(hand, [hand.fingertip_frames[d]], margin=LIMIT_MARGIN)
            for key in ("start", "end"):
                goal = np.array([getattr(targets[d], key)])
                if any(solver.solve(goal, guess=g).residual <= REACH_TOL for g in guesses):  # reachable: kept
                    moved.setdefault(d, [0.0, 0.0])
                    continue
                best = min((closest_within_limits(solver, goal, guess=g) for g in guesses), key=lambda r: r.residual)
                if best.residual > REACH_TOL:
                    targets[d] = replace(targets[d], **{key: tuple(float(x) for x in hand.fingertip_positions(best.q)[d])})
                moved.setdefault(d, [0.0, 0.0])[0 if key == "start" else 1] = float(np.linalg.norm(
                    np.asarray(getattr(targets[d], key)) - goal[0]))
        return FingertipScenario(scenario.t0, scenario.tf, targets), moved

    def task_sample(self, t) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Digit to its fingertip references (x, x', x''), each (N, 3), m, m/s, m/s^2 (root frame)."""
        return {name: c.sample(t) for name, c in self.cubics.items()}


def plan_options(table: Mapping[str, Any]) -> tuple[str | None, str, str]:
    """The ``[plan]`` table's (kind, ik, limits), checked; kind None when not given (the hand decides);
    limits by default ``"respect"`` for fingertip plans, else ``"report"``.

    Raises:
        ConfigError: A value out of :data:`PLAN_KINDS`, :data:`IK_METHODS`, :data:`LIMIT_MODES`; ``ik``
            with a fingertip or joint-cubic plan, or ``limits`` with a joint-cubic plan.
    """
    kind, ik = table.get("kind"), table.get("ik", "closed-form")
    limits = table.get("limits", "respect" if kind == "fingertip" else "report")
    if kind is not None and kind not in PLAN_KINDS:
        raise ConfigError("plan.kind", f"expected one of {', '.join(PLAN_KINDS)}, got {kind!r}", kind)
    if ik not in IK_METHODS:
        raise ConfigError("plan.ik", f"expected one of {', '.join(IK_METHODS)}, got {ik!r}", ik)
    _check_limits_mode(limits)
    if "ik" in table and kind in ("fingertip", "joint-cubic"):
        raise ConfigError("plan.ik", f"chooses the paper plan's IK; a {kind} plan "
                          + ("always uses the numerical IK" if kind == "fingertip" else "has no IK"), ik)
    if "limits" in table and kind == "joint-cubic":
        raise ConfigError("plan.limits", "a joint-cubic plan stays inside the limits by construction", limits)
    return kind, ik, limits


def _check_limits_mode(limits: Any) -> None:
    if limits not in LIMIT_MODES:
        raise ConfigError("plan.limits", f"expected one of {', '.join(LIMIT_MODES)}, got {limits!r}", limits)


def fingertip_plan(hand: Hand, table: Mapping[str, Any] | None = None) -> FingertipPlan:
    """The fingertip plan of a ``[plan]`` table (``kind = "fingertip"``) on `hand`: the default
    (:func:`default_fingertip_scenario`) with the table's t0, tf, limits and digit tables.

    Raises:
        ConfigError: A bad key or value. WorkspaceError: A target out of reach.
    """
    table = {} if table is None else table
    t0 = _number("plan.t0", table["t0"]) if "t0" in table else 0.0
    tf = _number("plan.tf", table["tf"]) if "tf" in table else 20.0
    problem = _times_problem(t0, tf)
    if problem:
        raise ConfigError("plan.tf", problem, tf)
    base = default_fingertip_scenario(hand, t0, tf)
    return FingertipPlan(hand, FingertipScenario.from_dict(table, base), limits=plan_options(
        {**table, "kind": "fingertip"})[2])


# ------------------------------------------------------------------------------------------------
# The paper's scenario: numerical IK, and kept inside the limits
# ------------------------------------------------------------------------------------------------

def _placements(chain, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Fingertip positions (N, 3) and, for 3-link chains, rotations (N, 3, 3) of in-plane task points."""
    if chain.n == 3:
        return kin.pose_to_hand(chain, pose)
    return kin.plane_to_hand(chain, pose[:, :2], float(np.sum(chain.axial_offsets))), None


def _twist(chain, velocity: np.ndarray) -> np.ndarray:
    """The fingertip's (3,) or (6,) velocity in the hand frame for a task velocity (X', Y'[, phi'])."""
    linear = chain.base_rotation @ np.array([velocity[0], velocity[1], 0.0])
    return linear if chain.n == 2 else np.concatenate([linear, chain.base_rotation @ np.array([0, 0, velocity[2]])])


class NumericalTaskSpacePlan(TaskSpacePlan, IKPlan):
    """The paper's task-space plan (a :class:`~prosthand.planning.TaskSpacePlan`'s cubics) with the joint
    references from numerical IK instead of the closed form (see the module docstring).

    The first knot's IK starts from the middle of every joint's range; then each knot from the previous ones.
    ``limits = "respect"`` bounds the IK (use it with :func:`within_limits`' scenario).
    """

    def __init__(self, hand: Hand, scenario: PaperScenario, *, limits: str = "report") -> None:
        _check_limits_mode(limits)
        self._limits, self._hand = limits, hand
        super().__init__(hand, scenario)

    def _check_path(self, times: np.ndarray) -> None:  # replaces the closed form's IK: the knots' IK
        digits = list(self.chains)
        hand = self._hand
        self.knots = _knots(self.t0, self.tf)
        orientation = [self.chains[d].n == 3 for d in digits]
        solver = InverseKinematics(hand, [self.chains[d].tip_frame for d in digits], orientation,
                                   limits=self._limits == "respect")

        def targets(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            placements = [_placements(self.chains[d], self.cubics[d].sample(t)[0]) for d in digits]
            return (np.stack([p for p, _ in placements], axis=1),
                    np.stack([r if r is not None else np.broadcast_to(np.eye(3), p.shape + (3,))
                              for p, r in placements], axis=1))
        ends = []
        for key in ("start_velocity", "end_velocity"):
            parts = []
            for d in digits:
                v = getattr(self.scenario.digits[d], key)
                parts.append(_twist(self.chains[d], np.zeros(self.chains[d].n) if v is None else np.asarray(v)))
            ends.append(np.concatenate(parts))
        self._tabulate(hand, solver, targets, 0.5 * (hand.lower + hand.upper), tuple(ends), digits)
        for d in digits:  # the branch asked for
            elbow = self.scenario.digits[d].elbow or kin.DEFAULT_ELBOW[self.chains[d].n]
            got = kin.elbow_of(self.chains[d], self.knot_angles[:, list(self.chains[d].joint_indices)])
            if np.any(got != elbow):
                raise ConfigError(f"plan.{d}.elbow", f"the numerical IK, started from the middle of the joint "
                                  f"ranges, follows the elbow-{got[0]} branch, not elbow {elbow}; use ik = "
                                  "\"closed-form\" for this branch", elbow)

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return IKPlan.sample(self, t)


def numerical_paper_plan(hand: Hand, scenario: PaperScenario, *, limits: str = "report") -> NumericalTaskSpacePlan:
    """The paper's scenario on `hand` with joint references from numerical IK (see the module docstring)."""
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    expect_type("scenario", scenario, PaperScenario, "a PaperScenario")
    return NumericalTaskSpacePlan(hand, scenario, limits=limits)


def within_limits(hand: Hand, scenario: PaperScenario, samples: int = 2001) -> tuple[PaperScenario, dict[str, Any]]:
    """The paper's scenario with each digit's end points moved inside the joint limits, as little as possible.

    A digit whose closed-form plan stays inside keeps its targets. For the others, an end point
    whose posture leaves the limits is replaced by the nearest one reachable inside them
    (bounded least squares on the fingertip placement, 1 rad of orientation weighing as 0.01 mm of
    position: the position is kept where the limits allow, and the orientation gives way). The
    closed form then plans between the new end points.

    Returns:
        The scenario, and per moved digit ``{"start_mm", "end_mm", "phi_start_deg", "phi_end_deg"}``:
        how far each end point's position (mm) and orientation (deg) moved.

    Raises:
        WorkspaceError: The re-planned path still leaves the limits between its end points.
    """
    expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
    expect_type("scenario", scenario, PaperScenario, "a PaperScenario")
    plan = TaskSpacePlan(hand, scenario)
    leaving = {hand.digit_of_joint(hand.joint_names.index(v.joint)) for v in plan.limit_report(hand, samples)}
    digits, moved = dict(scenario.digits), {}
    for name in leaving:
        chain, target = plan.chains[name], scenario.digits[name]
        cols = list(chain.joint_indices)
        solver = InverseKinematics(hand, [chain.tip_frame], [chain.n == 3], joints=cols,
                                   angle_length=_CLOSEST_ANGLE_LENGTH)
        changes: dict[str, Any] = {}
        report: dict[str, float] = {}
        for key, task in (("start", target.task_start()), ("end", target.task_end())):
            q_paper = plan.sample(scenario.t0 if key == "start" else scenario.tf)[0][0]
            lo, hi = hand.lower[cols], hand.upper[cols]
            if np.all((q_paper[cols] >= lo) & (q_paper[cols] <= hi)):
                report[f"{key}_mm"], report[f"phi_{key}_deg"] = 0.0, 0.0
                continue
            positions, rotations = _placements(chain, task[None] if chain.n == 3 else np.append(task, 0.0)[None])
            guess = np.clip(q_paper, hand.lower, hand.upper)
            solution = closest_within_limits(solver, positions, rotations, guess)
            pose = kin.forward(chain, solution.q[cols])[0]
            changes[key] = (float(pose[0]), float(pose[1]))
            report[f"{key}_mm"] = float(np.hypot(*(pose[:2] - task[:2]))) * 1e3
            if chain.n == 3:
                changes[f"phi_{key}"] = float(pose[2])
                report[f"phi_{key}_deg"] = math.degrees(float(pose[2] - task[2]))
        digits[name] = replace(target, **changes)
        moved[name] = report
    out = PaperScenario(scenario.t0, scenario.tf, digits)
    remaining = TaskSpacePlan(hand, out).limit_report(hand, samples)
    if remaining:
        v = remaining[0]
        raise WorkspaceError(hand.digit_of_joint(hand.joint_names.index(v.joint)), None, (0.0, float("inf")),
                             f"with its end points moved inside the joint limits, the plan still leaves them "
                             f"between: {v}")
    return out, moved
