"""Controllers behind one interface (:class:`Controller`): adaptive (eqs. 34-39),
computed torque (eq. 31, known parameters) and PD (no model)."""

from .adaptive import AdaptiveController, RegressorDynamics
from .base import Controller, Gains, LinearPart, digit_groups, torque_jacobians, tracking_errors
from .computed_torque import ComputedTorqueController
from .pd import PDController

__all__ = ["Controller", "Gains", "LinearPart", "tracking_errors", "digit_groups", "torque_jacobians", "AdaptiveController", "RegressorDynamics",
           "ComputedTorqueController", "PDController"]
