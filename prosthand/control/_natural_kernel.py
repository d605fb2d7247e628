"""The natural law's step for all bodies in one compiled (numba) kernel.

:meth:`prosthand.control.natural.NaturalAdaptiveController.output` calls :func:`natural_step` when numba
imports (this module is imported on the law's first step, never at ``import prosthand``): the numpy
fused step costs a few microseconds per numpy call on 4x4 matrices, about fifteen calls, while the
arithmetic itself (14 bodies, a few hundred flops each) is a fraction of a microsecond. The formulas
are the module's (:mod:`.natural`): per body U from its log-Cholesky parameters, pi from J = U U^T,
the relative rates gamma U^T G(c) U at full trust, their flow carried to the factor, and the trust
factor's rate; tests/test_natural.py compares this kernel with the numpy step.

The machine code is cached on disk next to this file (``__pycache__``, or numba's per-user cache when
the package directory is not writable); without any writable place it is compiled in every process.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np
from numba import njit
from numba.core.errors import NumbaWarning


def _natural_step(theta, c, gamma, w, inv_sigma, rise, bound):  # pragma: no cover (compiled)
    """The step (see :func:`natural_step` for the arguments): every body's logs checked first, then per body
    U, pi, rel = gamma U^T G(c) U and the flow of w rel, then w' from max_k |rel_k|_F."""
    n = theta.shape[0]
    pi = np.empty(10 * n)
    out = np.empty(10 * n + 1)
    for k in range(n):
        for i in range(4):
            x = theta[k, i]
            if not (x > -bound and x < bound):  # NaN included
                return pi, out, k
    u = np.zeros((4, 4))
    g = np.empty((4, 4))
    gu = np.empty((4, 4))
    s = np.empty((4, 4))
    largest = 0.0
    for k in range(n):
        a = math.exp(theta[k, 0])
        u[0, 0] = a * math.exp(theta[k, 1])
        u[1, 1] = a * math.exp(theta[k, 2])
        u[2, 2] = a * math.exp(theta[k, 3])
        u[3, 3] = a
        u[0, 1] = a * theta[k, 4]
        u[1, 2] = a * theta[k, 5]
        u[0, 2] = a * theta[k, 6]
        u[0, 3] = a * theta[k, 7]
        u[1, 3] = a * theta[k, 8]
        u[2, 3] = a * theta[k, 9]
        # pi from J = U U^T (U upper triangular): J_ij = sum_{l >= max(i, j)} U_il U_jl
        j00 = u[0, 0] * u[0, 0] + u[0, 1] * u[0, 1] + u[0, 2] * u[0, 2] + u[0, 3] * u[0, 3]
        j11 = u[1, 1] * u[1, 1] + u[1, 2] * u[1, 2] + u[1, 3] * u[1, 3]
        j22 = u[2, 2] * u[2, 2] + u[2, 3] * u[2, 3]
        j01 = u[0, 1] * u[1, 1] + u[0, 2] * u[1, 2] + u[0, 3] * u[1, 3]
        j02 = u[0, 2] * u[2, 2] + u[0, 3] * u[2, 3]
        j12 = u[1, 2] * u[2, 2] + u[1, 3] * u[2, 3]
        trace = j00 + j11 + j22
        p = 10 * k
        pi[p] = a * a
        pi[p + 1] = u[0, 3] * a
        pi[p + 2] = u[1, 3] * a
        pi[p + 3] = u[2, 3] * a
        pi[p + 4] = trace - j00
        pi[p + 5] = -j01
        pi[p + 6] = trace - j11
        pi[p + 7] = -j02
        pi[p + 8] = -j12
        pi[p + 9] = trace - j22
        # G(gamma c): tr(G J(pi)) = gamma c . pi
        yxx, yyy, yzz = c[p + 4], c[p + 6], c[p + 9]
        ytr = yxx + yyy + yzz
        g[0, 0] = gamma * (ytr - yxx)
        g[1, 1] = gamma * (ytr - yyy)
        g[2, 2] = gamma * (ytr - yzz)
        g[0, 1] = g[1, 0] = gamma * -0.5 * c[p + 5]
        g[0, 2] = g[2, 0] = gamma * -0.5 * c[p + 7]
        g[1, 2] = g[2, 1] = gamma * -0.5 * c[p + 8]
        for i in range(3):
            g[i, 3] = g[3, i] = gamma * 0.5 * c[p + 1 + i]
        g[3, 3] = gamma * c[p]
        # rel = U^T G U (symmetric): the relative rates at full trust
        for i in range(4):
            for jj in range(4):
                acc = 0.0
                for m in range(jj + 1):
                    acc += g[i, m] * u[m, jj]
                gu[i, jj] = acc
        square = 0.0
        for i in range(4):
            for jj in range(i, 4):
                acc = 0.0
                for m in range(i + 1):
                    acc += u[m, i] * gu[m, jj]
                s[i, jj] = acc
                square += acc * acc if i == jj else 2.0 * acc * acc
        if not square <= largest:  # keeps a NaN (it never compares)
            if not math.isnan(largest):
                largest = square
        # the flow at gamma w: S = w rel; alpha' = S_33 / 2, d_i' = (S_ii - S_33) / 2, the off-diagonal
        # parameters move as the entries of V Z, V = U / U_33, Z = triu(S, 1) + diag(S) / 2 - S_33 / 2 1
        half33 = 0.5 * s[3, 3]
        out[p] = w * half33
        for i in range(3):
            out[p + 1 + i] = w * (0.5 * s[i, i] - half33)
        for i in range(4):
            s[i, i] = 0.5 * s[i, i] - half33
        out[p + 4] = w * (u[0, 0] * s[0, 1] + u[0, 1] * s[1, 1]) / a  # s12
        out[p + 5] = w * (u[1, 1] * s[1, 2] + u[1, 2] * s[2, 2]) / a  # s23
        out[p + 6] = w * (u[0, 0] * s[0, 2] + u[0, 1] * s[1, 2] + u[0, 2] * s[2, 2]) / a  # s13
        for i in range(3):  # t1, t2, t3
            acc = 0.0
            for m in range(i, 4):
                acc += u[i, m] * s[m, 3]
            out[p + 7 + i] = w * acc / a
    if inv_sigma == 0.0 or w >= 1.0:  # w cannot rise (its target is at most 1)
        out[10 * n] = 0.0
    else:
        target = 1.0 / (1.0 + math.sqrt(largest) * inv_sigma)
        out[10 * n] = rise * (target - w) if target > w else 0.0
    return pi, out, -1


def _compile(function):
    """`function` under numba's njit, its machine code cached on disk where numba finds a writable place;
    compiled in every process where it finds none (numba then refuses cache=True at decoration)."""
    try:
        return njit(cache=True, nogil=True)(function)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return njit(nogil=True)(function)


def natural_step() -> Callable[..., tuple[np.ndarray, np.ndarray, int]]:
    """The compiled step, compiled (or loaded from the disk cache) on this first call, numba's warnings
    kept here. It is called as ``step(theta, c, gamma, w, inv_sigma, rise, bound) -> (pi, rate, bad)``:

    Args:
        theta: (n, 10) log-Cholesky parameters (Pinocchio's order), float64, C-contiguous.
        c: (10 n,) the covector Y^T r, float64.
        gamma: The law's rate, 1/(N m rad).
        w: The trust factor, already clipped to [0, 1].
        inv_sigma: 1 / trust_rate, s (0: no trust bound, w' = 0).
        rise: beta, 1/s.
        bound: The largest |alpha|, |d_i| accepted.

    Returns:
        pi (10 n,) the standard parameters of the estimate; rate (10 n + 1,) the state's rate
        (log-Cholesky rates at gamma w, then w'), a fresh array; bad the first body with a log outside
        (-bound, bound) or NaN (pi and rate are then undefined), -1 if none.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaWarning)
        step = _compile(_natural_step)
        step(np.zeros((1, 10)), np.zeros(10), 1.0, 0.5, 0.1, 1.0, 150.0)  # the signature output() calls
    return step
