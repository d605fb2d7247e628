"""Reading input files without hanging or exhausting memory, and argument type checks.

The policy of the URDF reader (:func:`prosthand.model.urdf.read_urdf`), made proof
against a file changing while read, for every file prosthand reads: only a regular
file is read (a FIFO, a device or a folder is refused before it is opened, and
again, by ``fstat``, after an ``O_NONBLOCK`` open, so that one swapped in meanwhile
cannot block), a file over its reader's size limit is refused unread, and no more
than that limit plus one byte is ever read (a file that grows meanwhile is refused).

An ``.npz`` (a zip of ``.npy`` members) is checked before anything is inflated:
its end-of-archive record (no more than :data:`MAX_NPZ_MEMBERS` members), each
member's name (``NAME.npy``), method (stored or deflated: ``np.savez`` and
``np.savez_compressed`` write nothing else), declared sizes (each and their total
under the reader's budget, and no more than deflate can produce from the
compressed size) and ``.npy`` header (no Python objects; shape times item size
equal to the member's size). The declared size bounds what is inflated: Python's
zip reader stops there, and checks the CRC at the end.
"""

from __future__ import annotations

import math
import os
import re
import stat
import struct
import zipfile
import zlib
from collections.abc import Callable, Collection
from typing import IO, Any

import numpy as np
from numpy.lib import format as npy_format

from ._files import describe_kind
from .errors import InputError, ProsthandError

__all__ = ["open_regular", "read_regular", "read_npz", "expect_type", "MAX_NPZ_MEMBERS"]

Fail = Callable[[str], ProsthandError]

MAX_NPZ_MEMBERS = 64  # a results file has 14; the zip reader allocates per member before any check of ours
_DEFLATE_MAX_RATIO = 1032  # deflate's largest expansion, bytes out per byte in
_EOCD = struct.Struct("<4s4H2LH")  # end of central directory record, without its comment
_ZIP64_LOCATOR = b"PK\x06\x07"
_MEMBER_NAME = re.compile(r"[^/\\]+\.npy")


def open_regular(path: str | os.PathLike[str], max_bytes: int, fail: Fail, *, what: str = "files") -> IO[bytes]:
    """Open `path` for binary reading if it is a regular file of at most `max_bytes` bytes.

    Args:
        path: The file (a str or path-like; anything else is refused).
        max_bytes: The largest size accepted, bytes.
        fail: Builds the error to raise from a message (e.g. ``lambda m: ConfigError(path, m, path)``).
        what: Plural noun for the size message ("configurations are refused over ...").

    Returns:
        The open stream (the caller closes it).

    Raises:
        ProsthandError: Whatever `fail` builds: a wrong type, a missing or unreadable file, a FIFO,
            device, socket or folder, or a file over `max_bytes`.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise fail(f"expected a file path, got {type(path).__name__}")
    try:
        before = os.stat(path)  # refused before opening: opening a FIFO or a device may block or act
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise fail(f"cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    if not stat.S_ISREG(before.st_mode):
        raise fail(f"is {describe_kind(before.st_mode)}; expected a regular file")
    try:
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise fail(f"cannot be read ({exc.strerror or exc})") from None
    try:
        status = os.fstat(descriptor)  # what was opened, in case the path changed since the stat
        if not stat.S_ISREG(status.st_mode):
            raise fail(f"is {describe_kind(status.st_mode)}; expected a regular file")
        if status.st_size > max_bytes:
            raise fail(f"is {status.st_size} bytes; {what} over {max_bytes} bytes are refused")
        return os.fdopen(descriptor, "rb")
    except BaseException:
        os.close(descriptor)
        raise


def read_regular(path: str | os.PathLike[str], max_bytes: int, fail: Fail, *, what: str = "files") -> bytes:
    """The bytes of the regular file `path` (see :func:`open_regular`), reading at most `max_bytes` + 1.

    Raises:
        ProsthandError: As :func:`open_regular`, or the file grew over `max_bytes` while read.
    """
    with open_regular(path, max_bytes, fail, what=what) as stream:
        try:
            data = stream.read(max_bytes + 1)
        except OSError as exc:
            raise fail(f"cannot be read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise fail(f"grew over {max_bytes} bytes while read; {what} over {max_bytes} bytes are refused")
    return data


def read_npz(path: str | os.PathLike[str], wanted: Collection[str], *, max_bytes: int, max_inflated: int,
             fail: Fail, what: str = "files") -> dict[str, np.ndarray]:
    """The arrays `wanted` (those present) of the ``.npz`` at `path`, after checking every member.

    Args:
        path: The file, a regular file of at most `max_bytes` bytes.
        wanted: Array names to load (members ``NAME.npy``); absent ones are left out of the result.
        max_inflated: Budget on the members' declared uncompressed sizes, each and in total, bytes.
        fail: Builds the error from a message (the messages name the member).

    Returns:
        Name to array (numeric or string dtypes; Python objects are refused).

    Raises:
        ProsthandError: Whatever `fail` builds, with one line: not a regular file or too large, not a
            zip, truncated, too many members, a member that is not ``NAME.npy``, compressed otherwise
            than stored or deflated, over the budget, claiming more than deflate can inflate, with an
            ``.npy`` header inconsistent with its size or holding objects, or a bad CRC.
    """
    with open_regular(path, max_bytes, fail, what=what) as stream:
        try:
            if stream.read(4) != b"PK\x03\x04":  # np.load would take other files for pickles or .npy
                raise fail("is not an .npz file (it does not start with the zip signature)")
            _check_end_record(stream, fail)
            stream.seek(0)
            with zipfile.ZipFile(stream) as archive:
                infos = _checked_members(archive, max_inflated, fail)
                for info in infos:  # every header before any array: a bad one costs nothing
                    _check_header(archive, info, fail)
                return {info.filename[:-4]: _read_member(archive, info, fail) for info in infos
                        if info.filename[:-4] in wanted}
        except ProsthandError:
            raise
        except OSError as exc:
            raise fail(f"cannot be read ({exc.strerror or exc})") from None
        except (ValueError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError) as exc:
            raise fail(f"is not a readable .npz of plain arrays ({exc})") from None


def _check_end_record(stream: IO[bytes], fail: Fail) -> None:
    """The archive's end record says how many members the zip reader will allocate: check it first."""
    size = stream.seek(0, os.SEEK_END)
    if size < _EOCD.size + 4:
        raise fail("is not a readable .npz of plain arrays (too short for a zip archive: truncated?)")
    stream.seek(size - _EOCD.size)
    signature, _, _, _, entries, cd_size, _, comment = _EOCD.unpack(stream.read(_EOCD.size))
    if signature != b"PK\x05\x06" or comment:  # np.savez writes no archive comment
        raise fail("is not a readable .npz of plain arrays (no end-of-archive record at its end: truncated?)")
    if size >= _EOCD.size + 20:
        stream.seek(size - _EOCD.size - 20)
        if stream.read(4) == _ZIP64_LOCATOR:  # its counts would override the record's
            raise fail("is a zip64 archive; results files are plain zip archives (under 2 GiB)")
    if entries > MAX_NPZ_MEMBERS:
        raise fail(f"has {entries} members; more than {MAX_NPZ_MEMBERS} are refused")
    if cd_size > MAX_NPZ_MEMBERS * 1024:
        raise fail(f"has a {cd_size}-byte member directory; more than {MAX_NPZ_MEMBERS * 1024} bytes are refused")


def _checked_members(archive: zipfile.ZipFile, max_inflated: int, fail: Fail) -> list[zipfile.ZipInfo]:
    infos = archive.infolist()
    if len(infos) > MAX_NPZ_MEMBERS:
        raise fail(f"has {len(infos)} members; more than {MAX_NPZ_MEMBERS} are refused")
    seen, total = set(), 0
    for info in infos:
        name = info.filename
        if not _MEMBER_NAME.fullmatch(name):
            raise fail(f"member '{name}' is not an .npy array (an .npz holds only NAME.npy members)")
        if name in seen:
            raise fail(f"member '{name}' appears twice")
        seen.add(name)
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise fail(f"member '{name}' uses zip compression method {info.compress_type}; .npz files are "
                       "stored or deflated")
        size, packed = info.file_size, info.compress_size
        if info.compress_type == zipfile.ZIP_STORED and size != packed:
            raise fail(f"member '{name}' is stored but claims {size} bytes in {packed}")
        if size > _DEFLATE_MAX_RATIO * packed + 1024:
            raise fail(f"member '{name}' claims to inflate to {size} bytes from {packed}, more than deflate can "
                       "(a corrupt or hostile archive)")
        total += size
        if size > max_inflated or total > max_inflated:
            raise fail(f"member '{name}' inflates to {size} bytes ({total} with the members before it); more "
                       f"than {max_inflated} bytes of arrays are refused")
    return infos


def _check_header(archive: zipfile.ZipFile, info: zipfile.ZipInfo, fail: Fail) -> None:
    """The member's .npy header: plain data, whose shape and item size account for exactly its size."""
    name = info.filename
    try:
        with archive.open(info) as member:  # inflates the first block only
            version = npy_format.read_magic(member)
            if version not in ((1, 0), (2, 0)):
                raise fail(f"member '{name}' is .npy format {version[0]}.{version[1]}; expected 1.0 or 2.0")
            read_header = npy_format.read_array_header_1_0 if version == (1, 0) else npy_format.read_array_header_2_0
            shape, _, dtype = read_header(member)
            header = member.tell()
    except ProsthandError:
        raise
    except (ValueError, EOFError, OSError, zipfile.BadZipFile, zlib.error) as exc:
        raise fail(f"member '{name}' is not a readable .npy array ({exc})") from None
    if dtype.hasobject:
        raise fail(f"member '{name}' holds Python objects: Object arrays cannot be loaded (they are pickles, "
                   "which prosthand never loads)")
    data = math.prod(shape) * dtype.itemsize  # Python integers: a claim of 1e12 elements cannot overflow
    if header + data != info.file_size:
        raise fail(f"member '{name}' claims shape {shape} of {dtype} ({data} bytes) but holds "
                   f"{info.file_size - header} bytes of data")


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, fail: Fail) -> np.ndarray:
    try:
        with archive.open(info) as member:  # the CRC is checked when its end is read
            return npy_format.read_array(member, allow_pickle=False)
    except (ValueError, EOFError, OSError, zipfile.BadZipFile, zlib.error) as exc:
        raise fail(f"member '{info.filename}' cannot be read ({exc})") from None


def expect_type(name: str, value: Any, types: type | tuple[type, ...], expected: str,
                error: Callable[..., ProsthandError] = InputError) -> None:
    """Raise ``error(name, message, value)`` unless `value` is an instance of `types`.

    Args:
        expected: What was expected, for the message (e.g. "a prosthand.Hand (prosthand.load_hand())").
    """
    if not isinstance(value, types) or isinstance(value, bool) and bool not in _as_tuple(types):
        raise error(name, f"expected {expected}, got {type(value).__name__}", value)


def _as_tuple(types: type | tuple[type, ...]) -> tuple[type, ...]:
    return types if isinstance(types, tuple) else (types,)
