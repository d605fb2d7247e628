"""prosthand's pseudo-inertia (Pinocchio's pin.PseudoInertia) against the textbook formula, the consistency
verdicts against its eigenvalues, and the continuous-joint refusal."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import prosthand
import prosthand.models
from prosthand.model import check_consistency, pseudo_inertia


def _textbook(pi_body: np.ndarray) -> np.ndarray:
    """J = [[tr(I)/2 1 - I, h], [h^T, m]] (Wensing, Kim, Slotine 2017), I about the frame origin, h = m c."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = pi_body
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    out = np.zeros((4, 4))
    out[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    out[:3, 3] = out[3, :3] = hx, hy, hz
    out[3, 3] = m
    return out


def _physical_body(rng: np.random.Generator) -> np.ndarray:
    """Ten parameters of a body made of five point masses (a density exists: physical by construction)."""
    body = pin.Inertia.Zero()
    for _ in range(5):
        body += pin.Inertia(rng.uniform(0.001, 0.05), rng.normal(0, 0.03, 3), np.zeros((3, 3)))
    return body.toDynamicParameters()


def test_pseudo_inertia_is_the_second_moment_matrix_of_point_masses(rng):
    for _ in range(50):
        masses, points = rng.uniform(0.001, 0.05, 5), rng.normal(0, 0.03, (5, 3))
        body = pin.Inertia.Zero()
        for m, p in zip(masses, points):
            body += pin.Inertia(m, p, np.zeros((3, 3)))
        homogeneous = np.column_stack([points, np.ones(5)])
        expected = (homogeneous * masses[:, None]).T @ homogeneous
        np.testing.assert_allclose(pseudo_inertia(body.toDynamicParameters()), expected, rtol=1e-12, atol=1e-18)


def test_pseudo_inertia_equals_the_textbook_formula_on_random_physical_bodies(rng):
    for _ in range(200):
        pi_body = _physical_body(rng)
        ours, theirs = pseudo_inertia(pi_body), _textbook(pi_body)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-15 * np.max(np.abs(theirs)))
        assert np.linalg.eigvalsh(ours)[0] > 0  # a physical body: positive definite


def test_pseudo_inertia_equals_the_textbook_formula_on_the_hands_bodies(hand, allegro):
    for model in (hand, allegro):
        pi = model.parameters()
        for k in range(model.nv):
            body = pi[10 * k:10 * k + 10]
            theirs = _textbook(body)
            np.testing.assert_allclose(pseudo_inertia(body), theirs, rtol=0, atol=1e-15 * np.max(np.abs(theirs)))


def test_consistency_verdicts_follow_the_textbook_eigenvalues(rng):
    """Perturbed bodies, some non-physical: the verdict is the sign of the pseudo-inertia's eigenvalues."""
    bodies = [_physical_body(rng) * (1 + rng.normal(0, 0.5, 10)) for _ in range(100)]
    verdicts = check_consistency(np.concatenate(bodies), [f"b{k}" for k in range(100)])
    expected = [np.linalg.eigvalsh(_textbook(b))[0] > 1e-12 * np.abs(np.linalg.eigvalsh(_textbook(b))).max()
                for b in bodies]
    assert [v.consistent for v in verdicts] == expected
    assert 0 < sum(expected) < 100  # both kinds drawn


def test_a_continuous_joint_is_refused_naming_the_joint_the_file_and_the_fix():
    path = prosthand.models.find("double_pendulum_continuous")
    with pytest.raises(prosthand.URDFError) as info:
        prosthand.load_hand(path)
    message = str(info.value)
    assert str(path) in message and "joint 'joint1'" in message
    assert "nq = 2 coordinates for nv = 1 speed" in message and 'type="revolute"' in message
    assert info.value.path == str(path) and info.value.value == "continuous"


def test_the_natural_laws_batched_pseudo_inertias_are_pinocchios(rng, hand):
    """prosthand.control.natural builds its (n, 4, 4) pseudo-inertias by hand (batched, in the law's loop):
    the same matrices as pin.PseudoInertia, on the hand's bodies and on perturbed, non-physical ones."""
    from prosthand.control.natural import parameters_from_pseudo_inertias, pseudo_inertias

    pi = np.concatenate([hand.parameters(), np.concatenate([_physical_body(rng) * (1 + rng.normal(0, 0.5, 10))
                                                             for _ in range(20)])])
    batched = pseudo_inertias(pi)
    for k in range(pi.size // 10):
        np.testing.assert_allclose(batched[k], pseudo_inertia(pi[10 * k:10 * k + 10]), rtol=0,
                                   atol=1e-15 * np.abs(batched[k]).max())
    np.testing.assert_allclose(parameters_from_pseudo_inertias(batched), pi, rtol=0, atol=1e-15 * np.abs(pi).max())
