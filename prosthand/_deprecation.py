"""Renamed keywords and attributes, kept working for one release with a :class:`DeprecationWarning`."""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable, Mapping

__all__ = ["renamed", "renamed_keywords", "warn_renamed"]

RENAMED = {"qd": "q_desired", "qd_dot": "q_dot_desired", "qd_ddot": "q_ddot_desired"}
"""The reference's old names (``qd`` reads as q-dot) and their new ones, as in the CSV's columns."""


def warn_renamed(old: str, new: str, where: str, stacklevel: int = 3) -> None:
    """Warn that `where`'s `old` is now `new` (a :class:`DeprecationWarning`, removed in the next release)."""
    warnings.warn(f"{where}: '{old}' is deprecated, use '{new}' (the old name goes in the next release)",
                  DeprecationWarning, stacklevel=stacklevel)


def renamed_keywords(mapping: Mapping[str, str] = RENAMED) -> Callable:
    """Decorator: the old keyword names of `mapping` (old -> new) still accepted, with a DeprecationWarning.

    Raises:
        TypeError: Both an old keyword and its new name given.
    """
    def decorate(function: Callable) -> Callable:
        where = function.__qualname__

        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            for old, new in mapping.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(f"{where}() got both '{old}' (deprecated) and '{new}'")
                    warn_renamed(old, new, f"{where}()")
                    kwargs[new] = kwargs.pop(old)
            return function(*args, **kwargs)

        return wrapper

    return decorate


def renamed(old: str, new: str, where: str) -> property:
    """A read-only property `old` returning attribute `new`, with a DeprecationWarning naming `where`."""
    def getter(self):
        warn_renamed(old, new, where)
        return getattr(self, new)

    return property(getter, doc=f"Deprecated: use ``{new}`` (``{old}`` goes in the next release).")
