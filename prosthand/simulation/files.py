"""Atomic file output: no interrupt or error leaves a half-written file."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import OutputError

__all__ = ["atomic_write", "ensure_folder"]


def ensure_folder(path: str | Path) -> Path:
    """Create folder `path` (and parents) if needed; :class:`OutputError` if impossible."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the output folder {p}: {exc.strerror or exc}") from None
    if not os.access(p, os.W_OK):
        raise OutputError(f"the output folder {p} is not writable")
    return p


def atomic_write(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and ``os.replace``.

    Raises:
        OutputError: The folder does not exist or is not writable, or the write failed.
    """
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=folder)
    except OSError as exc:
        raise OutputError(f"cannot write {p}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, p)
    except BaseException as exc:  # KeyboardInterrupt included: remove the partial file, then re-raise
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write {p}: {exc.strerror or exc}") from None
        raise
    return p
