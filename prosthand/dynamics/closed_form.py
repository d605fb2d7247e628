r"""The closed-form dynamics of planar chains (the paper's Appendix A, corrected, for any n).

For a chain read by :mod:`prosthand.dynamics.chain`, with link-aligned absolute
angles psi_k = sum_{j<=k} s_j q_j + psi0_k, absolute rates w = B v (B_kj = s_j
for j <= k, else 0) and the base parameters (ZZ_k, MX_k, MY_k) of
:mod:`prosthand.dynamics.base_parameters`, the kinetic energy is 1/2 w^T D w with

    D_kk = ZZ_k,
    D_ij = L_i (MX_j cos(psi_j - psi_i) - MY_j sin(psi_j - psi_i))           (i < j),

and the potential energy is -sum_k g . R(psi_k) (MX_k, MY_k). With
F_ij = dD_ij/dpsi_j = -L_i (MX_j sin(psi_j - psi_i) + MY_j cos(psi_j - psi_i))
for i < j and F_ji = -F_ij, the Christoffel symbols of D give, in the absolute
angles, C~_ij = F_ij w_j (i != j), C~_ii = 0 (so C~ w has entries
sum_j F_ij w_j^2, and D_dot - 2 C~ is skew-symmetric), and

    G~_k = MX_k (g_x sin psi_k - g_y cos psi_k) + MY_k (g_x cos psi_k + g_y sin psi_k).

Since psi is affine in q, the joint-space quantities follow by congruence:

    M(q) = B^T D B,   C(q, v) = B^T C~(psi, B v) B,   G(q) = B^T G~.

For the paper's thumb (2 links, psi = (q1, q1 + q2), g = (0, -g)) this is
M11 = ZZ1 + ZZ2 + 2 L1 MX2 cos q2, C v = -L1 MX2 sin q2 (2 q1' q2' + q2'^2, -q1'^2)
(sign convention: C v is on the left-hand side), G1 = g (MX1 cos q1 + MX2 cos(q1 + q2)).
Everything is linear in (ZZ, MX, MY), which gives the Slotine-Li regressor
Y(q, v, vr, ar) (base parameters) with Y pi_b = M ar + C(q, v) vr + G.

The chain functions are vectorised: states (N, n) in, (N, n, n) or (N, n) out
(a single (n,) state is treated as N = 1). :class:`ClosedFormHand` assembles the
digits into a whole-hand backend with :class:`~prosthand.model.Hand`'s methods.
"""

from __future__ import annotations

import numpy as np

from .._arrays import batch, vector
from ..errors import ChainError, InputError
from ..model import Hand
from . import base_parameters as bp
from .chain import PlanarChain, planar_chains

__all__ = ["mass_matrix", "coriolis_matrix", "coriolis_vector", "gravity", "slotine_li_regressor",
           "base_parameters", "ClosedFormHand"]

base_parameters = bp.base_parameters


# ------------------------------------------------------------------------------------------------
# Kernels on stacked arrays: L, off, s (b, n) geometry; g (b, 2); P (b, n, 3) = (ZZ, MX, MY);
# states (b, n). b is the batch (states of one chain, or chains at one state, or both broadcast).
# ------------------------------------------------------------------------------------------------

def _upper(n: int) -> np.ndarray:
    return np.triu(np.ones((n, n)), 1)


def _rev_rows(x: np.ndarray) -> np.ndarray:
    """A^T x over axis -2 (A lower-triangular ones): row m becomes sum_{i >= m} x_i."""
    return np.cumsum(x[..., ::-1, :], axis=-2)[..., ::-1, :]


def _congruence(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """B^T x B for (b, n, n) x, B = A diag(s)."""
    y = _rev_rows(x)
    y = np.cumsum(y[..., ::-1], axis=-1)[..., ::-1]
    return y * s[..., :, None] * s[..., None, :]


def _relative(psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of psi_j - psi_i, (b, n, n) indexed [i, j]."""
    phi = psi[..., None, :] - psi[..., :, None]
    return np.cos(phi), np.sin(phi)


def _kinetic(L, P, cos, sin):
    """D (with its diagonal) and the antisymmetric F, (b, n, n)."""
    n = L.shape[-1]
    up = _upper(n)
    mx, my = P[..., None, :, 1], P[..., None, :, 2]
    d_up = up * L[..., :, None] * (mx * cos - my * sin)
    f_up = -up * L[..., :, None] * (mx * sin + my * cos)
    d = d_up + np.swapaxes(d_up, -1, -2)
    d[..., range(n), range(n)] = P[..., 0]
    return d, f_up - np.swapaxes(f_up, -1, -2)


def _gravity_abs(psi, g, P):
    """G~ (b, n): gravity torques about each link's absolute angle."""
    gx, gy = g[..., 0:1], g[..., 1:2]
    sn, cs = np.sin(psi), np.cos(psi)
    return P[..., 1] * (gx * sn - gy * cs) + P[..., 2] * (gx * cs + gy * sn)


def _mass(L, off, s, P, q):
    psi = np.cumsum(s * q, axis=-1) + off
    d, _ = _kinetic(L, P, *_relative(psi))
    return _congruence(d, s)


def _coriolis(L, off, s, P, q, v):
    psi = np.cumsum(s * q, axis=-1) + off
    _, f = _kinetic(L, P, *_relative(psi))
    w = np.cumsum(s * v, axis=-1)
    return _congruence(f * w[..., None, :], s)


def _gravity(off, s, g, P, q):
    psi = np.cumsum(s * q, axis=-1) + off
    return s * np.cumsum(_gravity_abs(psi, g, P)[..., ::-1], axis=-1)[..., ::-1]


def _regressor(L, off, s, g, q, v, vr, ar):
    """Slotine-Li regressor (b, n, 3 n), columns (ZZ_1, MX_1, MY_1, ZZ_2, ...)."""
    n = q.shape[-1]
    psi = np.cumsum(s * q, axis=-1) + off
    w, wr, alpha = np.cumsum(s * v, axis=-1), np.cumsum(s * vr, axis=-1), np.cumsum(s * ar, axis=-1)
    ww = w * wr
    cos, sin = _relative(psi)
    up = _upper(n)
    lu = up * L[..., :, None]
    a_j, ww_j = alpha[..., None, :], ww[..., None, :]
    y_mx = lu * (cos * a_j - sin * ww_j)  # rows i < j
    y_my = -lu * (sin * a_j + cos * ww_j)
    la, lw = (L * alpha)[..., :, None], (L * ww)[..., :, None]
    gx, gy = g[..., 0:1], g[..., 1:2]
    sn, cs = np.sin(psi), np.cos(psi)
    diag = range(n), range(n)
    y_mx[(...,) + tuple(diag)] = (up * (la * cos + lw * sin)).sum(axis=-2) + gx * sn - gy * cs
    y_my[(...,) + tuple(diag)] = (up * (lw * cos - la * sin)).sum(axis=-2) + gx * cs + gy * sn
    y_zz = np.zeros_like(y_mx)
    y_zz[(...,) + tuple(diag)] = alpha
    y = np.stack([y_zz, y_mx, y_my], axis=-1)  # (b, n, n, 3)
    y = s[..., :, None, None] * np.cumsum(y[..., ::-1, :, :], axis=-3)[..., ::-1, :, :]
    return y.reshape(y.shape[:-2] + (3 * n,))


# ------------------------------------------------------------------------------------------------
# One chain, many states
# ------------------------------------------------------------------------------------------------

def _geometry(chain: PlanarChain):
    return (chain.link_lengths[None, :], chain.link_offsets[None, :], chain.joint_signs[None, :],
            chain.gravity[None, :])


def _params(chain: PlanarChain, base) -> np.ndarray:
    """(1, n, 3) per-link parameters: the chain's own, or those of a (2n,) or (3n,) base vector."""
    if base is None:
        return bp.link_parameters(chain)[None]
    base = np.asarray(base, dtype=float)
    if base.shape not in ((2 * chain.n,), (3 * chain.n,)):
        raise InputError("base", f"expected {2 * chain.n} or {3 * chain.n} base parameters for digit "
                         f"'{chain.digit}', got shape {base.shape}", base)
    vector("base", base, base.size)
    return bp.unpack(base, chain.n, base.size // chain.n)[None]


def mass_matrix(chain: PlanarChain, q, base=None) -> np.ndarray:
    """Joint-space inertia matrices M(q) of `chain`.

    Args:
        chain: The planar chain.
        q: (N, n) joint angles, rad (or (n,)).
        base: Optional (2n,) or (3n,) base parameters (default: the chain's own).

    Returns:
        (N, n, n) symmetric positive definite matrices, kg m^2.
    """
    q = batch("q", q, chain.n)
    L, off, s, _ = _geometry(chain)
    return _mass(L, off, s, _params(chain, base), q)


def coriolis_matrix(chain: PlanarChain, q, v, base=None) -> np.ndarray:
    """Christoffel Coriolis matrices C(q, v), (N, n, n), N m s/rad; q, v (N, n) in rad, rad/s.

    M_dot - 2 C is skew-symmetric, and C(q, v) w is symmetric in (v, w).
    """
    q, v = batch("q", q, chain.n), batch("v", v, chain.n)
    L, off, s, _ = _geometry(chain)
    return _coriolis(L, off, s, _params(chain, base), q, v)


def coriolis_vector(chain: PlanarChain, q, v, base=None) -> np.ndarray:
    """Coriolis and centrifugal torques c = C(q, v) v, (N, n), N m; q, v (N, n) in rad, rad/s."""
    q, v = batch("q", q, chain.n), batch("v", v, chain.n)
    L, off, s, _ = _geometry(chain)
    return np.einsum("bij,bj->bi", _coriolis(L, off, s, _params(chain, base), q, v), v)


def gravity(chain: PlanarChain, q, base=None) -> np.ndarray:
    """Generalised gravity G(q), (N, n), N m; q (N, n) in rad."""
    q = batch("q", q, chain.n)
    _, off, s, g = _geometry(chain)
    return _gravity(off, s, g, _params(chain, base), q)


def slotine_li_regressor(chain: PlanarChain, q, v, vr, ar, lateral: bool | None = None) -> np.ndarray:
    """Slotine-Li regressor in base parameters, (N, n, nb).

    ``Y @ base_parameters(chain, lateral)`` equals M(q) ar + C(q, v) vr + G(q).

    Args:
        chain: The planar chain.
        q, v: (N, n) joint angles (rad) and velocities (rad/s).
        vr, ar: (N, n) reference velocities (rad/s) and accelerations (rad/s^2).
        lateral: Include MY_kR (3 per link); None decides from the chain.
    """
    q, v = batch("q", q, chain.n), batch("v", v, chain.n)
    vr, ar = batch("vr", vr, chain.n), batch("ar", ar, chain.n)
    p = bp.per_link(chain, lateral)
    L, off, s, g = _geometry(chain)
    y = _regressor(L, off, s, g, q, v, vr, ar)
    return y.reshape(y.shape[:-1] + (chain.n, 3))[..., :p].reshape(y.shape[:-1] + (chain.n * p,))


# ------------------------------------------------------------------------------------------------
# The whole hand
# ------------------------------------------------------------------------------------------------

class _StackedRegressor:
    """The whole hand's Slotine-Li regressor as one sparse linear map of a few trigonometric features.

    Before the congruence B^T, every entry of the regressor is a sum of terms
    ``coefficient * feature`` with constant coefficients (L_i, g, 1) and the features
    ``cos|sin(psi_j - psi_i) * (alpha_r|w wr)_(i|j)``, ``cos|sin psi_j`` and ``alpha_r_j``; B^T
    only sums rows with signs. Every feature is a product of three factors, a cosine
    of a linear function of q and two linear functions of (v, vr, ar) (the missing
    ones equal to 1), so Y is a sum over precomputed (entry, factors, coefficient)
    triplets: one linear map of the state, one cosine, three gathers and one
    ``np.bincount`` for all the digits at once (chains stacked, padded to the
    longest with sign-0 links), instead of a few hundred small-array operations.
    """

    def __init__(self, chains: list[PlanarChain], nv: int, p: int) -> None:
        k, n = len(chains), max(c.n for c in chains)
        first, second = np.triu_indices(n, 1)  # pairs (i, j), i < j
        npair, kn = first.size, k * n
        self.nv, self.k, self.n, self.npair = nv, k, n, npair
        offsets = np.zeros((k, n))  # padding links: no joint, zero angle
        for a, c in enumerate(chains):
            offsets[a, :c.n] = c.link_offsets
        # state_map: concat(q, v, vr, ar, 1) @ state_map = y = (angles, 0, w, wr, alpha_r, 1), with the
        # absolute rates w = B v (per chain, padded) and angles = (psi_j - psi_i per pair, the same - pi/2,
        # psi_j, psi_j - pi/2) minus psi0 per chain, so that one cos gives the cosines and sines of the
        # relative and absolute link angles, and cos(0) = 1.
        absolute = np.zeros((nv, k, n))  # q -> psi - psi0: gather, signs and cumulative sum
        for a, c in enumerate(chains):
            for j in range(c.n):
                absolute[np.asarray(c.joint_indices[:j + 1]), a, j] = c.joint_signs[:j + 1]
        diff = np.zeros((n, npair))
        diff[second, np.arange(npair)], diff[first, np.arange(npair)] = 1.0, -1.0
        angle_map = np.hstack([diff, diff, np.eye(n), np.eye(n)])
        quarter = np.concatenate([np.zeros(npair), np.full(npair, -np.pi / 2), np.zeros(n), np.full(n, -np.pi / 2)])
        width = angle_map.shape[1]
        n_angles = k * width
        self.n_cos = n_angles + 1  # the angles and the constant 0
        self.angle_shift = np.append((offsets @ angle_map + quarter).reshape(-1), 0.0)
        w0, wr0, alpha0, one = self.n_cos, self.n_cos + kn, self.n_cos + 2 * kn, self.n_cos + 3 * kn
        self.state_map = np.zeros((4 * nv + 1, one + 1))
        self.state_map[:nv, :n_angles] = np.einsum("zaj,jc->zac", absolute, angle_map).reshape(nv, -1)
        for block in range(3):
            rows = slice((block + 1) * nv, (block + 2) * nv)
            self.state_map[rows, w0 + block * kn:w0 + (block + 1) * kn] = absolute.reshape(nv, -1)
        self.state_map[4 * nv, one] = 1.0
        # the same from (q, v, r, ar) with r = vr - v (the adaptive law's filtered error)
        self.tracking_map = self.state_map.copy()
        self.tracking_map[nv:2 * nv] += self.state_map[2 * nv:3 * nv]
        self._one = np.ones(1)

        def pair_feature(trig: int, rate: int, a: int, pair: int) -> tuple[int, int, int]:
            """cos|sin (trig 0|1) of pair's relative angle times alpha_i, alpha_j, ww_i or ww_j (rate 0-3)."""
            link = a * n + (first if rate in (0, 2) else second)[pair]
            return (a * width + trig * npair + pair,) + ((alpha0 + link, one) if rate < 2 else (w0 + link, wr0 + link))

        def link_feature(trig: int, a: int, j: int) -> tuple[int, int, int]:  # cos psi_j, sin psi_j, alpha_r_j
            return (a * width + 2 * npair + trig * n + j, one, one) if trig < 2 else (n_angles, alpha0 + a * n + j, one)

        rows, feats, coefs = [], [], []
        col0 = 0
        for a, c in enumerate(chains):
            length, (gx, gy) = c.link_lengths, c.gravity

            def add(row: int, link: int, kind: int, feature: tuple[int, int, int], coef: float) -> None:
                if kind < p and coef != 0.0:
                    for m in range(row + 1):  # B^T: row m collects the rows r >= m, times s_m
                        rows.append(c.joint_indices[m])
                        feats.append(feature)
                        coefs.append((col0 + p * link + kind, coef * c.joint_signs[m]))

            for pair, (i, j) in enumerate(zip(first, second)):
                if j >= c.n:
                    continue
                li = length[i]
                add(i, j, 1, pair_feature(0, 1, a, pair), li)  # MX_j in row i: L_i cos alpha_j
                add(i, j, 1, pair_feature(1, 3, a, pair), -li)  # - L_i sin ww_j
                add(i, j, 2, pair_feature(1, 1, a, pair), -li)  # MY_j in row i
                add(i, j, 2, pair_feature(0, 3, a, pair), -li)
                add(j, j, 1, pair_feature(0, 0, a, pair), li)  # MX_j in row j: L_i cos alpha_i
                add(j, j, 1, pair_feature(1, 2, a, pair), li)  # + L_i sin ww_i
                add(j, j, 2, pair_feature(1, 0, a, pair), -li)  # MY_j in row j
                add(j, j, 2, pair_feature(0, 2, a, pair), li)
            for j in range(c.n):  # gravity and ZZ
                add(j, j, 1, link_feature(1, a, j), gx)
                add(j, j, 1, link_feature(0, a, j), -gy)
                add(j, j, 2, link_feature(0, a, j), gx)
                add(j, j, 2, link_feature(1, a, j), gy)
                add(j, j, 0, link_feature(2, a, j), 1.0)
            col0 += p * c.n
        self.nb = col0
        self.dst = np.array([r * col0 + col for r, (col, _) in zip(rows, coefs)], dtype=int)
        self.cos_index, self.factor1, self.factor2 = (np.array(x, dtype=int) for x in zip(*feats))
        self.coef = np.array([coef for _, coef in coefs])

    def __call__(self, q: np.ndarray, v: np.ndarray, vr: np.ndarray, ar: np.ndarray) -> np.ndarray:
        return self._evaluate(np.concatenate((q, v, vr, ar, self._one)) @ self.state_map)

    def tracking(self, q: np.ndarray, v: np.ndarray, r: np.ndarray, ar: np.ndarray) -> np.ndarray:
        """The same with vr = v + r."""
        return self._evaluate(np.concatenate((q, v, r, ar, self._one)) @ self.tracking_map)

    def _evaluate(self, y: np.ndarray) -> np.ndarray:
        cosines = np.cos(y[:self.n_cos] + self.angle_shift)
        weights = self.coef * cosines[self.cos_index] * y[self.factor1] * y[self.factor2]
        return np.bincount(self.dst, weights=weights, minlength=self.nv * self.nb).reshape(self.nv, self.nb)


class ClosedFormHand:
    """The closed-form backend: every digit of a :class:`~prosthand.model.Hand` as a planar chain.

    It has the Hand's query methods with the same shapes (single states, (nv,) in),
    computed from the closed form of each digit and assembled block-diagonally,
    and its parameters are the base parameters (see
    :mod:`prosthand.dynamics.base_parameters`), digit by digit in ``digits`` order.

    Args:
        hand: The loaded hand; every joint must belong to a planar digit.
        lateral: None: 3 parameters per link (with MY_kR) if some centre of mass is off
            its link axis, else 2 (28 for the paper's hand); True: always 3; False: 2
            (refused if a centre of mass is off its axis).
        base: Optional (n_parameters,) base vector to use instead of the hand's
            (see :meth:`with_parameters`).

    Raises:
        ChainError: A digit is not planar, or the digits do not cover every joint.
    """

    def __init__(self, hand: Hand, lateral: bool | None = None, *, base=None) -> None:
        self.hand = hand
        self.chains = planar_chains(hand)
        covered = sorted(i for c in self.chains.values() for i in c.joint_indices)
        if covered != list(range(hand.nv)):
            raise ChainError(f"{hand.urdf_path}: the digits cover joints {covered}, not all of 0..{hand.nv - 1}")
        if lateral is None:
            lateral = any(bp.needs_lateral(c) for c in self.chains.values())
        self.lateral = bool(lateral)
        self.per_link = 3 if self.lateral else 2
        for c in self.chains.values():
            bp.per_link(c, self.lateral)  # refuses lateral=False with an off-axis centre of mass
        self.nq = self.nv = hand.nv
        self.joint_names = list(hand.joint_names)
        self.digits = dict(hand.digits)
        self._names = [name for c in self.chains.values() for name in bp.base_parameter_names(c, self.lateral)]
        self._setup_stack()
        true = np.concatenate([bp.base_parameters(c, self.lateral) for c in self.chains.values()])
        self._base = true if base is None else vector("base", base, true.size)
        self._base.setflags(write=False)
        self._stack_params = self._stacked_parameters(self._base)

    def _setup_stack(self) -> None:
        """Pad every chain to the longest one (massless links of zero length reading index nv of
        an extended state) so that all digits are evaluated in one stacked kernel call."""
        chains = list(self.chains.values())
        n_max, nv, k = max(c.n for c in chains), self.nv, len(chains)
        self._n_max = n_max
        self._idx = np.full((k, n_max), nv)
        self._L, self._off = np.zeros((k, n_max)), np.zeros((k, n_max))
        self._s, self._g = np.ones((k, n_max)), np.array([c.gravity for c in chains])
        self._valid = np.zeros((k, n_max), dtype=bool)
        for a, c in enumerate(chains):
            self._idx[a, :c.n] = c.joint_indices
            self._L[a, :c.n], self._off[a, :c.n], self._s[a, :c.n] = c.link_lengths, c.link_offsets, c.joint_signs
            self._valid[a, :c.n] = True
        # Flat scatter map of the stacked (k, n_max, n_max) blocks into (nv, nv).
        a_idx, r_idx, c_idx = np.nonzero(self._valid[:, :, None] & self._valid[:, None, :])
        self._mm_src = np.ravel_multi_index((a_idx, r_idx, c_idx), (k, n_max, n_max))
        self._mm_dst = np.ravel_multi_index((self._idx[a_idx, r_idx], self._idx[a_idx, c_idx]), (nv, nv))
        self._vec_dst = self._idx[self._valid]
        self._regressor = _StackedRegressor(chains, nv, self.per_link)
        self._nb = self._regressor.nb

    def _stacked_parameters(self, base: np.ndarray) -> np.ndarray:
        out = np.zeros((len(self.chains), self._n_max, 3))
        start = 0
        for a, c in enumerate(self.chains.values()):
            size = self.per_link * c.n
            out[a, :c.n] = bp.unpack(base[start:start + size], c.n, self.per_link)
            start += size
        return out

    def _gather(self, x: np.ndarray) -> np.ndarray:
        return np.append(x, 0.0)[self._idx]

    def _scatter_matrix(self, stacked: np.ndarray) -> np.ndarray:
        out = np.zeros(self.nv * self.nv)
        out[self._mm_dst] = stacked.reshape(-1)[self._mm_src]
        return out.reshape(self.nv, self.nv)

    def _scatter_vector(self, stacked: np.ndarray) -> np.ndarray:
        out = np.empty(self.nv)
        out[self._vec_dst] = stacked[self._valid]
        return out

    # parameters ---------------------------------------------------------------------------------
    @property
    def n_parameters(self) -> int:
        """Number of base parameters, nb (28 for the paper's hand)."""
        return self._nb

    def parameters(self) -> np.ndarray:
        """(nb,) the base parameter vector this backend computes with (the hand's true one by default)."""
        return self._base.copy()

    def parameter_names(self) -> list[str]:
        """The nb parameter names, e.g. ``"index.ZZ1R"`` (kg m^2) or ``"index.MX1R"`` (kg m)."""
        return list(self._names)

    def base_map(self) -> np.ndarray:
        """(nb, 10 nv) K: ``K @ hand.parameters()`` is the base vector of the standard parameters.

        For every standard pi whose bodies keep their centres of mass on the link axes
        (any pi when ``lateral``), ``slotine_li_regressor(...) @ (K @ pi)`` equals
        ``hand.slotine_li_regressor(...) @ pi``.
        """
        out = np.zeros((self._nb, 10 * self.nv))
        row = 0
        for c in self.chains.values():
            block = bp.base_map(c, self.lateral)
            cols = np.concatenate([np.arange(10 * j, 10 * j + 10) for j in c.joint_indices])
            out[row:row + block.shape[0], cols] = block
            row += block.shape[0]
        return out

    def with_parameters(self, base) -> "ClosedFormHand":
        """A new ClosedFormHand computing with the (nb,) base vector `base` (same chains)."""
        return ClosedFormHand(self.hand, self.lateral, base=base)

    # dynamics -------------------------------------------------------------------------------------
    def _check(self, **arrays) -> list[np.ndarray]:
        return [vector(name, x, self.nv) for name, x in arrays.items()]

    def _mass(self, q: np.ndarray) -> np.ndarray:
        return _mass(self._L, self._off, self._s, self._stack_params, self._gather(q))

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), (nv, nv), kg m^2, block-diagonal over the digits; q (nv,) rad."""
        (q,) = self._check(q=q)
        return self._scatter_matrix(self._mass(q))

    def coriolis_matrix(self, q, v) -> np.ndarray:
        """Christoffel C(q, v), (nv, nv), N m s/rad; q (nv,) rad, v (nv,) rad/s."""
        q, v = self._check(q=q, v=v)
        return self._scatter_matrix(_coriolis(self._L, self._off, self._s, self._stack_params,
                                              self._gather(q), self._gather(v)))

    def gravity(self, q) -> np.ndarray:
        """G(q), (nv,), N m."""
        (q,) = self._check(q=q)
        return self._scatter_vector(_gravity(self._off, self._s, self._g, self._stack_params, self._gather(q)))

    def nonlinear_effects(self, q, v) -> np.ndarray:
        """C(q, v) v + G(q), (nv,), N m."""
        q, v = self._check(q=q, v=v)
        return self._nle(q, v)

    def _nle(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        qs, vs = self._gather(q), self._gather(v)
        c = np.einsum("bij,bj->bi", _coriolis(self._L, self._off, self._s, self._stack_params, qs, vs), vs)
        return self._scatter_vector(c + _gravity(self._off, self._s, self._g, self._stack_params, qs))

    def inverse_dynamics(self, q, v, a) -> np.ndarray:
        """tau = M(q) a + C(q, v) v + G(q), (nv,), N m; a (nv,) rad/s^2."""
        q, v, a = self._check(q=q, v=v, a=a)
        m = self._mass(q)
        return self._scatter_vector(np.einsum("bij,bj->bi", m, self._gather(a))) + self._nle(q, v)

    def forward_dynamics(self, q, v, tau) -> np.ndarray:
        """a = M(q)^-1 (tau - C(q, v) v - G(q)), (nv,), rad/s^2; tau (nv,) N m."""
        q, v, tau = self._check(q=q, v=v, tau=tau)
        m = self._mass(q)
        m[~self._valid] = 0.0
        pad = np.nonzero(~self._valid)
        m[pad[0], pad[1], pad[1]] = 1.0  # the padding links get a unit inertia and zero torque
        rhs = self._gather(tau - self._nle(q, v))
        return self._scatter_vector(np.linalg.solve(m, rhs[..., None])[..., 0])

    def slotine_li_regressor(self, q, v, vr, ar) -> np.ndarray:
        """Slotine-Li regressor (nv, nb): ``Y @ parameters() == M(q) ar + C(q, v) vr + G(q)``.

        Args:
            q, v: (nv,) joint angles (rad) and velocities (rad/s).
            vr, ar: (nv,) reference velocities (rad/s) and accelerations (rad/s^2).
        """
        q, v, vr, ar = self._check(q=q, v=v, vr=vr, ar=ar)
        return self.slotine_li_unchecked(q, v, vr, ar)

    def slotine_li_unchecked(self, q: np.ndarray, v: np.ndarray, vr: np.ndarray, ar: np.ndarray) -> np.ndarray:
        """:meth:`slotine_li_regressor` without the argument checks: (nv,) float arrays in, for
        inner loops (all digits in one sparse evaluation, see ``_StackedRegressor``)."""
        return self._regressor(q, v, vr, ar)

    def tracking_regressor(self, q: np.ndarray, v: np.ndarray, r: np.ndarray, ar: np.ndarray) -> np.ndarray:
        """Y(q, v, v + r, ar), unchecked: the Slotine-Li regressor from the filtered error r = qr_dot - q_dot."""
        return self._regressor.tracking(q, v, r, ar)

    def __repr__(self) -> str:
        return (f"ClosedFormHand({self.hand.urdf_path!r}, digits={list(self.digits)}, "
                f"n_parameters={self._nb}, lateral={self.lateral})")
