"""Argument checks shared by the public array functions (shapes, finiteness)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import InputError


def vector(name: str, x: Any, n: int) -> np.ndarray:
    """`x` as a float (n,) array; raise :class:`InputError` on a wrong shape or non-finite entry."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, f"expected {n} numbers, got {type(x).__name__}", x) from None
    if a.shape != (n,):
        raise InputError(name, f"expected shape ({n},), got {a.shape}", x)
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise InputError(name, f"entry {bad} is {a[bad]}; expected finite numbers", x)
    return a


def batch(name: str, x: Any, n: int) -> np.ndarray:
    """`x` as a float (N, n) array (a single (n,) vector becomes (1, n)), finite."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, f"expected an array of rows of {n} numbers, got {type(x).__name__}", x) from None
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != n:
        raise InputError(name, f"expected shape (N, {n}), got {np.shape(x)}", x)
    if not np.all(np.isfinite(a)):
        raise InputError(name, "has non-finite entries; expected finite numbers", x)
    return a
