"""Controllers behind one interface (:class:`Controller`, its contract in :mod:`prosthand.control.base`):
adaptive (eqs. 34-39), computed torque (eq. 31, known parameters) and PD (no model)."""

from .adaptive import AdaptiveController, RegressorDynamics
from .base import DEFAULT_GAMMA_INV, DEFAULT_KD, DEFAULT_LAMBDA, Controller, Gains, LinearPart, digit_groups, torque_jacobians, tracking_errors
from .computed_torque import ComputedTorqueController
from .pd import PDController
from .natural import NaturalAdaptiveController
from .composite import CompositeGradientController, CompositeNaturalController

__all__ = ["DEFAULT_LAMBDA", "DEFAULT_KD", "DEFAULT_GAMMA_INV", "Controller", "Gains", "LinearPart", "tracking_errors", "digit_groups", "torque_jacobians", "AdaptiveController", "RegressorDynamics",
           "ComputedTorqueController", "PDController",
           "NaturalAdaptiveController", "CompositeGradientController", "CompositeNaturalController"]
