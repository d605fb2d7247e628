"""Pinocchio's standard inertial parameters, and their physical consistency.

Each moving body (one per joint) has ten parameters, in Pinocchio's order, about
the origin of its joint frame and in that frame's axes:

======  =====  ==========  ====================================================
index   name   unit        meaning
======  =====  ==========  ====================================================
0       m      kg          mass
1       mcx    kg m        first moment m c_x (c: centre of mass)
2       mcy    kg m        first moment m c_y
3       mcz    kg m        first moment m c_z
4       Ixx    kg m^2      inertia about the joint-frame origin (not the CoM)
5       Ixy    kg m^2      product (note: before Iyy)
6       Iyy    kg m^2
7       Ixz    kg m^2
8       Iyz    kg m^2
9       Izz    kg m^2
======  =====  ==========  ====================================================

Body k (0-based, in joint order) occupies entries ``10k .. 10k+9`` of the
hand's vector. This is the layout of ``pin.Inertia.toDynamicParameters()`` and
the column layout of ``pin.computeJointTorqueRegressor``.

A parameter vector is physically consistent when every body's pseudo-inertia

    J = [[ (tr(I)/2) 1 - I,  h ],
         [ h^T,              m ]],   h = m c,

is positive definite (Wensing, Kim, Slotine 2017): a positive mass, a positive
definite rotational inertia obeying the triangle inequality, and a centre of
mass that some positive mass density can produce.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InputError

__all__ = ["PARAMETER_NAMES", "pseudo_inertia", "BodyConsistency", "check_consistency"]

PARAMETER_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def pseudo_inertia(pi_body: np.ndarray) -> np.ndarray:
    """The (4, 4) pseudo-inertia matrix of one body's ten parameters (layout above), kg m^2 / kg m / kg.

    Pinocchio's ``PseudoInertia.FromDynamicParameters(pi).toMatrix()`` (the tests check it against
    the formula above); non-finite entries come out non-finite, never raised.

    Raises:
        InputError: `pi_body` is not ten numbers.
    """
    body = np.asarray(pi_body, dtype=float)
    if body.shape != (10,):
        raise InputError("pi_body", f"expected the ten parameters of one body, got shape {body.shape}", pi_body)
    return pin.PseudoInertia.FromDynamicParameters(body).toMatrix()


@dataclass(frozen=True)
class BodyConsistency:
    """Physical consistency of one body's parameters.

    Attributes:
        body: The body's name.
        min_eigenvalue: Smallest eigenvalue of the pseudo-inertia, kg m^2.
        consistent: ``min_eigenvalue > tol`` (see :func:`check_consistency`).
    """

    body: str
    min_eigenvalue: float
    consistent: bool


def check_consistency(pi: np.ndarray, body_names: list[str], *, rel_tol: float = 1e-12) -> list[BodyConsistency]:
    """Check each body's pseudo-inertia for positive definiteness.

    Args:
        pi: (10 n,) standard parameters (layout above).
        body_names: The n bodies' names.
        rel_tol: A body passes when its smallest pseudo-inertia eigenvalue exceeds
            ``rel_tol`` times its largest.

    Returns:
        One :class:`BodyConsistency` per body.

    Raises:
        InputError: A body's pseudo-inertia is not finite (a non-finite parameter, or one so
            large, e.g. 1e308, that tr(I)/2 overflows), naming the body and its entries.
    """
    out = []
    for k, name in enumerate(body_names):
        body = np.asarray(pi[10 * k:10 * k + 10], dtype=float)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused just below
            j = pseudo_inertia(body)
        if not np.all(np.isfinite(j)):
            worst = int(np.argmax(np.where(np.isfinite(body), np.abs(body), np.inf)))
            raise InputError("pi", f"body '{name}': its pseudo-inertia is not finite (largest entry "
                             f"pi[{10 * k + worst}] = {PARAMETER_NAMES[worst]} = {body[worst]:.6g}); expected "
                             "finite parameters of physical size", pi)
        # Scaled to unit size first: LAPACK's eigensolver squares entries, which overflows from ~1e154.
        scale = float(np.max(np.abs(j)))
        eig = np.linalg.eigvalsh(j / scale) * scale if scale > 0 else np.zeros(4)
        out.append(BodyConsistency(name, float(eig[0]), bool(eig[0] > rel_tol * max(abs(eig[-1]), 1e-300))))
    return out
