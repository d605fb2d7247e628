"""Shared fixtures: the default hand, example-robot-data's files, seeded generators."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import prosthand
import prosthand.models

DOUBLE_PENDULUM = prosthand.models.find("double_pendulum_simple")  # example-robot-data's, by name
ALLEGRO = prosthand.models.find("allegro_right_hand")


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
