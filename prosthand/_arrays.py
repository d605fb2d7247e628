"""Argument checks shared by the public array functions (shapes, finiteness)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .errors import InputError


def jsonable(x: Any) -> Any:
    """``json.dumps``'s `default`: numpy arrays and scalars as lists and numbers, paths as text."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    raise TypeError(f"not JSON-able: {type(x).__name__}")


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


def numbers(key: str, value: Any, error) -> np.ndarray:
    """`value` (a number or a nested sequence of numbers) as a float array; booleans and text are refused.

    Args:
        key: The option's name, for the message.
        error: The exception class to raise, called as ``error(key, message, value)``.
    """
    def bad(x: Any) -> bool:
        if isinstance(x, (list, tuple)):
            return any(bad(y) for y in x)
        if isinstance(x, np.ndarray):
            return x.dtype.kind not in "iuf"
        return isinstance(x, (bool, np.bool_, str, bytes)) or not isinstance(x, (int, float, np.integer, np.floating))

    if bad(value):
        raise error(key, f"expected a number or a list of numbers, got {value!r}", value)
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(key, f"expected a number or a list of numbers of one shape, got {value!r}", value) from None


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
