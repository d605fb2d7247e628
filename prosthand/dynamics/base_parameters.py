"""Base inertial parameters of planar chains, and their linear map from Pinocchio's standard ones.

The dynamics of a planar chain (see :mod:`prosthand.dynamics.chain`) depend on each
link's inertial parameters only through three combinations per link, in the
link-aligned frame (x along the link vector, y across it, in the plane). With
M_{>k} = sum_{j>k} m_j the mass distal to link k, c_k the centre of mass and
l_k = |c_k| in the plane:

    ZZ_kR = Izz_k + m_k |c_k|^2 + M_{>k} L_k^2      (kg m^2; = Izz_k + m_k l_k^2 + M_{>k} L_k^2)
    MX_kR = m_k c_k,along  + M_{>k} L_k             (kg m;   = m_k l_k + M_{>k} L_k on the axis)
    MY_kR = m_k c_k,across                          (kg m;   zero when the CoM is on the link axis)

Izz_k is about the centre of mass; Izz_k + m_k |c_k|^2 is the link's inertia about
its joint axis. In vector form, with h_k the link's first moment about its joint
(in the plane) and l_k the link vector: ZZ_kR = I_k,axis + M_{>k} |l_k|^2 and
(MX_kR, MY_kR) = h_k + M_{>k} l_k, expressed along and across l_k. These are the
"lumped" link parameters of the classical planar-arm result (Appendix B of the
paper is cut off; docs/model.md, Appendix B, rebuilds it with the centre of mass on the axis).

When every centre of mass lies on its link axis the MY_kR vanish and (ZZ_kR,
MX_kR) per link is the base set: 2 n per chain, 28 for the paper's hand. Otherwise
MY_kR joins it (3 n); the 3 n set is the base set of Pinocchio's unrestricted 10 n
standard parameters (the standard regressor of the paper's hand has rank 42). The
set is identifiable (the stacked regressor over generic states has full column
rank) as long as the in-plane gravity is non-zero (it is what carries MX_1R and
MY_1R) and no link length but the last is zero.
Link-angle offsets gamma_k need no extra parameter: they are absorbed exactly by
working in link-aligned frames.

Layout: per chain, link by link, ``ZZ1R, MX1R[, MY1R], ZZ2R, ...``; names are
``"<digit>.ZZ<k>R"`` with k from 1.
"""

from __future__ import annotations

import numpy as np

from ..errors import ChainError
from .chain import PlanarChain

__all__ = ["ON_AXIS_TOL", "needs_lateral", "per_link", "link_parameters", "base_parameters",
           "base_parameter_names", "base_map", "pack", "unpack"]

ON_AXIS_TOL = 1e-12  # m: a centre of mass closer than this to its link axis is on it
_NAMES = ("ZZ", "MX", "MY")


def needs_lateral(chain: PlanarChain) -> bool:
    """True when some centre of mass of `chain` lies off its link axis (MY_kR needed)."""
    return bool(np.any(np.abs(chain.com_across) > ON_AXIS_TOL))


def per_link(chain: PlanarChain, lateral: bool | None = None) -> int:
    """Base parameters per link, 2 or 3: `lateral` None decides from the chain (see :func:`needs_lateral`).

    Raises:
        ChainError: `lateral` is False but a centre of mass is off its link axis.
    """
    if lateral is None:
        return 3 if needs_lateral(chain) else 2
    if not lateral and needs_lateral(chain):
        k = int(np.argmax(np.abs(chain.com_across)))
        raise ChainError(f"digit '{chain.digit}': the centre of mass of link {k + 1} ({chain.joint_names[k]}) is "
                         f"{chain.com_across[k]:.3g} m off its link axis; lateral=False would drop MY{k + 1}R")
    return 3 if lateral else 2


def link_parameters(chain: PlanarChain) -> np.ndarray:
    """(n, 3) the chain's true (ZZ_kR, MX_kR, MY_kR) per link, from its masses and geometry."""
    beyond = chain.mass_beyond
    zz = chain.inertia_about_joint + beyond * chain.link_lengths**2
    mx = chain.masses * chain.com_along + beyond * chain.link_lengths
    my = chain.masses * chain.com_across
    return np.column_stack([zz, mx, my])


def pack(params: np.ndarray, p: int) -> np.ndarray:
    """(n, 3) per-link parameters to the (p n,) base vector (p = 2 drops MY)."""
    return np.ascontiguousarray(np.asarray(params)[:, :p]).reshape(-1)


def unpack(base: np.ndarray, n: int, p: int) -> np.ndarray:
    """The (p n,) base vector to (n, 3) per-link parameters (MY = 0 when p = 2)."""
    out = np.zeros((n, 3))
    out[:, :p] = np.asarray(base, dtype=float).reshape(n, p)
    return out


def base_parameters(chain: PlanarChain, lateral: bool | None = None) -> np.ndarray:
    """(nb,) the chain's true base parameters, nb = 2 n or 3 n (layout in the module docstring)."""
    return pack(link_parameters(chain), per_link(chain, lateral))


def base_parameter_names(chain: PlanarChain, lateral: bool | None = None) -> list[str]:
    """The names of :func:`base_parameters`' entries, e.g. ``"index.ZZ1R"``."""
    p = per_link(chain, lateral)
    return [f"{chain.digit}.{_NAMES[i]}{k + 1}R" for k in range(chain.n) for i in range(p)]


def base_map(chain: PlanarChain, lateral: bool | None = None) -> np.ndarray:
    """(nb, 10 n) K with ``K @ pi_chain`` the base vector of the chain's bodies' standard parameters.

    ``pi_chain`` stacks the chain's bodies' ten standard parameters (layout of
    :mod:`prosthand.model.parameters`: about the joint frame's origin, in its axes) link
    by link. The map is exact for every pi (with lateral parameters) and, with 2 per
    link, for every pi whose centres of mass lie on the link axes.
    """
    n, p = chain.n, per_link(chain, lateral)
    k_map = np.zeros((n, 3, 10 * n))
    for k in range(n):
        x, y, normal = chain.plane_axes[k].T
        gamma = chain.link_angles[k]
        along = np.cos(gamma) * x + np.sin(gamma) * y  # link direction in joint k's frame
        across = np.cross(normal, along)
        col = 10 * k
        nx, ny, nz = normal  # I_axis = n^T I_O n over (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)
        k_map[k, 0, col + 4:col + 10] = (nx * nx, 2 * nx * ny, ny * ny, 2 * nx * nz, 2 * ny * nz, nz * nz)
        k_map[k, 1, col + 1:col + 4] = along
        k_map[k, 2, col + 1:col + 4] = across
        for j in range(k + 1, n):  # the distal masses lumped at link k's end
            k_map[k, 0, 10 * j] += chain.link_lengths[k] ** 2
            k_map[k, 1, 10 * j] += chain.link_lengths[k]
    return k_map[:, :p, :].reshape(n * p, 10 * n)
