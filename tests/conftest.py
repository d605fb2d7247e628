"""Shared fixtures: the default hand, example-robot-data's files, seeded generators."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import prosthand


def erd_robots() -> Path:
    """example-robot-data's ``robots`` folder, found from the installed distribution's files."""
    dist = importlib.metadata.distribution("example-robot-data")
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "robots" in parts and parts[-1].endswith(".urdf"):
            root = Path(str(dist.locate_file(f)))
            return root.parents[len(parts) - parts.index("robots") - 2]
    raise FileNotFoundError("example-robot-data ships no robots/ folder")


DOUBLE_PENDULUM = erd_robots() / "double_pendulum_description" / "urdf" / "double_pendulum_simple.urdf"
ALLEGRO = erd_robots() / "allegro_hand_description" / "urdf" / "allegro_right_hand.urdf"


@pytest.fixture(scope="session")
def hand() -> prosthand.Hand:
    return prosthand.load_hand()


@pytest.fixture(scope="session")
def pendulum() -> prosthand.Hand:
    return prosthand.load_hand(DOUBLE_PENDULUM)


@pytest.fixture(scope="session")
def allegro() -> prosthand.Hand:
    with pytest.warns(prosthand.URDFWarning):
        return prosthand.load_hand(ALLEGRO, lenient_inertia=True)


@pytest.fixture
def rng() -> np.random.Generator:
    pin.seed(20110505)
    return np.random.default_rng(20110505)
