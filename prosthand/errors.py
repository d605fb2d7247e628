"""The prosthand exception family.

Every error prosthand raises on purpose derives from :class:`ProsthandError`, so
``except ProsthandError`` catches all of them. Each specific class also derives
from the fitting built-in (mostly :class:`ValueError`), so code that already
catches ``ValueError`` keeps working. The classes carry the offending name and
value as attributes, and their messages say what was expected.

Errors of Pinocchio or numpy that reach prosthand's public functions through bad
input are a bug in prosthand's checks: please report them.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ProsthandError",
    "URDFError",
    "InputError",
    "WorkspaceError",
    "ChainError",
    "ConfigError",
    "SimulationError",
    "OutputError",
    "URDFWarning",
]


class ProsthandError(Exception):
    """Base class of every error prosthand raises on purpose."""


class URDFError(ProsthandError, ValueError):
    """A URDF that prosthand refuses to load.

    Attributes:
        path: The file (or ``"<string>"`` for XML given as text).
        element: The offending element, e.g. ``"joint 'index_mcp'"``, or ``None``.
        value: The offending value as written in the file, or ``None``.
    """

    def __init__(self, path: str, message: str, *, element: str | None = None,
                 value: Any = None) -> None:
        self.path = str(path)
        self.element = element
        self.value = value
        where = f"{self.path}: " + (f"{element}: " if element else "")
        super().__init__(where + message)


class InputError(ProsthandError, ValueError):
    """An array argument with the wrong shape or non-finite entries.

    Attributes:
        name: The argument's name (``"q"``, ``"v"``, ...).
        value: The offending value.
    """

    def __init__(self, name: str, message: str, value: Any = None) -> None:
        self.name = name
        self.value = value
        super().__init__(f"{name}: {message}")


class WorkspaceError(ProsthandError, ValueError):
    """A task-space target that a digit cannot reach.

    Attributes:
        digit: The digit's name.
        target: The requested target (plane coordinates, m).
        reach: ``(min, max)`` distance of the wrist point from the base, m.
    """

    def __init__(self, digit: str, target: Any, reach: tuple[float, float],
                 message: str) -> None:
        self.digit = digit
        self.target = target
        self.reach = reach
        super().__init__(message)


class ChainError(ProsthandError, ValueError):
    """A kinematic chain that the closed-form (planar) model cannot describe."""


class ConfigError(ProsthandError, ValueError):
    """An invalid configuration value (gains, plan, perturbation, option).

    Attributes:
        key: The configuration key, e.g. ``"gains.Lambda"``.
        value: The offending value.
    """

    def __init__(self, key: str, message: str, value: Any = None) -> None:
        self.key = key
        self.value = value
        super().__init__(f"{key}: {message}")


class SimulationError(ProsthandError, RuntimeError):
    """A simulation that had to stop: non-finite state or a blow-up.

    Attributes:
        time: Simulated time at which the fault was detected, s.
        joint: Name of the first offending joint, or ``None``.
        partial: The results up to the fault (a ``SimulationResult``) or ``None``.
    """

    def __init__(self, message: str, *, time: float, joint: str | None = None,
                 partial: Any = None) -> None:
        self.time = time
        self.joint = joint
        self.partial = partial
        super().__init__(message)


class OutputError(ProsthandError, OSError):
    """An output file or folder that cannot be written."""


class URDFWarning(UserWarning):
    """A URDF accepted with a remark: a physical inconsistency accepted on request (``lenient_inertia=True``),
    or elements prosthand does not know (listed once per file; the URDF's known extensions are silent)."""
