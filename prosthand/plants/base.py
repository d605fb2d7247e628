"""The plant interface: the physical system a controller acts on, stepped with a held torque.

A plant holds its own state (joint angles and speeds, and whatever else it simulates: an
object, its support, contacts) and advances it over a control period with the joint torque
held (zero-order hold). The sampled loop (:func:`prosthand.plants.loop.run_sampled`) is the
only caller: it reads the measured joint state, evaluates a controller, and steps the plant.

Two plants implement it:

- :class:`~prosthand.plants.free_motion.FreeMotionPlant`: Pinocchio's articulated-body
  forward dynamics (``pin.aba``) integrated by RK4, the hand moving freely;
- :class:`~prosthand.plants.mujoco_plant.MujocoPlant`: MuJoCo reading the same URDF, with
  an optional free object (the rod), its support and contacts with the fingertip pads.

Joint vectors are always in the :class:`~prosthand.model.Hand`'s joint order (Pinocchio's),
whatever order the engine keeps internally.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from ..errors import InputError
from ..model import Hand

__all__ = ["Plant", "substeps"]


def substeps(duration: float, timestep: float) -> int:
    """The number of plant steps of `timestep` s that make `duration` s (a whole number, to 1e-9).

    Raises:
        InputError: `duration` is not positive or not a whole number of plant steps.
    """
    n = duration / timestep
    if not (duration > 0 and math.isfinite(n)) or abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise InputError("duration", f"{duration!r} s is not a positive whole number of plant steps of "
                         f"{timestep:g} s", duration)
    return max(1, int(round(n)))


class Plant(ABC):
    """A simulated hand (and its surroundings) driven by joint torques.

    Attributes:
        name: Short name recorded with results ("pinocchio", "mujoco").
        nv: Number of joints.
        joint_names: The joints, in the order of every joint vector.
        timestep: The plant's own integration step, s; :meth:`step` takes whole multiples of it.
        effort: (nv,) the URDF's effort limits, N m.
        hand: The :class:`~prosthand.model.Hand` it simulates (names, digits, the true model).
    """

    name: str = "plant"
    nv: int
    joint_names: list[str]
    timestep: float
    effort: np.ndarray
    hand: Hand

    @abstractmethod
    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """Start over at t = 0 with joint angles `q` (nv,) rad and speeds `v` (nv,) rad/s (and the
        surroundings in their initial state)."""

    @abstractmethod
    def step(self, tau: np.ndarray, duration: float) -> None:
        """Advance `duration` s (a whole number of :attr:`timestep`) with the joint torque `tau` (nv,) N m held."""

    @property
    @abstractmethod
    def time(self) -> float:
        """Simulated time since :meth:`reset`, s."""

    @property
    @abstractmethod
    def q(self) -> np.ndarray:
        """(nv,) joint angles, rad (a copy)."""

    @property
    @abstractmethod
    def v(self) -> np.ndarray:
        """(nv,) joint speeds, rad/s (a copy)."""

    def fault(self) -> tuple[str, str | None] | None:
        """None, or (what went wrong, the digit or joint it concerns) for a state the plant cannot go on from
        (beyond a non-finite or too fast joint state, which the loop checks itself)."""
        return None
