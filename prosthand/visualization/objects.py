"""Static objects placed in a scene next to the hand: boxes and spheres.

Positions are in the hand's root frame (the palm frame for the default hand,
REP-103: X along the fingers, Z toward which they curl), in metres; colours are
RGBA in [0, 1]. The objects are frozen dataclasses; their constructors check
their arguments and raise :class:`~prosthand.errors.InputError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Union

import numpy as np
import pinocchio as pin

from ..errors import InputError

__all__ = ["Box", "Sphere", "SceneObject", "PAPER_ROD", "CORNER_SIGNS"]

CORNER_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
"""(8, 3) the corners of the cube [-1, 1]^3."""


def _floats(owner: str, field: str, value, n: int) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{owner}.{field}", f"expected {n} numbers, got {value!r}", value) from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise InputError(f"{owner}.{field}", f"expected {n} finite numbers, got {value!r}", value)
    return values


def _check_name(kind: str, name: str) -> None:
    # The name becomes a node of meshcat's scene tree, whose paths are separated by '/'.
    if not isinstance(name, str) or not name or "/" in name:
        raise InputError(f"{kind}.name", f"expected a non-empty name without '/', got {name!r}", name)


def _check_rgba(owner: str, rgba) -> tuple[float, ...]:
    values = _floats(owner, "rgba", rgba, 4)
    if not all(0.0 <= v <= 1.0 for v in values):
        raise InputError(f"{owner}.rgba", f"expected red, green, blue, alpha in [0, 1], got {values}", rgba)
    return values


@dataclass(frozen=True)
class Box:
    """A box.

    Attributes:
        name: Its name in the scene tree (no ``/``).
        size: (3,) edge lengths along the box's own x, y, z axes, m, all > 0.
        centre: (3,) centre in the hand's root frame, m.
        rpy: (3,) orientation in the root frame, URDF roll-pitch-yaw
            (R = Rz(yaw) Ry(pitch) Rx(roll)), rad.
        rgba: (4,) colour and opacity in [0, 1].
    """

    name: str
    size: tuple[float, float, float]
    centre: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.30, 0.55, 0.35, 1.0)

    def __post_init__(self) -> None:
        _check_name("Box", self.name)
        owner = f"Box '{self.name}'"
        size = _floats(owner, "size", self.size, 3)
        if min(size) <= 0:
            raise InputError(f"{owner}.size", f"expected three edge lengths > 0 m, got {size}", self.size)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "centre", _floats(owner, "centre", self.centre, 3))
        object.__setattr__(self, "rpy", _floats(owner, "rpy", self.rpy, 3))
        object.__setattr__(self, "rgba", _check_rgba(owner, self.rgba))

    def placement(self) -> np.ndarray:
        """(4, 4) homogeneous transform of the box frame in the root frame (m)."""
        transform = np.eye(4)
        transform[:3, :3] = pin.rpy.rpyToMatrix(*self.rpy)
        transform[:3, 3] = self.centre
        return transform

    def corners(self) -> np.ndarray:
        """(8, 3) corners in the root frame, m."""
        local = 0.5 * CORNER_SIGNS * np.array(self.size)
        transform = self.placement()
        return local @ transform[:3, :3].T + transform[:3, 3]


@dataclass(frozen=True)
class Sphere:
    """A sphere.

    Attributes:
        name: Its name in the scene tree (no ``/``).
        radius: m, > 0.
        centre: (3,) centre in the hand's root frame, m.
        rgba: (4,) colour and opacity in [0, 1].
    """

    name: str
    radius: float
    centre: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.85, 0.35, 0.30, 1.0)

    def __post_init__(self) -> None:
        _check_name("Sphere", self.name)
        owner = f"Sphere '{self.name}'"
        (radius,) = _floats(owner, "radius", (self.radius,) if np.ndim(self.radius) == 0 else self.radius, 1)
        if radius <= 0:
            raise InputError(f"{owner}.radius", f"expected a radius > 0 m, got {radius}", self.radius)
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "centre", _floats(owner, "centre", self.centre, 3))
        object.__setattr__(self, "rgba", _check_rgba(owner, self.rgba))

    def placement(self) -> np.ndarray:
        """(4, 4) homogeneous transform of the sphere's centre in the root frame (m)."""
        transform = np.eye(4)
        transform[:3, 3] = self.centre
        return transform

    def corners(self) -> np.ndarray:
        """(8, 3) corners of the sphere's axis-aligned bounding box in the root frame, m."""
        return np.array(self.centre) + self.radius * CORNER_SIGNS


SceneObject = Union[Box, Sphere]

# The target rod of the paper's Figure 7 (docs/model.md, The target rod: paper size, chosen pose): its long
# axis is Y_G, and the paper's final fingertips pinch it, the fingers' at X = 0.045 m on one
# side, the thumb's at X = 0.035 m on the other, all at Z = 0.060 m.
PAPER_ROD = Box("rod", size=(0.010, 0.100, 0.010), centre=(0.040, 0.030, 0.060))
