"""Computed torque (feedback linearisation, eq. 31) with known parameters: the ideal baseline.

    tau = M(q) (q_ddot_desired + u) + N(q, q_dot),   u = Kv e_dot + Kp e,

so that the error obeys e_ddot + Kv e_dot + Kp e = 0 exactly when the model is
the plant (eqs. 30-33, with the signs the extraction lost restored). With
Kp = Lambda^2 and Kv = 2 Lambda both error poles sit at -Lambda, the same
bandwidth as the adaptive law's filtered error. One RNEA call per evaluation.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..errors import InputError
from .base import DEFAULT_LAMBDA, Controller, _positive, digit_groups

__all__ = ["ComputedTorqueController"]


class InverseDynamics(Protocol):
    nv: int

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray: ...


class ComputedTorqueController(Controller):
    """tau = M (q_ddot_desired + Kv e_dot + Kp e) + C q_dot + g, with the given (known) model.

    Args:
        dynamics: The model believed to be the plant (e.g. the true ``Hand``).
        Lambda: (nv,) or scalar, 1/s: Kp = Lambda^2, Kv = 2 Lambda unless given.
        Kp: (nv,) or scalar, 1/s^2. Kv: (nv,) or scalar, 1/s.

    Raises:
        InputError: `dynamics` has no ``nv`` and ``inverse_dynamics``.
        ConfigError: A gain of the wrong length, not positive or above ``MAX_GAIN``.
    """

    name = "computed-torque"

    def __init__(self, dynamics: InverseDynamics, *, Lambda=DEFAULT_LAMBDA, Kp=None, Kv=None) -> None:
        if not (isinstance(getattr(dynamics, "nv", None), (int, np.integer))
                and callable(getattr(dynamics, "inverse_dynamics", None))):
            raise InputError("dynamics", "expected a model with nv and inverse_dynamics(q, v, a) (e.g. a "
                             f"prosthand.Hand), got {type(dynamics).__name__}", dynamics)
        self.dynamics = dynamics
        self.nv = dynamics.nv
        lam = _positive("gains.Lambda", Lambda, self.nv)
        self.Kp = lam**2 if Kp is None else _positive("gains.Kp", Kp, self.nv)
        self.Kv = 2.0 * lam if Kv is None else _positive("gains.Kv", Kv, self.nv)
        self.state_names = []
        # the law is decoupled by digit: cheap Jacobians (a model without digits is one coupled digit)
        digits = getattr(dynamics, "digits", None) or {"all": tuple(range(self.nv))}
        self._groups = digit_groups(digits, self.nv)

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        a = q_ddot_desired + self.Kv * (q_dot_desired - v) + self.Kp * (q_desired - q)
        return self.dynamics.inverse_dynamics(q, v, a), state
