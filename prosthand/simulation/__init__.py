"""Closed-loop simulation: the Pinocchio plant, the IMEX integrator, results and their files."""

from .plant import Disturbance, Perturbation, PlantOptions, perturbed_hand
from .result import ERROR_BOUND_DEG, JointMetrics, SimulationResult
from .simulator import SampledControlWarning, SimulationOptions, check_simulation, sampled_stability, simulate

__all__ = ["simulate", "check_simulation", "SimulationOptions", "SimulationResult", "JointMetrics", "ERROR_BOUND_DEG",
           "PlantOptions", "Perturbation", "Disturbance", "perturbed_hand", "sampled_stability",
           "SampledControlWarning"]
