"""prosthand: dynamics and adaptive control of a five-fingered prosthetic hand, from one URDF.

The hand of Chen, Naidu and Schoen (2011) is ``urdf/prosthand.urdf``; Pinocchio
computes its dynamics, the paper's closed-form model is cross-checked against
it, and the paper's adaptive controller runs on it. SI units and radians
throughout the API; frames follow ROS REP-103.
"""

from .errors import (ChainError, ConfigError, InputError, OutputError, ProsthandError, SimulationError,
                     URDFError, URDFWarning, WorkspaceError)

__version__ = "0.1.0"

_LAZY = {"Hand", "load_hand", "default_urdf_path"}  # Pinocchio is imported on first use, not by `import prosthand`


def __getattr__(name: str):
    if name in _LAZY:
        from . import model

        return getattr(model, name)
    if name == "models":  # prosthand.models.find(...) after a bare `import prosthand`
        import importlib

        return importlib.import_module(".models", __name__)
    raise AttributeError(f"module 'prosthand' has no attribute '{name}'")

__all__ = [
    "Hand", "load_hand", "default_urdf_path",
    "ProsthandError", "URDFError", "InputError", "WorkspaceError", "ChainError", "ConfigError",
    "SimulationError", "OutputError", "URDFWarning",
]
