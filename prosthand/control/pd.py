"""PD control without a model: the naive baseline.

    tau = Kp e + Kd e_dot

Defaults Kp = K_D Lambda and Kd = K_D: exactly the adaptive law's feedback
K_D r with the model term Y pi_hat removed, so the comparison isolates what
the model (and its adaptation) buys. Gravity is not compensated.
"""

from __future__ import annotations

import numpy as np

from .base import DEFAULT_KD, DEFAULT_LAMBDA, Controller, _check_count, _positive

__all__ = ["PDController"]


class PDController(Controller):
    """tau = Kp (q_desired - q) + Kd (q_dot_desired - q_dot).

    Args:
        nv: Number of joints.
        Kp: (nv,) or scalar, N m/rad (default 0.1 = K_D Lambda, docs/model.md, Gains).
        Kd: (nv,) or scalar, N m s/rad (default 0.01 = K_D).

    Raises:
        InputError: `nv` is not a positive integer.
        ConfigError: A gain of the wrong length, not positive or above ``MAX_GAIN``.
    """

    name = "pd"

    def __init__(self, nv: int, *, Kp=DEFAULT_KD * DEFAULT_LAMBDA, Kd=DEFAULT_KD) -> None:
        _check_count("nv", nv)
        self.nv = nv
        self.Kp = _positive("gains.Kp", Kp, nv)
        self.Kd = _positive("gains.Kd", Kd, nv)
        self.state_names = []

    def output(self, t, q, v, q_desired, q_dot_desired, q_ddot_desired, state):
        return self.Kp * (q_desired - q) + self.Kd * (q_dot_desired - v), state

    def feedback_gains(self):
        return np.diag(self.Kp), np.diag(self.Kd)
