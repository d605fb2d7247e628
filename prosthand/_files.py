"""File output shared by every writer: atomic files (whole or not at all), checked paths.

Policy (the README's "Files and safety" says the same to users):

- A file is written through a temporary file in its own folder, then ``os.replace``: a reader
  sees the old file or the whole new one, never a part. On any error or interruption the
  temporary file is removed; one left by a killed process (SIGKILL, power loss) carries that
  process's id in its name, ``.NAME.<pid>-<random>.tmp``, and the next write of NAME into that
  folder removes it once that process is gone.
- Only regular files are replaced. A target that is a symbolic link, a device (``/dev/null``),
  a FIFO, a socket or a folder is refused: replacing it would destroy the link or the node.
- Paths are checked before anything is written: an empty path or a ``~`` that no shell expanded
  is refused.
"""

from __future__ import annotations

import os
import re
import secrets
import stat
import time
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from .errors import InputError, OutputError

__all__ = ["write_atomic", "write_atomic_with", "ensure_folder", "output_path", "output_file", "remove_stale_temporaries", "describe_kind"]

# Temporaries of a process that may still be writing are kept; those of an older prosthand
# (no process id in the name) once they are this old, s.
_UNTAGGED_STALE_AFTER_S = 600.0


def output_path(path, what: str = "path") -> Path:
    """Check an output path given by a user and return it absolute.

    Args:
        path: A ``str`` or ``os.PathLike``; not empty; no leading ``~`` (which only a shell expands).
        what: How to name it in the error, e.g. ``"--out"``.

    Raises:
        InputError: `path` is not a path, is empty, contains a NUL or starts with ``~``.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(what, f"expected a file or folder path (str or os.PathLike), got {type(path).__name__}",
                         path)
    text = os.fspath(path)
    if not isinstance(text, str) or text == "" or "\0" in text:
        raise InputError(what, f"expected a non-empty path without NUL characters, got {text!r}", path)
    if text.split(os.sep)[0].startswith("~"):
        raise InputError(what, f"'{text}' starts with '~', which no shell expanded here; write the folder out "
                         f"in full (e.g. {os.path.expanduser('~')}/...)", path)
    return Path(os.path.abspath(text))


def output_file(path, what: str = "path") -> Path:
    """Check that `path` can become a file: a usable path (:func:`output_path`) whose folder exists, naming
    nothing or a regular file. Returns it absolute.

    Raises:
        InputError: See :func:`output_path`.
        OutputError: `path` is a folder, a symbolic link, a device, a FIFO or a socket (prosthand never
            replaces one), or its folder does not exist.
    """
    target = output_path(path, what)
    try:
        mode = os.lstat(target).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise OutputError(f"{target}: cannot be inspected ({exc.strerror or exc})") from None
    if mode is not None and not stat.S_ISREG(mode):
        hint = f", e.g. {target / 'hand.html'}" if stat.S_ISDIR(mode) else ""
        raise OutputError(f"{target}: is {describe_kind(mode)}, not a regular file; prosthand replaces only regular "
                          f"files (give a file name{hint})")
    if not target.parent.is_dir():
        raise OutputError(f"{target}: the folder {target.parent} does not exist")
    return target


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISLNK, "a symbolic link"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISREG, "a regular file"))


def describe_kind(mode: int) -> str:
    """What a ``st_mode`` is, in words: "a folder", "a symbolic link", "a FIFO (named pipe)", ... (one wording
    for every reader's and writer's message)."""
    return next((text for test, text in _KINDS if test(mode)), "a special file")


def write_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and ``os.replace``
    (:func:`write_atomic_with` writing `data`).

    A reader never sees a partial file, an existing file is replaced only once the new one is
    complete, and on any error or interruption (``KeyboardInterrupt`` included) the temporary
    file is removed. The new file gets the usual permissions (``0o666`` less the umask).
    Stale temporaries of this target left by a killed process are removed first.

    Returns:
        The absolute path written.

    Raises:
        InputError: `path` is not a usable path (see :func:`output_path`).
        OutputError: `path` is a folder, a symbolic link, a device or anything but a regular file
            (never replaced), or its folder is missing or not writable, or the disk is full.
    """
    return write_atomic_with(path, lambda stream: stream.write(data))


def write_atomic_with(path: str | os.PathLike[str], write: Callable[[BinaryIO], object]) -> Path:
    """As :func:`write_atomic`, the content written by ``write(stream)`` into the temporary file's open
    binary stream (streamed: e.g. a Parquet writer's row groups, never all in memory at once).

    Returns:
        The absolute path written.

    Raises:
        As :func:`write_atomic`; whatever `write` raises (the temporary file is removed).
    """
    target = output_file(path)
    remove_stale_temporaries(target.parent, target.name)
    temporary = target.parent / f".{target.name}.{os.getpid()}-{secrets.token_hex(6)}.tmp"
    try:
        descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write in {target.parent} ({exc.strerror or exc})") from None
    try:
        with os.fdopen(descriptor, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException as exc:
        temporary.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
        raise
    return target


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0  # another user's process: alive
    return True


def remove_stale_temporaries(folder: Path, name: str | None = None) -> list[Path]:
    """Remove temporaries of :func:`write_atomic` in `folder` whose writer is gone.

    Args:
        folder: The folder to clean.
        name: Only the temporaries of this target file name (default: of every name).

    Returns:
        The paths removed (a file that cannot be removed is left, silently: it is hidden and
        harmless, and the next write tries again).
    """
    stem = re.escape(name) if name is not None else r".+"
    tagged = re.compile(rf"\.{stem}\.(\d+)-[0-9a-f]{{12}}\.tmp")
    untagged = re.compile(rf"\.{stem}\.[0-9a-f]{{12}}\.tmp")  # prosthand 0.1.0's, without a process id
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        match = tagged.fullmatch(entry.name)
        try:
            if match:
                stale = not _process_alive(int(match.group(1)))
            elif untagged.fullmatch(entry.name):
                stale = now - entry.stat(follow_symlinks=False).st_mtime > _UNTAGGED_STALE_AFTER_S
            else:
                continue
            if stale and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            continue
    return removed


def ensure_folder(path: str | os.PathLike[str], what: str = "the output folder") -> Path:
    """Create folder `path` (and parents) if needed and return it absolute.

    Raises:
        InputError: `path` is not a usable path (see :func:`output_path`).
        OutputError: It cannot be created, is not a folder, or is not writable.
    """
    p = output_path(path, what)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{what} {p} exists and is not a folder") from None
    except OSError as exc:
        raise OutputError(f"cannot create {what} {p}: {exc.strerror or exc}") from None
    if not os.access(p, os.W_OK):
        raise OutputError(f"{what} {p} is not writable")
    return p
