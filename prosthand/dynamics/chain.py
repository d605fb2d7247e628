"""Planar serial chains read from a loaded :class:`~prosthand.model.Hand`.

A digit whose revolute joints all have parallel axes moves in planes normal to
those axes, and its dynamics are those of a planar chain. This module reads, from
the Hand's Pinocchio model (never from a second copy of the numbers), what the
closed-form model needs: link vectors, joint-zero offsets, masses, centres of
mass, inertias about the axis and the gravity vector, all in the chain's plane.

Planar frames. Every joint k gets a planar frame P_k, rigidly attached to the
body it moves: its origin is the joint frame's origin, its z axis the chain
normal n (the first joint's axis; a joint whose axis is antiparallel to n has
sign s_k = -1), and its x axis the first joint-frame axis after the one most
aligned with n, cyclically, projected normal to n (joint axis +z: x; +x: y;
+y: z). The chain's base frame P_0 is P_1 at q_1 = 0, fixed in the hand. The
frames are related by in-plane rotations only:

    theta_k = sum_{j<=k} (s_j q_j + delta_j)        (absolute angle of P_k in P_0, rad)

with delta_k the joint-zero offset (delta_1 = 0 by construction). Link k's
vector to the next joint origin (or to the fingertip frame for the last link)
has, in P_k, length L_k and angle gamma_k in the plane, and an along-axis part
(``axial_offsets``) that moves nothing. The link-aligned angle is
psi_k = theta_k + gamma_k, and the centre of mass is given along and across the
link vector. Along-axis offsets of joints and centres of mass do not enter the
dynamics of rotations about parallel axes (velocities lie in the plane, and
gravity's along-axis part does no work), so they are kept only for kinematics in
the hand frame.

A chain that branches, has a prismatic joint, or has an axis that is not
parallel to the first one is refused with :class:`~prosthand.errors.ChainError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ChainError
from ..model import Hand

__all__ = ["PlanarChain", "planar_chains", "planar_chain", "PARALLEL_TOL"]

PARALLEL_TOL = 1e-9  # |1 - |n . a|| above this: the axes are not parallel (rad^2 of misalignment / 2)


@dataclass(frozen=True, eq=False)
class PlanarChain:
    """One digit as a planar serial chain of revolute joints (SI units, radians).

    Arrays have one entry per link (root to tip) unless stated; they are read-only.

    Attributes:
        digit: The digit's name (a key of ``Hand.digits``).
        joint_names: The chain's joints, root to tip.
        joint_indices: Their indices into the hand's q (and v, tau).
        n: Number of links.
        tip_frame: Name of the fingertip frame on the last link.
        joint_signs: (n,) +1 where the joint's axis is the chain normal, -1 where antiparallel.
        link_lengths: (n,) L_k, in-plane length of link k's vector to the next joint
            origin (last link: to the fingertip frame), m.
        link_angles: (n,) gamma_k, that vector's angle in P_k, rad.
        axial_offsets: (n,) that vector's component along the chain normal, m.
        joint_offsets: (n,) delta_k, angle of P_k in P_{k-1} at q_k = 0, rad (delta_1 = 0).
        masses: (n,) m_k, kg.
        com_along: (n,) centre of mass along the link vector (l_k in the paper), m.
        com_across: (n,) centre of mass across it, in the plane (normal x link direction), m.
        inertia_zz: (n,) inertia about the centre of mass, about the chain normal (Izz_k), kg m^2.
        gravity: (2,) gravity in P_0's plane, m/s^2 (its along-axis part does no work).
        base_rotation: (3, 3) columns: P_0's x, y and normal axes in the hand (root) frame.
        base_origin: (3,) P_0's origin (joint 1's origin) in the hand frame, m.
        tip_rotation: (3, 3) orientation of the fingertip frame in P_n.
        plane_axes: (n, 3, 3) columns: P_k's x, y, normal in joint k's own frame
            (used to map standard parameters to the plane).
    """

    digit: str
    joint_names: tuple[str, ...]
    joint_indices: tuple[int, ...]
    n: int
    tip_frame: str
    joint_signs: np.ndarray
    link_lengths: np.ndarray
    link_angles: np.ndarray
    axial_offsets: np.ndarray
    joint_offsets: np.ndarray
    masses: np.ndarray
    com_along: np.ndarray
    com_across: np.ndarray
    inertia_zz: np.ndarray
    gravity: np.ndarray
    base_rotation: np.ndarray
    base_origin: np.ndarray
    tip_rotation: np.ndarray
    plane_axes: np.ndarray

    def __post_init__(self) -> None:
        for name in ("joint_signs", "link_lengths", "link_angles", "axial_offsets", "joint_offsets", "masses",
                     "com_along", "com_across", "inertia_zz", "gravity", "base_rotation", "base_origin",
                     "tip_rotation", "plane_axes"):
            array = np.array(getattr(self, name), dtype=float)
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @property
    def link_offsets(self) -> np.ndarray:
        """(n,) psi_k - (sum of s_j q_j, j <= k): the link-aligned angles at q = 0, rad."""
        return np.cumsum(self.joint_offsets) + self.link_angles

    @property
    def mass_beyond(self) -> np.ndarray:
        """(n,) total mass of the links distal to link k (sum_{j>k} m_j), kg."""
        return np.concatenate([np.cumsum(self.masses[::-1])[::-1][1:], [0.0]])

    @property
    def inertia_about_joint(self) -> np.ndarray:
        """(n,) inertia of link k alone about its joint axis, Izz_k + m_k |c_k|^2, kg m^2."""
        return self.inertia_zz + self.masses * (self.com_along**2 + self.com_across**2)

    def reach(self) -> tuple[float, float]:
        """(min, max) distance from joint 1 to the wrist point (the origin of the last link for
        a 3-link chain, the tip for a 2-link chain) that the first two links can span, m."""
        l1, l2 = float(self.link_lengths[0]), float(self.link_lengths[1]) if self.n > 1 else 0.0
        return abs(l1 - l2), l1 + l2


def _plane_axes(normal: np.ndarray) -> np.ndarray:
    """(3, 3) columns x, y, normal: x is the cyclic successor of the axis most aligned with
    `normal`, projected normal to it; y = normal x x (so angles are counter-clockwise about it)."""
    k = int(np.argmax(np.abs(normal)))
    x = np.eye(3)[(k + 1) % 3]
    x = x - normal * float(normal @ x)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(normal, x), normal])


def _joint_axis(hand: Hand, joint: int, digit: str) -> np.ndarray:
    """The unit rotation axis of revolute `joint` in its own frame; ChainError for anything else."""
    jmodel = hand.model.joints[joint]
    name = hand.model.names[joint]
    if jmodel.nv != 1:
        raise ChainError(f"digit '{digit}': joint '{name}' has {jmodel.nv} degrees of freedom; "
                         "a planar chain needs one revolute axis per joint")
    jdata = jmodel.createData()
    jmodel.calc(jdata, pin.neutral(hand.model))
    motion = np.asarray(jdata.S).reshape(6)
    linear, angular = motion[:3], motion[3:]
    if np.linalg.norm(angular) < 1e-12 or np.linalg.norm(linear) > 1e-12:
        raise ChainError(f"digit '{digit}': joint '{name}' is prismatic ({jmodel.shortname()}); "
                         "a planar chain of the closed-form model has revolute joints only")
    return angular / np.linalg.norm(angular)


def _serial_joints(hand: Hand, digit: str) -> list[int]:
    """The digit's Pinocchio joint ids root to tip; ChainError if it branches or starts off the root."""
    joints = [i + 1 for i in hand.digits[digit]]  # q index -> joint id (one coordinate per joint)
    for k, j in enumerate(joints):
        parent = hand.model.parents[j]
        expected = 0 if k == 0 else joints[k - 1]
        if parent != expected:
            raise ChainError(f"digit '{digit}': joint '{hand.model.names[j]}' hangs from "
                             f"'{hand.model.names[parent]}', not from '{hand.model.names[expected]}'; "
                             "the closed-form model needs a serial chain from the root")
    return joints


def _in_plane(axes: np.ndarray, vector: np.ndarray) -> tuple[float, float, float]:
    """`vector` (joint frame) in planar frame `axes`: (length in the plane, angle, along-axis part)."""
    x, y, z = axes.T @ vector
    return math.hypot(x, y), math.atan2(y, x), float(z)


def planar_chain(hand: Hand, digit: str) -> PlanarChain:
    """Read one digit of `hand` as a :class:`PlanarChain`.

    Args:
        hand: The loaded hand.
        digit: A key of ``hand.digits``.

    Raises:
        ChainError: The digit is not a serial chain of parallel revolute joints from the root
            (the message names the digit and the joint).
    """
    if digit not in hand.digits:
        raise ChainError(f"'{digit}' is not a digit of {hand.urdf_path}; digits: {list(hand.digits)}")
    model = hand.model
    joints = _serial_joints(hand, digit)
    placements = [model.jointPlacements[j] for j in joints]
    axes = [_joint_axis(hand, j, digit) for j in joints]
    normal_1 = axes[0]
    frames, signs, offsets = [], [], []
    for k, (j, axis) in enumerate(zip(joints, axes)):
        if k == 0:
            normal = normal_1
        else:  # the chain normal seen from joint k: rotations about it leave it unchanged
            normal = placements[k].rotation.T @ frames[k - 1][:, 2]
        alignment = float(normal @ axis)
        if abs(1.0 - abs(alignment)) > PARALLEL_TOL:
            angle = math.degrees(math.acos(min(1.0, abs(alignment))))
            raise ChainError(f"digit '{digit}': joint '{model.names[j]}' turns about an axis {angle:.3g} deg "
                             f"from the axis of '{model.names[joints[0]]}'; a planar chain needs parallel axes")
        signs.append(1.0 if alignment > 0 else -1.0)
        frame = _plane_axes(normal / np.linalg.norm(normal))
        frames.append(frame)
        if k == 0:
            offsets.append(0.0)
        else:
            relative = frames[k - 1].T @ placements[k].rotation @ frame  # P_k in P_{k-1}: a rotation about z
            offsets.append(math.atan2(relative[1, 0], relative[0, 0]))
    tip = model.frames[hand.frame_id(hand.fingertip_frames[digit])]  # the link's, when a joint has its name
    ends = [placements[k + 1].translation for k in range(len(joints) - 1)] + [tip.placement.translation]
    links = [_in_plane(frames[k], np.asarray(ends[k])) for k in range(len(joints))]
    inertias = [model.inertias[j] for j in joints]
    along, across = [], []
    for k, inertia in enumerate(inertias):
        c = frames[k].T @ np.asarray(inertia.lever)
        gamma = links[k][1]
        along.append(math.cos(gamma) * c[0] + math.sin(gamma) * c[1])
        across.append(-math.sin(gamma) * c[0] + math.cos(gamma) * c[1])
    base_rotation = placements[0].rotation @ frames[0]
    return PlanarChain(
        digit=digit,
        joint_names=tuple(model.names[j] for j in joints),
        joint_indices=tuple(hand.digits[digit]),
        n=len(joints),
        tip_frame=hand.fingertip_frames[digit],
        joint_signs=np.array(signs),
        link_lengths=np.array([link[0] for link in links]),
        link_angles=np.array([link[1] for link in links]),
        axial_offsets=np.array([link[2] for link in links]),
        joint_offsets=np.array(offsets),
        masses=np.array([inertia.mass for inertia in inertias]),
        com_along=np.array(along),
        com_across=np.array(across),
        inertia_zz=np.array([frames[k][:, 2] @ np.asarray(inertia.inertia) @ frames[k][:, 2]
                             for k, inertia in enumerate(inertias)]),
        gravity=(base_rotation.T @ np.asarray(model.gravity.linear))[:2],
        base_rotation=base_rotation,
        base_origin=np.array(placements[0].translation),
        tip_rotation=frames[-1].T @ tip.placement.rotation,
        plane_axes=np.array(frames),
    )


def planar_chains(hand: Hand) -> dict[str, PlanarChain]:
    """Every digit of `hand` as a :class:`PlanarChain`, in ``hand.digits`` order.

    Raises:
        ChainError: A digit is not a serial chain of parallel revolute joints.
    """
    return {digit: planar_chain(hand, digit) for digit in hand.digits}
