"""Planar kinematics against Pinocchio's frames and Jacobians, inverse kinematics round trips, reach errors."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from prosthand import InputError, WorkspaceError
from prosthand import kinematics as kin
from prosthand.dynamics import planar_chains
from prosthand.planning import PAPER

from test_closed_form import states, twisted  # noqa: F401 (fixture)

N = 1000


@pytest.fixture(params=["hand", "pendulum", "twisted"])
def model(request):
    return request.getfixturevalue(request.param)


def pinocchio_tip(hand, chain, q, v):
    """Fingertip placement and LOCAL_WORLD_ALIGNED Jacobian and its time variation, projected on the plane."""
    model, data = hand.model, hand.model.createData()
    fid, idx, axes = model.getFrameId(chain.tip_frame), list(chain.joint_indices), chain.base_rotation
    out = {"p": [], "R": [], "J": [], "Jdot": []}
    for i in range(q.shape[0]):
        full_q, full_v = np.zeros(hand.nq), np.zeros(hand.nv)
        full_q[idx], full_v[idx] = q[i], v[i]
        pin.forwardKinematics(model, data, full_q, full_v)
        pin.computeJointJacobiansTimeVariation(model, data, full_q, full_v)
        pin.updateFramePlacements(model, data)
        out["p"].append(data.oMf[fid].translation.copy())
        out["R"].append(data.oMf[fid].rotation.copy())
        for key, jac in (("J", pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)),
                         ("Jdot", pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED))):
            jac = jac[:, idx]
            linear = axes.T @ jac[:3]
            np.testing.assert_allclose(linear[2], 0.0, atol=1e-14)  # the tip moves in the plane
            out[key].append(np.vstack([linear[:2], axes[:, 2] @ jac[3:]]))
    return {k: np.array(x) for k, x in out.items()}


def test_forward_kinematics_and_jacobians_match_pinocchio(model, rng):
    q, v, _, _ = states(model, rng, N)
    for chain in planar_chains(model).values():
        cq, cv = q[:, list(chain.joint_indices)], v[:, list(chain.joint_indices)]
        ref = pinocchio_tip(model, chain, cq, cv)
        position, rotation = kin.forward_hand(chain, cq)
        np.testing.assert_allclose(position, ref["p"], rtol=0, atol=1e-15)
        np.testing.assert_allclose(rotation, ref["R"], rtol=0, atol=1e-14)
        np.testing.assert_allclose(kin.jacobian(chain, cq), ref["J"], rtol=0, atol=1e-14)
        np.testing.assert_allclose(kin.jacobian_dot(chain, cq, cv), ref["Jdot"], rtol=0, atol=1e-14)
        # The plane's pose and the hand frame agree: the tip in P_0 mapped to the hand frame.
        pose = kin.forward(chain, cq)
        np.testing.assert_allclose(kin.plane_to_hand(chain, pose[:, :2], chain.axial_offsets.sum()), position,
                                   atol=1e-15)


def test_paper_forward_kinematics(hand, rng):
    """Eqs. (8) and (9): X = L1 c1 + L2 c12 (+ L3 c123), phi = q1 + q2 (+ q3)."""
    for chain in planar_chains(hand).values():
        q = rng.uniform(-2, 2, (N, chain.n))
        t = np.cumsum(q, axis=1)
        expected = np.column_stack([np.cos(t) @ chain.link_lengths, np.sin(t) @ chain.link_lengths, t[:, -1]])
        np.testing.assert_allclose(kin.forward(chain, q), expected, rtol=0, atol=1e-16 + 1e-15 * np.abs(t).max())


def _task(chain, q):
    return kin.forward(chain, q)[:, :kin.task_dimension(chain)]


@pytest.mark.parametrize("elbow", kin.ELBOWS)
def test_inverse_then_forward(model, rng, elbow):
    q, _, _, _ = states(model, rng, N)
    for chain in planar_chains(model).values():
        target = _task(chain, q[:, list(chain.joint_indices)])
        solution = kin.inverse(chain, target, elbow)
        assert np.all(np.abs(solution) <= math.pi)
        assert set(kin.elbow_of(chain, solution)) <= {elbow}
        reached = _task(chain, solution)
        if target.shape[1] == 3:
            reached[:, 2] = target[:, 2] + kin.wrap(reached[:, 2] - target[:, 2])
        np.testing.assert_allclose(reached, target, rtol=0, atol=1e-14)


def test_forward_then_inverse(model, rng):
    q, _, _, _ = states(model, rng, N)
    for chain in planar_chains(model).values():
        cq = q[:, list(chain.joint_indices)]
        psi = np.cumsum(chain.joint_signs * cq, axis=1) + chain.link_offsets
        cq = cq[np.abs(np.sin(psi[:, 1] - psi[:, 0])) > 1e-3]  # away from singular postures
        branch = kin.elbow_of(chain, cq)
        for elbow in kin.ELBOWS:
            rows = branch == elbow
            back = kin.inverse(chain, _task(chain, cq[rows]), elbow)
            np.testing.assert_allclose(kin.wrap(back - cq[rows]), 0.0, atol=1e-12)


def test_paper_start_postures(hand):
    """docs/model.md's start angles (deg), Table 1: the thumb elbow up, the fingers elbow down."""
    chains = planar_chains(hand)
    expected = {"thumb": (89.48, -59.48), "index": (25.14, 33.15, 16.71), "little": (17.56, 59.29, -1.85)}
    for name, angles in expected.items():
        target = PAPER.digits[name]
        q = kin.inverse(chains[name], target.task_start()[None], target.elbow)[0]
        np.testing.assert_allclose(np.degrees(q), angles, atol=0.006)
    thumb = kin.inverse(chains["thumb"], [[0.035, 0.060]], "up")[0]
    assert thumb[1] <= 0  # elbow up is q2 <= 0
    # eq. (12) and (15) literally
    x, y, (l1, l2) = 0.035, 0.060, chains["thumb"].link_lengths
    q2 = -math.acos((x**2 + y**2 - l1**2 - l2**2) / (2 * l1 * l2))
    q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    np.testing.assert_allclose(thumb, [q1, q2], atol=1e-15)


def test_workspace_errors(hand, pendulum):
    thumb, index = planar_chains(hand)["thumb"], planar_chains(hand)["index"]
    with pytest.raises(WorkspaceError) as info:
        kin.inverse(thumb, [[0.05, 0.06], [0.09, 0.0]])
    error = info.value
    assert error.digit == "thumb" and error.target == [0.09, 0.0] and error.reach == pytest.approx((0.0, 0.08))
    assert "thumb" in str(error) and "sample 1" in str(error) and "0.08" in str(error)
    assert isinstance(error, ValueError)
    with pytest.raises(WorkspaceError, match=r"digit 'index'.*wrist point 0.1\d* m"):
        kin.inverse(index, [[0.13, 0.0, 0.0]])  # the wrist point at 0.1 m > 0.08 m
    inner = planar_chains(pendulum)["joint"]
    with pytest.raises(WorkspaceError, match=r"reachable 0.1 to 0.3 m") as info:
        kin.inverse(inner, [[0.0, 0.05]])
    assert info.value.reach == pytest.approx((0.1, 0.3))
    with pytest.raises(InputError, match="elbow"):
        kin.inverse(thumb, [[0.05, 0.06]], "sideways")
    with pytest.raises(InputError, match=r"target: expected shape \(N, 3\)"):
        kin.inverse(index, [[0.05, 0.06]])


def test_boundary_of_the_workspace_is_reachable(hand):
    """A target exactly at full stretch is reachable (round-off does not make it an error)."""
    thumb = planar_chains(hand)["thumb"]
    angle = 0.3
    q = kin.inverse(thumb, [[0.08 * math.cos(angle), 0.08 * math.sin(angle)]])
    np.testing.assert_allclose(q[0], [angle, 0.0], atol=1e-7)
