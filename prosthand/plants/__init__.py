"""Plants: the simulated hand a controller drives, behind one interface (:class:`Plant`).

:class:`FreeMotionPlant` is Pinocchio's forward dynamics (the hand alone);
:class:`MujocoPlant` is MuJoCo reading the same URDF, with the rod, its support and the
fingertip contacts. :func:`run_sampled` runs any controller on any plant with sampled
control (zero-order hold), giving a :class:`~prosthand.simulation.SimulationResult`.
"""

from .base import Plant
from .free_motion import FreeMotionPlant
from .loop import run_sampled
from .mujoco_plant import ContactSample, MujocoPlant, Rod

__all__ = ["Plant", "FreeMotionPlant", "MujocoPlant", "Rod", "ContactSample", "run_sampled"]
