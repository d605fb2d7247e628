"""Plants: the simulated hand a controller drives, behind one interface (:class:`Plant`).

:class:`FreeMotionPlant` is Pinocchio's forward dynamics (the hand alone);
:class:`MujocoPlant` is MuJoCo reading the same URDF, with the rod, its support and the
fingertip contacts. :func:`run_sampled` runs any controller on any plant with sampled
control (zero-order hold), giving a :class:`~prosthand.simulation.SimulationResult`.
"""

from .base import Plant
from .free_motion import FreeMotionPlant
from .loop import run_sampled

__all__ = ["Plant", "FreeMotionPlant", "MujocoPlant", "Rod", "ContactSample", "run_sampled"]

_MUJOCO_NAMES = ("ContactSample", "MujocoPlant", "Rod")


def __getattr__(name: str):
    """The MuJoCo plant's names, imported on first use (importing mujoco costs about 0.2 s, which a run
    without contact need not pay)."""
    if name in _MUJOCO_NAMES:
        from . import mujoco_plant

        return getattr(mujoco_plant, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
