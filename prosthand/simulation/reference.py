"""A plan tabulated once, evaluated in microseconds: piecewise quintic Hermite.

The adaptive-step integrator needs the reference at arbitrary times, two per
step. Planning code (inverse kinematics, Jacobians) is vectorised over many
times but costly per call, so the simulator samples the plan once on a uniform
grid and interpolates each interval with the quintic that matches qd, qd_dot and
qd_ddot at both ends (so the table reproduces the plan exactly at the knots, and
its first two derivatives are continuous everywhere). The interpolation error is
bounded by dt^6 / 46080 max|qd^(6)|; on the paper's plan, at the default 20 ms
spacing, the table is within 7e-15 rad, 2e-12 rad/s and 3e-10 rad/s^2 of the plan
(a finer spacing amplifies the round-off in the plan's own derivatives: 2e-8 rad/s^2
at 2 ms). The tests measure it against the plan itself.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["ReferenceTable", "sample_checked"]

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
        raise InputError("plan", f"sample(t) must return (qd, qd_dot, qd_ddot) arrays ({exc})") from None
    n = out[0].shape[1] if out and out[0].ndim == 2 else -1
    if len(out) != 3 or any(x.shape != (t.size, n) for x in out) or (nv is not None and n != nv):
        raise InputError("plan", f"sample(t) must return three ({t.size}, {nv or 'nv'}) arrays for {t.size} times, "
                         f"got shapes {[x.shape for x in out]}")
    for name, x in zip(("qd", "qd_dot", "qd_ddot"), out):
        bad = ~np.isfinite(x)
        if bad.any():
            i, k = np.argwhere(bad)[0]
            raise InputError("plan", f"{name} is {x[i, k]} at t = {t[i]:.6g} s, column {k}; expected finite references")
    return out


class ReferenceTable:
    """`plan` sampled every `spacing` seconds over [t0, t_end], interpolated by quintic Hermite.

    Args:
        plan: Anything with ``sample(t) -> (qd, qd_dot, qd_ddot)``, each (N, nv).
        t0, t_end: Time span, s.
        spacing: Knot spacing, s (rounded so that the knots divide the span).
        nv: The number of joints the plan must have (None: any).

    Raises:
        InputError: The plan's references are not finite (N, nv) arrays (see :func:`sample_checked`).
    """

    def __init__(self, plan, t0: float, t_end: float, spacing: float = 0.02, *, nv: int | None = None) -> None:
        n = max(1, int(np.ceil((t_end - t0) / spacing - 1e-9)))
        self.t0, self.h = float(t0), (t_end - t0) / n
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
        """qd, qd_dot, qd_ddot at time `t` (s), each (nv,). Clamped to the table's span."""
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
