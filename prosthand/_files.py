"""File output shared by every writer: atomic files (whole or not at all) and output folders."""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from .errors import OutputError

__all__ = ["write_atomic", "ensure_folder"]


def write_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and ``os.replace``.

    A reader never sees a partial file, an existing file is replaced only once the new one is
    complete, and on any error or interruption (``KeyboardInterrupt`` included) the temporary
    file is removed. The new file gets the usual permissions (``0o666`` less the umask).

    Returns:
        The absolute path written.

    Raises:
        OutputError: `path` is a folder, or its folder is missing or not writable, or the disk is full.
    """
    target = Path(os.path.abspath(path))
    if target.is_dir():
        raise OutputError(f"{target}: is a folder; expected a file name, e.g. {target / 'hand.html'}")
    if not target.parent.is_dir():
        raise OutputError(f"{target}: the folder {target.parent} does not exist")
    temporary = target.parent / f".{target.name}.{secrets.token_hex(6)}.tmp"
    try:
        descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write in {target.parent} ({exc.strerror or exc})") from None
    try:
        with os.fdopen(descriptor, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException as exc:
        temporary.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
        raise
    return target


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
