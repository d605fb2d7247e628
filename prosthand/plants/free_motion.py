"""The free-motion plant: Pinocchio's forward dynamics (``pin.aba``) integrated by classical RK4.

With the torque held over a control period the plant alone is not stiff (no damping, no
contact), so explicit RK4 with a few substeps per period is accurate to round-off on the
paper's motions; the same plant as the sampled path of :func:`prosthand.simulation.simulate`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._arrays import vector
from .._reading import expect_type
from ..errors import InputError
from ..model import Hand
from .base import Plant, substeps

__all__ = ["FreeMotionPlant"]


class FreeMotionPlant(Plant):
    """The hand `hand` (already perturbed, if wanted) moving without contact.

    Args:
        hand: The true model.
        timestep: RK4 step, s (default 2.5e-4 s).

    Raises:
        InputError: `hand` is not a Hand or `timestep` not a positive number.
    """

    name = "pinocchio"

    def __init__(self, hand: Hand, timestep: float = 2.5e-4) -> None:
        expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
        if isinstance(timestep, bool) or not isinstance(timestep, (int, float)) or not 0 < timestep < 1:
            raise InputError("timestep", f"expected a step in (0, 1) s, got {timestep!r}", timestep)
        self.hand, self.timestep = hand, float(timestep)
        self.nv, self.joint_names, self.effort = hand.nv, list(hand.joint_names), np.array(hand.effort)
        self._model, self._data = hand.model, hand.model.createData()
        self.reset(np.zeros(self.nv), np.zeros(self.nv))

    def reset(self, q, v) -> None:
        self._q, self._v = vector("q", q, self.nv).copy(), vector("v", v, self.nv).copy()
        self._t = 0.0

    def _accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return pin.aba(self._model, self._data, q, v, tau)

    def step(self, tau, duration: float) -> None:
        n, h = substeps(duration, self.timestep), self.timestep
        q, v = self._q, self._v
        for _ in range(n):
            a1 = self._accel(q, v, tau)
            v2 = v + 0.5 * h * a1
            a2 = self._accel(q + 0.5 * h * v, v2, tau)
            v3 = v + 0.5 * h * a2
            a3 = self._accel(q + 0.5 * h * v2, v3, tau)
            v4 = v + h * a3
            a4 = self._accel(q + h * v3, v4, tau)
            q = q + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        self._q, self._v, self._t = q, v, self._t + n * h

    @property
    def time(self) -> float:
        return self._t

    @property
    def q(self) -> np.ndarray:
        return self._q.copy()

    @property
    def v(self) -> np.ndarray:
        return self._v.copy()
