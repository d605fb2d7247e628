"""Joint and effort limits of a run, and where its angles or torques leave them.

A :class:`~prosthand.simulation.SimulationResult` does not hold the hand; the limits come from a
:class:`~prosthand.model.Hand` (its URDF's ``<limit lower upper effort>``) or are given as
:class:`JointLimits`. The plant has no joint stops and the torque is saturated only on request
(``[plant] torque_limit``), so a run can leave both: :func:`limit_excursions` says where.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..simulation import SimulationResult

__all__ = ["JointLimits", "Excursion", "limit_excursions"]

_EXCESS_FLOOR = 1e-9  # rad, m, N m or N: beyond a limit by less is round-off, not an excursion


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, in the order of `names`.

    Attributes:
        names: Joint names.
        lower, upper: (n,) position limits, rad (revolute) or m (prismatic); ``nan``: none.
        effort: (n,) largest |torque|, N m (or N); ``nan``, ``inf`` or <= 0: none.
        revolute: (n,) True for a revolute joint (shown in degrees), False for a prismatic one.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    revolute: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.names)
        for key in ("lower", "upper", "effort", "revolute"):
            value = np.asarray(getattr(self, key), dtype=bool if key == "revolute" else float)
            if value.shape != (n,):
                raise InputError(f"limits.{key}", f"expected {n} values (one per name), got shape {value.shape}",
                                 getattr(self, key))
            object.__setattr__(self, key, value)

    @classmethod
    def of_hand(cls, hand: Any) -> "JointLimits":
        """The limits a :class:`~prosthand.model.Hand` read from its URDF.

        Raises:
            InputError: `hand` is not a Hand.
        """
        from ..model import Hand
        from ..model.hand import limit_fields

        if not isinstance(hand, Hand):
            raise InputError("hand", f"expected a prosthand Hand (prosthand.load_hand()), got {type(hand).__name__}",
                             hand)
        return cls(*limit_fields(hand))

    def for_joints(self, names: list[str]) -> "JointLimits":
        """These limits in the order of `names` (a result's ``joint_names``).

        Raises:
            InputError: A joint of `names` has no limits here (another hand).
        """
        where = {name: k for k, name in enumerate(self.names)}
        missing = [name for name in names if name not in where]
        if missing:
            raise InputError("hand", f"has no joint {missing[0]!r} of this result (its joints: "
                             f"{', '.join(self.names)}); pass the hand the run was made with", missing[0])
        k = np.array([where[name] for name in names], dtype=int)
        return JointLimits(tuple(names), self.lower[k], self.upper[k], self.effort[k], self.revolute[k])


@dataclass(frozen=True)
class Excursion:
    """One joint beyond one of its limits during a run.

    Attributes:
        joint: The joint's name.
        quantity: "angle" (q against lower or upper) or "torque" (|tau| against effort).
        bound: "lower", "upper" or "effort".
        limit: The limit, SI (rad or m; N m or N).
        excess: The worst distance beyond it, SI (> 0).
        t_start, t_end: First and last output time beyond it, s (``nan`` when only the peak
            between output samples, ``tau_peak``, is beyond).
        revolute: Shown in degrees (and N m) rather than metres (and N).
    """

    joint: str
    quantity: str
    bound: str
    limit: float
    excess: float
    t_start: float
    t_end: float
    revolute: bool = True

    def __str__(self) -> str:
        if self.quantity == "torque":
            unit = "N m" if self.revolute else "N"
            return f"{self.joint} exceeds its {self.limit:.3g} {unit} limit by {self.excess:.2g} {unit}"
        scale, unit = (math.degrees(1.0), "deg") if self.revolute else (1.0, "m")
        verb = "exceeds" if self.bound == "upper" else "falls below"
        return f"{self.joint} {verb} its {scale * self.limit:.3g} {unit} limit by {scale * self.excess:.2g} {unit}"


def resolve_limits(result: SimulationResult, hand: Any = None, limits: JointLimits | None = None
                   ) -> JointLimits | None:
    """The limits to draw for `result`'s joints: from `limits`, else from `hand`, else ``None``.

    Raises:
        InputError: Both or a wrong type given, or a joint of the result missing from them.
    """
    if hand is not None and limits is not None:
        raise InputError("limits", "give hand= or limits=, not both", limits)
    if limits is not None and not isinstance(limits, JointLimits):
        raise InputError("limits", f"expected prosthand.plots.JointLimits (JointLimits.of_hand(hand)), got "
                         f"{type(limits).__name__}", limits)
    if hand is not None:
        limits = JointLimits.of_hand(hand)
    return None if limits is None else limits.for_joints(result.joint_names)


def limit_excursions(result: SimulationResult, hand: Any = None, *, limits: JointLimits | None = None
                     ) -> list[Excursion]:
    """Where `result`'s joint angles leave their position limits and its torques their effort limits.

    Angles are read on the output grid; torques there and, for the worst value, in ``tau_peak``
    (the largest |tau| over every integration step).

    Args:
        result: A run. hand: The :class:`~prosthand.model.Hand` it was made with (for its URDF's limits);
            or limits: :class:`JointLimits`.

    Returns:
        One :class:`Excursion` per joint and bound crossed, in joint order (angles, then torques).
        ``str(excursion)`` reads e.g. "little_dip exceeds its 80 deg limit by 4.1 deg".

    Raises:
        InputError: Neither `hand` nor `limits`, both, or a joint of `result` that they lack.
    """
    from ._figure import check_result

    check_result(result)
    resolved = resolve_limits(result, hand, limits)
    if resolved is None:
        raise InputError("hand", "limit_excursions needs the hand (hand=) or the limits (limits=)", None)
    return (angle_excursions(result, resolved, range(len(result.joint_names)))
            + torque_excursions(result, resolved, range(len(result.joint_names))))


def angle_excursions(result: SimulationResult, limits: JointLimits, joints) -> list[Excursion]:
    """The position-limit excursions of `joints` (indices), lower then upper per joint."""
    out = []
    for i in joints:
        for bound, limit, beyond in (("lower", limits.lower[i], limits.lower[i] - result.q[:, i]),
                                     ("upper", limits.upper[i], result.q[:, i] - limits.upper[i])):
            if math.isfinite(limit) and beyond.size and beyond.max() > _EXCESS_FLOOR:
                when = result.t[beyond > _EXCESS_FLOOR]
                out.append(Excursion(result.joint_names[i], "angle", bound, float(limit), float(beyond.max()),
                                     float(when[0]), float(when[-1]), bool(limits.revolute[i])))
    return out


def torque_excursions(result: SimulationResult, limits: JointLimits, joints) -> list[Excursion]:
    """The effort-limit excursions of `joints` (indices): |tau| above effort, on the grid or at its peak."""
    out = []
    for i in joints:
        effort = limits.effort[i]
        if not (math.isfinite(effort) and effort > 0) or not result.tau.size:
            continue
        magnitude = np.abs(result.tau[:, i])
        worst = max(float(magnitude.max()), *result.tau_peak[i:i + 1])
        if worst - effort > _EXCESS_FLOOR:
            when = result.t[magnitude - effort > _EXCESS_FLOOR]
            out.append(Excursion(result.joint_names[i], "torque", "effort", float(effort), worst - float(effort),
                                 float(when[0]) if when.size else math.nan,
                                 float(when[-1]) if when.size else math.nan, bool(limits.revolute[i])))
    return out
