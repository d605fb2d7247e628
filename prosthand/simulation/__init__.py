"""Closed-loop simulation: the Pinocchio plant, the IMEX integrator (and scipy's Radau as a reference), the
closed loop's right-hand side for a user's own integrator (:class:`ClosedLoop`), the tabulated reference
(:class:`ReferenceTable`, ``plan.tabulate()``), results and their files."""

from .closed_loop import ClosedLoop
from .plant import Disturbance, Perturbation, PlantOptions, perturbed_hand
from .reference import ReferenceTable
from .result import ERROR_BOUND_DEG, JointMetrics, SimulationResult
from .simulator import METHODS, SampledControlWarning, SimulationOptions, check_simulation, sampled_stability, simulate

__all__ = ["simulate", "check_simulation", "SimulationOptions", "SimulationResult", "JointMetrics", "ERROR_BOUND_DEG",
           "PlantOptions", "Perturbation", "Disturbance", "perturbed_hand", "sampled_stability",
           "SampledControlWarning", "ClosedLoop", "ReferenceTable", "METHODS"]
