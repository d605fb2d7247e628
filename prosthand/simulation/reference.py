"""A plan tabulated once, evaluated in microseconds: piecewise quintic Hermite.

The adaptive-step integrator needs the reference at arbitrary times, two per
step. Planning code (inverse kinematics, Jacobians) is vectorised over many
times but costly per call, so the simulator samples the plan once on a uniform
grid and interpolates each interval with the quintic that matches qd, qd_dot and
qd_ddot at both ends (so the table reproduces the plan exactly at the knots, and
its first two derivatives are continuous everywhere). The interpolation error is
bounded by dt^6 / 46080 max|qd^(6)| (a few 1e-18 rad for the paper's plan at the
default 2 ms spacing) and is measured in the tests against the plan itself.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ReferenceTable"]

# Quintic Hermite: p(s) = sum_k C[k] s^k with C = B @ [p0, v0 h, a0 h^2, p1, v1 h, a1 h^2]
_B = np.array([
    [1, 0, 0, 0, 0, 0],
    [0, 1, 0, 0, 0, 0],
    [0, 0, 0.5, 0, 0, 0],
    [-10, -6, -1.5, 10, -4, 0.5],
    [15, 8, 1.5, -15, 7, -1],
    [-6, -3, -0.5, 6, -3, 0.5],
])


class ReferenceTable:
    """`plan` sampled every `spacing` seconds over [t0, t_end], interpolated by quintic Hermite.

    Args:
        plan: Anything with ``sample(t) -> (qd, qd_dot, qd_ddot)``, each (N, nv).
        t0, t_end: Time span, s.
        spacing: Knot spacing, s (rounded so that the knots divide the span).
    """

    def __init__(self, plan, t0: float, t_end: float, spacing: float = 2e-3) -> None:
        n = max(1, int(np.ceil((t_end - t0) / spacing - 1e-9)))
        self.t0, self.h = float(t0), (t_end - t0) / n
        self.n = n
        t = t0 + self.h * np.arange(n + 1)
        p, v, a = (np.asarray(x, dtype=float) for x in plan.sample(t))
        h = self.h
        stacked = np.stack([p[:-1], v[:-1] * h, a[:-1] * h * h, p[1:], v[1:] * h, a[1:] * h * h], axis=1)
        self.coeffs = np.einsum("kj,ijn->ikn", _B, stacked)  # (n, 6, nv): coefficients of s^k
        k = np.arange(6)
        self._d1 = k[1:, None] * self.coeffs[:, 1:] / h  # coefficients of s^(k-1) for d/dt
        self._d2 = (k[2:] * (k[2:] - 1))[:, None] * self.coeffs[:, 2:] / (h * h)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """qd, qd_dot, qd_ddot at time `t` (s), each (nv,). Clamped to the table's span."""
        x = (t - self.t0) / self.h
        i = min(max(int(x), 0), self.n - 1)
        s = min(max(x - i, 0.0), 1.0)
        powers = np.array([1.0, s, s * s, s**3, s**4, s**5])
        return powers @ self.coeffs[i], powers[:5] @ self._d1[i], powers[:4] @ self._d2[i]

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised :meth:`__call__`: (N,) times -> three (N, nv) arrays."""
        rows = [self(float(ti)) for ti in np.atleast_1d(t)]
        return tuple(np.array([r[k] for r in rows]) for k in range(3))
