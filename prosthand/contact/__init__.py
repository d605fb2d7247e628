"""Grasping with contact: the hand closes on the rod and holds it on the MuJoCo contact plant.

:func:`run_grasp` runs the scenario (approach, squeeze, release the support, hold) with the
:class:`GraspController` (the paper's adaptive law, a squeeze inside the friction cone, each
digit's adaptation frozen from its pad's first touch) and returns a :class:`GraspResult`.
"""

from .controller import GraspController
from .plan import GraspGeometry, grasp_geometry, grasp_plan
from .result import GraspResult
from .scenario import GraspConfig, joint_gains, load_grasp_config, run_grasp

__all__ = ["GraspConfig", "GraspController", "GraspGeometry", "GraspResult", "grasp_geometry", "grasp_plan",
           "joint_gains", "load_grasp_config", "run_grasp"]
