r"""Planar kinematics of the digits, eqs. (8)-(18): forward, inverse, Jacobian and its derivative.

Everything works on a :class:`~prosthand.dynamics.chain.PlanarChain` (read from the
URDF) and is vectorised: joint angles (N, n) in the chain's joint order, rad; a
single (n,) state is N = 1. Positions are in the chain's base plane P_0 (for the
paper's digits: x along the digit at q = 0, y its flexion side, metres), unless
the function says "hand frame".

Forward kinematics (eqs. 8-9, with the URDF's offsets):
``X + iY = sum_k L_k exp(i psi_k)``, psi_k the link-aligned angles, and the tip
orientation ``phi = theta_n = sum_k (s_k q_k + delta_k)``, the angle of the last link's
frame in the plane (q1 + q2 + q3 for a paper finger).

Inverse kinematics (eqs. 10-18): 2-link chains (the thumb) take (X, Y); 3-link
chains (the fingers) take (X, Y, phi) and solve links 1-2 for the wrist point
(X2, Y2) = (X, Y) - L3 (cos psi_3, sin psi_3) (eq. 16). The branch is the sign of
beta, the in-plane angle from link 1 to link 2 (q2 for the paper's digits):
``"up"`` beta <= 0 (the paper's thumb), ``"down"`` beta >= 0 (the paper's fingers).
Angles are returned wrapped to (-pi, pi]. A target out of reach raises
:class:`~prosthand.errors.WorkspaceError` with the digit, the target and the range.

Task space: (X, Y) for 2 links, (X, Y, phi) for 3, so the task Jacobian is square
(det = L1 L2 sin beta for the paper's digits).
"""

from __future__ import annotations

import math

import numpy as np

from ._arrays import batch
from .dynamics.chain import PlanarChain
from .errors import ChainError, InputError, WorkspaceError

__all__ = ["ELBOWS", "DEFAULT_ELBOW", "forward", "joint_points", "forward_hand", "pose_to_hand", "plane_to_hand",
           "inverse", "jacobian", "jacobian_dot", "task_dimension", "task_jacobian", "task_jacobian_dot", "elbow_of",
           "wrap"]

ELBOWS = ("up", "down")
DEFAULT_ELBOW = {2: "up", 3: "down"}  # the paper: thumb elbow up (q2 <= 0), fingers elbow down (q2 >= 0)
_REACH_TOL = 1e-12  # relative: |cos beta| up to 1 + this is round-off at the workspace boundary


def wrap(angle):
    """Angles wrapped to (-pi, pi], rad."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2 * np.pi)


def _psi(chain: PlanarChain, q: np.ndarray) -> np.ndarray:
    return np.cumsum(chain.joint_signs * q, axis=-1) + chain.link_offsets


def _theta(chain: PlanarChain, q: np.ndarray) -> np.ndarray:
    return np.cumsum(chain.joint_signs * q + chain.joint_offsets, axis=-1)


def joint_points(chain: PlanarChain, q) -> np.ndarray:
    """(N, n + 1, 2) joint origins (the first at the origin) and the tip, in P_0, m."""
    q = batch("q", q, chain.n)
    psi = _psi(chain, q)
    steps = chain.link_lengths[:, None] * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
    return np.concatenate([np.zeros((q.shape[0], 1, 2)), np.cumsum(steps, axis=1)], axis=1)


def forward(chain: PlanarChain, q) -> np.ndarray:
    """Fingertip pose in the plane, (N, 3): X, Y (m) in P_0 and orientation phi (rad, unwrapped)."""
    q = batch("q", q, chain.n)
    tip = joint_points(chain, q)[:, -1]
    return np.column_stack([tip, _theta(chain, q)[:, -1]])


def plane_to_hand(chain: PlanarChain, points, height: float | np.ndarray = 0.0) -> np.ndarray:
    """Points of P_0's plane in the hand frame, (N, 3) m.

    Args:
        chain: The chain.
        points: (N, 2) plane coordinates, m.
        height: Offset along the chain normal, m (scalar or (N,)).
    """
    points = batch("points", points, 2)
    local = np.column_stack([points, np.broadcast_to(height, points.shape[:1])])
    return chain.base_origin + local @ chain.base_rotation.T


def forward_hand(chain: PlanarChain, q) -> tuple[np.ndarray, np.ndarray]:
    """The fingertip frame's placement in the hand (root) frame.

    Returns:
        positions (N, 3), m, and rotations (N, 3, 3) (columns: the frame's axes in the hand frame).
    """
    q = batch("q", q, chain.n)
    return pose_to_hand(chain, forward(chain, q))


def pose_to_hand(chain: PlanarChain, pose) -> tuple[np.ndarray, np.ndarray]:
    """The fingertip frame's placement in the hand (root) frame for in-plane poses.

    Args:
        chain: The chain.
        pose: (N, 3) X, Y (m) in P_0 and the tip orientation phi (rad), as :func:`forward` gives them.

    Returns:
        positions (N, 3), m, and rotations (N, 3, 3) (columns: the frame's axes in the hand frame).
    """
    pose = batch("pose", pose, 3)
    positions = plane_to_hand(chain, pose[:, :2], float(np.sum(chain.axial_offsets)))
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    rz = np.zeros((pose.shape[0], 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
    return positions, chain.base_rotation @ rz @ chain.tip_rotation


def task_dimension(chain: PlanarChain) -> int:
    """2 (X, Y) for 2-link chains, 3 (X, Y, phi) for 3-link chains.

    Raises:
        ChainError: Other lengths have no square task space here.
    """
    if chain.n not in (2, 3):
        raise ChainError(f"digit '{chain.digit}': task-space kinematics are for 2- and 3-link chains, "
                         f"not {chain.n} links")
    return chain.n


def elbow_of(chain: PlanarChain, q) -> np.ndarray:
    """(N,) the branch of each state: ``"up"`` where beta < 0, else ``"down"``."""
    q = batch("q", q, chain.n)
    beta = wrap(np.diff(_psi(chain, q)[:, :2], axis=1)[:, 0])
    return np.where(beta < 0, "up", "down")


def inverse(chain: PlanarChain, target, elbow: str | None = None) -> np.ndarray:
    """Joint angles reaching `target` (eqs. 10-18).

    Args:
        chain: A 2- or 3-link chain.
        target: (N, 2) tip (X, Y) for 2 links, (N, 3) (X, Y, phi) for 3 links; m, rad.
        elbow: ``"up"`` or ``"down"``; default the paper's (up for 2 links, down for 3).

    Returns:
        (N, n) joint angles, rad, in (-pi, pi].

    Raises:
        WorkspaceError: A target's wrist point is out of reach (the first one is named).
        InputError: Bad shapes or an unknown elbow.
    """
    m = task_dimension(chain)
    target = batch("target", target, m)
    elbow = DEFAULT_ELBOW[chain.n] if elbow is None else elbow
    if elbow not in ELBOWS:
        raise InputError("elbow", f"expected 'up' or 'down', got {elbow!r}", elbow)
    L, offsets, signs = chain.link_lengths, chain.link_offsets, chain.joint_signs
    if L[0] <= 0 or L[1] <= 0:
        raise ChainError(f"digit '{chain.digit}': links 1 and 2 need non-zero lengths for inverse kinematics")
    wrist = target[:, :2].copy()
    if m == 3:
        psi3 = target[:, 2] + chain.link_angles[2]
        wrist -= L[2] * np.column_stack([np.cos(psi3), np.sin(psi3)])  # eq. (16)
    r2 = np.sum(wrist**2, axis=1)
    cos_beta = (r2 - L[0] ** 2 - L[1] ** 2) / (2 * L[0] * L[1])  # eq. (11)
    bad = np.abs(cos_beta) > 1 + _REACH_TOL
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        lo, hi = chain.reach()
        what = "wrist point" if m == 3 else "tip"
        raise WorkspaceError(chain.digit, target[i].tolist(), (lo, hi),
                             f"digit '{chain.digit}': target {np.array2string(target[i], precision=6)} (sample {i}) "
                             f"puts its {what} {math.sqrt(r2[i]):.6g} m from the base; reachable {lo:.6g} to "
                             f"{hi:.6g} m")
    beta = np.arccos(np.clip(cos_beta, -1.0, 1.0)) * (-1.0 if elbow == "up" else 1.0)  # eqs. (12), (17)
    psi1 = np.arctan2(wrist[:, 1], wrist[:, 0]) - np.arctan2(L[1] * np.sin(beta), L[0] + L[1] * np.cos(beta))
    q = np.empty((target.shape[0], chain.n))
    q[:, 0] = signs[0] * (psi1 - offsets[0])  # eqs. (15), (17)
    q[:, 1] = signs[1] * (beta - (offsets[1] - offsets[0]))
    if m == 3:  # eq. (18): phi = theta_3
        theta2 = np.cumsum(signs[:2] * q[:, :2] + chain.joint_offsets[:2], axis=1)[:, -1]
        q[:, 2] = signs[2] * (target[:, 2] - theta2 - chain.joint_offsets[2])
    return wrap(q)


def jacobian(chain: PlanarChain, q) -> np.ndarray:
    """(N, 3, n) d(X, Y, phi)/dq in P_0: m/rad for X, Y rows, 1 for phi."""
    q = batch("q", q, chain.n)
    points = joint_points(chain, q)
    arm = points[:, -1:, :] - points[:, :-1, :]  # tip minus joint origin, (N, n, 2)
    out = np.empty((q.shape[0], 3, chain.n))
    out[:, 0, :] = -chain.joint_signs * arm[..., 1]  # s_j z x (p - o_j)
    out[:, 1, :] = chain.joint_signs * arm[..., 0]
    out[:, 2, :] = chain.joint_signs
    return out


def jacobian_dot(chain: PlanarChain, q, v) -> np.ndarray:
    """(N, 3, n) time derivative of :func:`jacobian` along joint velocities v (N, n), rad/s."""
    q, v = batch("q", q, chain.n), batch("v", v, chain.n)
    w = np.cumsum(chain.joint_signs * v, axis=1)  # absolute angular rates of the links
    psi = _psi(chain, q)
    steps_dot = (chain.link_lengths * w)[..., None] * np.stack([-np.sin(psi), np.cos(psi)], axis=-1)
    point_dot = np.concatenate([np.zeros((q.shape[0], 1, 2)), np.cumsum(steps_dot, axis=1)], axis=1)
    arm_dot = point_dot[:, -1:, :] - point_dot[:, :-1, :]
    out = np.zeros((q.shape[0], 3, chain.n))
    out[:, 0, :] = -chain.joint_signs * arm_dot[..., 1]
    out[:, 1, :] = chain.joint_signs * arm_dot[..., 0]
    return out


def task_jacobian(chain: PlanarChain, q) -> np.ndarray:
    """(N, m, n) the square task Jacobian (rows X, Y for 2 links; X, Y, phi for 3)."""
    return jacobian(chain, q)[:, :task_dimension(chain), :]


def task_jacobian_dot(chain: PlanarChain, q, v) -> np.ndarray:
    """(N, m, n) time derivative of :func:`task_jacobian`."""
    return jacobian_dot(chain, q, v)[:, :task_dimension(chain), :]
