"""A plan tabulated once, evaluated in microseconds: piecewise quintic Hermite.

The adaptive-step integrator needs the reference at arbitrary times, two per
step. Planning code (inverse kinematics, Jacobians) is vectorised over many
times but costly per call, so the simulator samples the plan once on a uniform
grid and interpolates each interval with the quintic that matches q_desired,
q_dot_desired and q_ddot_desired at both ends (so the table reproduces the plan exactly at the knots, and
its first two derivatives are continuous everywhere). The interpolation error is
bounded by dt^6 / 46080 max|qd^(6)|; on the paper's plan, at the default 20 ms
spacing, the table is within 7e-15 rad, 2e-12 rad/s and 3e-10 rad/s^2 of the plan
(a finer spacing amplifies the round-off in the plan's own derivatives: 2e-8 rad/s^2
at 2 ms). The tests measure it against the plan itself.

``plan.tabulate()`` (:meth:`prosthand.planning.JointPlan.tabulate`) makes one for a user's own
loop: ``table(t)`` costs about a microsecond where ``plan.sample(t)`` costs milliseconds.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["ReferenceTable", "sample_checked", "MAX_KNOTS"]

# Quintic Hermite: p(s) = sum_k C[k] s^k with C = B @ [p0, v0 h, a0 h^2, p1, v1 h, a1 h^2]
_B = np.array([
    [1, 0, 0, 0, 0, 0],
    [0, 1, 0, 0, 0, 0],
    [0, 0, 0.5, 0, 0, 0],
    [-10, -6, -1.5, 10, -4, 0.5],
    [15, 8, 1.5, -15, 7, -1],
    [-6, -3, -0.5, 6, -3, 0.5],
])


def sample_checked(plan, t: np.ndarray, nv: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``plan.sample(t)`` for (N,) times `t` (s), checked: three finite (N, nv) float arrays.

    Args:
        nv: The expected number of columns (joints), or None for any.

    Raises:
        InputError: The plan returns something else, or a non-finite reference (named by time and column).
    """
    try:
        out = tuple(np.asarray(x, dtype=float) for x in plan.sample(t))
    except (TypeError, ValueError) as exc:
        raise InputError("plan", f"sample(t) must return (q_desired, q_dot_desired, q_ddot_desired) arrays "
                         f"({exc})") from None
    n = out[0].shape[1] if out and out[0].ndim == 2 else -1
    if len(out) != 3 or any(x.shape != (t.size, n) for x in out) or (nv is not None and n != nv):
        raise InputError("plan", f"sample(t) must return three ({t.size}, {nv or 'nv'}) arrays for {t.size} times, "
                         f"got shapes {[x.shape for x in out]}")
    for name, x in zip(("q_desired", "q_dot_desired", "q_ddot_desired"), out):
        bad = ~np.isfinite(x)
        if bad.any():
            i, k = np.argwhere(bad)[0]
            raise InputError("plan", f"{name} is {x[i, k]} at t = {t[i]:.6g} s, column {k}; expected finite references")
    return out


MAX_KNOTS = 2_000_000
"""Most knots of a table (the simulator's ``MAX_STEPS``): 33 nv floats each."""


class ReferenceTable:
    """`plan` sampled every `spacing` seconds over [t0, t_end], interpolated by quintic Hermite.

    ``table(t)`` gives ``(q_desired, q_dot_desired, q_ddot_desired)`` at one time, each (nv,) (rad,
    rad/s, rad/s^2), in about a microsecond; ``table.sample(t)`` the same for (N,) times as (N, nv)
    arrays (it is a plan itself: ``t0``, ``tf``, ``sample``). Outside [t0, t_end] the table holds
    its end polynomials' values at the ends (clamped), so build it over the whole span you
    integrate. Exact at the knots, C2 everywhere; the error between knots is bounded by
    spacing^6 / 46080 max|q_desired^(6)| (see the module docstring).

    Args:
        plan: Anything with ``sample(t) -> (q_desired, q_dot_desired, q_ddot_desired)``, each (N, nv).
        t0, t_end: Time span, s (t_end > t0).
        spacing: Knot spacing, s (rounded down so that the knots divide the span).
        nv: The number of joints the plan must have (None: any).

    Attributes:
        t0, tf: The span, s. h: the knot spacing, s. n: the number of intervals.

    Raises:
        InputError: A non-finite or empty span, a spacing that is not positive or makes more than
            :data:`MAX_KNOTS` knots, or references that are not finite (N, nv) arrays (see
            :func:`sample_checked`).
    """

    def __init__(self, plan, t0: float, t_end: float, spacing: float = 0.02, *, nv: int | None = None) -> None:
        for key, value in (("t0", t0), ("t_end", t_end), ("spacing", spacing)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not np.isfinite(value):
                raise InputError(key, f"expected a finite number of seconds, got {value!r}", value)
        if not t_end > t0:
            raise InputError("t_end", f"{t_end:g} s is not after t0 = {t0:g} s", t_end)
        if not spacing > 0 or (t_end - t0) / spacing > MAX_KNOTS:
            raise InputError("spacing", f"{spacing:g} s: expected a positive spacing making at most {MAX_KNOTS} "
                             f"knots over {t_end - t0:g} s", spacing)
        n = max(1, int(np.ceil((t_end - t0) / spacing - 1e-9)))
        self.t0, self.h = float(t0), (t_end - t0) / n
        self.tf = float(t_end)
        self.n = n
        t = t0 + self.h * np.arange(n + 1)
        p, v, a = sample_checked(plan, t, nv)
        h = self.h
        stacked = np.stack([p[:-1], v[:-1] * h, a[:-1] * h * h, p[1:], v[1:] * h, a[1:] * h * h], axis=1)
        self.coeffs = np.einsum("kj,ijn->ikn", _B, stacked)  # (n, 6, nv): coefficients of s^k
        k = np.arange(6)
        nv = p.shape[1]
        # one (6,) @ (6, 3 nv) product per evaluation: position, velocity and acceleration
        # coefficients side by side, the derivatives' shifted down by one and two powers
        stacked_all = np.zeros((n, 6, 3 * nv))
        stacked_all[:, :, :nv] = self.coeffs
        stacked_all[:, :5, nv:2 * nv] = k[1:, None] * self.coeffs[:, 1:] / h
        stacked_all[:, :4, 2 * nv:] = (k[2:] * (k[2:] - 1))[:, None] * self.coeffs[:, 2:] / (h * h)
        self._all = stacked_all
        self._nv = nv

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_desired, q_dot_desired, q_ddot_desired at time `t` (s), each (nv,). Clamped to the table's span."""
        x = (t - self.t0) / self.h
        i = min(max(int(x), 0), self.n - 1)
        s = min(max(x - i, 0.0), 1.0)
        s2 = s * s
        out = np.array([1.0, s, s2, s2 * s, s2 * s2, s2 * s2 * s]) @ self._all[i]
        nv = self._nv
        return out[:nv], out[nv:2 * nv], out[2 * nv:]

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised :meth:`__call__`: (N,) times -> three (N, nv) arrays."""
        x = (np.atleast_1d(np.asarray(t, dtype=float)) - self.t0) / self.h
        i = np.clip(x.astype(int), 0, self.n - 1)
        s = np.clip(x - i, 0.0, 1.0)
        out = np.einsum("nk,nkj->nj", s[:, None] ** np.arange(6), self._all[i])
        nv = self._nv
        return out[:, :nv], out[:, nv:2 * nv], out[:, 2 * nv:]
