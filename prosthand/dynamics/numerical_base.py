r"""Numerical base inertial parameters of any hand, by QR with column pivoting of its regressor.

The joint torque regressor Y(q, v, a) (nv, 10 nb) of :meth:`~prosthand.model.Hand.regressor`
has dependent columns: some standard parameters never act on the joint torques, others
only in fixed linear combinations. Stacked over S random states (seeded), W = [Y_1; ...; Y_S]
has the rank r of the regressor (for generic states), and the QR factorisation with
column pivoting W P = Q [R11 R12; 0 R22] gives

* the base columns: the first r pivots, ``cols = P[:, :r]`` (independent columns of W),
* the map K = [I, R11^-1 R12] P^T (r, 10 nb): W = W[:, cols] K, hence, since the identity
  is polynomial in (v, a), Y = Y[:, cols] K at every state,
* the base parameters pi_b = K pi: each is the standard parameter of its base column
  plus the dependent ones it absorbs, with the coefficients of R11^-1 R12.

The rank is the number of |R_ii| above ``rtol * |R_11|`` (rtol = 1e-8 by default: on the
paper's hand and the Allegro hand the independent |R_ii| stay above 1e-2 |R_11| and the
dependent ones below 1e-15 |R_11|). W is first reduced by numpy's (unpivoted) QR to its
(10 nb, 10 nb) triangle, which has the same column norms and the same pivoted factorisation;
the pivoted QR (Businger-Golub, Householder) then runs on that small square.

:class:`NumericalBase` is a dynamics backend for
:class:`~prosthand.control.AdaptiveController` (``n_parameters``, ``parameters()``,
``parameter_names()``, ``slotine_li_unchecked``, ``tracking_regressor``): its regressors are
Pinocchio's with the base columns kept, so the adaptive law estimates the r base parameters.
"""

from __future__ import annotations

import numpy as np

from .._arrays import vector
from .._reading import expect_type
from ..errors import InputError
from ..model import Hand

__all__ = ["NumericalBase", "pivoted_qr"]

DEFAULT_SEED = 20110505
NAME_TOL = 1e-9  # a coefficient below this (in absolute value) is left out of a parameter's name


def pivoted_qr(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """QR with column pivoting (largest remaining column norm first): ``a[:, perm] = Q R``.

    numpy's ``linalg.qr`` has no pivoting; this is the Businger-Golub algorithm with
    Householder reflections, O(m n min(m, n)) (meant for small squares, see the module docstring).

    Args:
        a: (m, n) matrix.

    Returns:
        R (min(m, n), n) upper triangular with non-increasing |R_ii|, and perm (n,) the column order.
    """
    r = np.array(a, dtype=float)
    m, n = r.shape
    perm = np.arange(n)
    for k in range(min(m, n)):
        rest = r[k:, k:]
        j = k + int(np.argmax(np.einsum("ij,ij->j", rest, rest)))
        r[:, [k, j]], perm[[k, j]] = r[:, [j, k]], perm[[j, k]]
        x = r[k:, k]
        norm = np.linalg.norm(x)
        if norm == 0.0:  # every remaining column is zero
            break
        u = x.copy()
        u[0] += np.copysign(norm, x[0])  # the reflection sending x to -sign(x_0) |x| e_1 (no cancellation)
        u /= np.linalg.norm(u)
        r[k:, k:] -= 2.0 * np.outer(u, u @ r[k:, k:])
    return np.triu(r[:min(m, n)]), perm


def _coefficient(c: float) -> str:
    """``"0.0016 "`` for a coefficient, nothing for 1 (to round-off)."""
    return "" if abs(c - 1.0) <= NAME_TOL else f"{c:.6g} "


class NumericalBase:
    """The base parameters of any :class:`~prosthand.model.Hand`, found numerically.

    Args:
        hand: The loaded hand (any fixed-base tree Pinocchio loads).
        seed: Seed of the random states (q uniform inside the limits, v and a standard normal,
            rad/s and rad/s^2).
        states: Number of stacked states S (S nv >= 10 nb rows needed); default 50.
        rtol: Rank tolerance relative to the largest |R_ii|.

    Attributes:
        rank: r, the number of base parameters (42 for the paper's hand, 94 for Allegro).
        columns: (r,) indices of the base columns in the standard parameter vector, increasing
            (the base parameters follow the standard layout, body by body).
        nv, nq, digits, joint_names: The hand's.

    Raises:
        InputError: `hand` is not a Hand, `states` too few or not an integer, `seed` not an
            integer, `rtol` not in (0, 1), or the regressor is zero on every state.
    """

    def __init__(self, hand: Hand, *, seed: int = DEFAULT_SEED, states: int = 50, rtol: float = 1e-8) -> None:
        expect_type("hand", hand, Hand, "a prosthand.Hand (prosthand.load_hand())")
        expect_type("seed", seed, (int, np.integer), "an integer")
        expect_type("states", states, (int, np.integer), "an integer")
        expect_type("rtol", rtol, (float, int), "a number")
        n_standard = hand.n_parameters
        if states * hand.nv < n_standard:
            raise InputError("states", f"{states} states of {hand.nv} joints give {states * hand.nv} rows for "
                             f"{n_standard} standard parameters; expected at least "
                             f"{-(-n_standard // hand.nv)} states", states)
        if not 0.0 < rtol < 1.0:
            raise InputError("rtol", f"expected a relative tolerance in (0, 1), got {rtol}", rtol)
        self.hand, self.seed, self.states, self.rtol = hand, int(seed), int(states), float(rtol)
        self.nq, self.nv = hand.nq, hand.nv
        self.digits = dict(hand.digits)
        self.joint_names = list(hand.joint_names)
        r_factor, perm = pivoted_qr(np.linalg.qr(self._stacked_regressor(), mode="r"))
        diag = np.abs(np.diag(r_factor))
        if diag[0] == 0.0:
            raise InputError("hand", f"{hand.urdf_path}: the regressor is zero on every state (no parameter "
                             "acts on the joint torques)", hand.urdf_path)
        self.rank = int(np.count_nonzero(diag > self.rtol * diag[0]))
        r = self.rank
        pivot_map = np.zeros((r, n_standard))
        pivot_map[:, perm[:r]] = np.eye(r)
        pivot_map[:, perm[r:]] = np.linalg.solve(r_factor[:r, :r], r_factor[:r, r:])
        order = np.argsort(perm[:r])  # base parameters in the standard order of their columns (body by body)
        self.columns = perm[:r][order]
        self._map = pivot_map[order]
        self._map.setflags(write=False)
        self._names = self._combination_names(hand.parameter_names())

    def _stacked_regressor(self) -> np.ndarray:
        """(S nv, 10 nb) the regressor stacked over the seeded random states."""
        rng = np.random.default_rng(self.seed)
        hand = self.hand
        return np.vstack([hand.regressor(hand.random_configuration(rng), rng.standard_normal(hand.nv),
                                         rng.standard_normal(hand.nv)) for _ in range(self.states)])

    def _combination_names(self, standard: list[str]) -> list[str]:
        """``"<base column> + c <name> - ..."`` per base parameter, the others in standard order."""
        out = []
        for row, lead in zip(self._map, self.columns):
            terms = [f"{'-' if c < 0 else '+'} {_coefficient(abs(c))}{standard[j]}" for j, c in enumerate(row)
                     if j != lead and abs(c) > NAME_TOL]
            out.append(" ".join([standard[lead]] + terms))
        return out

    # parameters ---------------------------------------------------------------------------------
    @property
    def n_parameters(self) -> int:
        """Number of base parameters, r (= ``rank``)."""
        return self.rank

    def base_map(self) -> np.ndarray:
        """(r, 10 nb) K: ``K @ hand.parameters()`` are the base parameters, and Y = Y[:, columns] K.

        K[:, columns] is the identity; its other columns say how much of each dependent
        standard parameter every base parameter absorbs (units: those of the ratio).
        """
        return self._map.copy()

    def parameters(self) -> np.ndarray:
        """(r,) the hand's true base parameters, K pi (mixed units: kg, kg m, kg m^2)."""
        return self._map @ self.hand.parameters()

    def parameter_names(self) -> list[str]:
        """The r names, e.g. ``"index_distal.Izz + 0.0016 index_distal.m - ..."``: the base column's
        standard parameter, then every other one it absorbs with its coefficient (|c| > 1e-9)."""
        return list(self._names)

    # regressors ---------------------------------------------------------------------------------
    def regressor(self, q, v, a) -> np.ndarray:
        """Joint torque regressor in base parameters, (nv, r): ``Y_b @ parameters() == inverse_dynamics``.

        Args:
            q, v, a: (nq,) rad, (nv,) rad/s, (nv,) rad/s^2.

        Raises:
            InputError: A wrong shape or a non-finite entry.
        """
        return self.hand.regressor(q, v, a)[:, self.columns]

    def slotine_li_regressor(self, q, v, vr, ar) -> np.ndarray:
        """Slotine-Li regressor (nv, r): ``Y @ parameters() == M(q) ar + C(q, v) vr + g(q)``.

        Args:
            q, v: (nq,) joint angles (rad) and (nv,) velocities (rad/s).
            vr, ar: (nv,) reference velocities (rad/s) and accelerations (rad/s^2).

        Raises:
            InputError: A wrong shape or a non-finite entry.
        """
        q, v = vector("q", q, self.nq), vector("v", v, self.nv)
        vr, ar = vector("vr", vr, self.nv), vector("ar", ar, self.nv)
        return self.slotine_li_unchecked(q, v, vr, ar)

    def slotine_li_unchecked(self, q: np.ndarray, v: np.ndarray, vr: np.ndarray, ar: np.ndarray) -> np.ndarray:
        """:meth:`slotine_li_regressor` without the argument checks (for inner loops)."""
        return self.hand.tracking_regressor(q, v, vr - v, ar)[:, self.columns]

    def tracking_regressor(self, q: np.ndarray, v: np.ndarray, r: np.ndarray, ar: np.ndarray) -> np.ndarray:
        """Y(q, v, v + r, ar), (nv, r), unchecked: the Slotine-Li regressor from the filtered error r (rad/s)."""
        return self.hand.tracking_regressor(q, v, r, ar)[:, self.columns]

    def __repr__(self) -> str:
        return (f"NumericalBase({self.hand.urdf_path!r}, rank={self.rank} of {self.hand.n_parameters}, "
                f"seed={self.seed}, states={self.states})")
