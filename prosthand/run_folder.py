"""An output folder that one run owns while it writes: what it may replace, and how to tell a finished run.

A run (``prosthand simulate --out DIR``, or :func:`prosthand.outputs.simulate_to_folder`) writes its
files into DIR together with a record of them, ``DIR/prosthand-run.json``::

    {"format": "prosthand-run/1", "command": "simulate", "status": "complete",
     "pid": 4242, "started": "2026-12-16T19:00:00Z", "finished": "2026-12-16T19:00:02Z", "reason": null,
     "files": [{"name": "results.npz", "bytes": 1234, "sha256": "..."}, ...],
     "previous": null}

The rules, in the order a run applies them:

1. **One run at a time.** The run holds an exclusive ``flock`` on the folder itself (released by
   the kernel when the process ends, however it ends). A second run into a busy folder is refused.
2. **Only its own files.** A file is prosthand's when a record lists it with the same size and
   SHA-256: a run may remove or replace only those. Any other file at a name the run is going to
   write (a user's ``results.csv``, a record's file the user changed since, a sub-folder named
   ``scene.html``) makes the run refuse the folder before anything is touched, with one line naming
   the file. Files of other names are never touched.
3. **Checked before anything is removed**: the lock, every name, the record, free space
   (`bytes_needed`), writability (the new record is the first write).
4. **The previous run is set aside, not deleted**, before the new run starts: a complete previous
   run's files move (renames, no copy) into ``DIR/prosthand-previous-run/``, with a copy of its
   record. The record says ``"status": "starting"`` while it does so, ``"running"`` while the run
   works. Only when the new run has written every file (``summary.json`` last) does the record
   say ``"complete"``, and only then is the previous run deleted. A run that fails (a simulation fault: its partial results are
   written), is interrupted (Ctrl-C, SIGTERM) or killed (SIGKILL, out of memory: the record still
   says "running", and no process holds the lock) leaves the previous complete run in
   ``prosthand-previous-run/``, untouched; the next run into the folder removes the failed run's
   files and keeps that previous run.

Two more rules make an interrupted run recoverable at any moment. The record names every file
the run may write (``planned``) and when it started (``started_epoch``): a file at such a name
that appeared after that start is the unfinished run's own, even if it was killed before it
could record it (no other file was at those names when it started), and the next run removes it.
And the file named ``final`` (``summary.json``) is written only by :meth:`RunFolder.complete`,
just before the record says complete; an interrupted run removes it again.

So a folder holds a finished run exactly when its record's ``status`` is ``"complete"``
(:func:`read_record` reads it, :func:`is_complete` also checks every listed file's hash): the
record decides. ``summary.json`` is moved aside first and written last, so it stands beside a
record that is not complete only when a run was killed within milliseconds of its start or its end.
A record is trusted only as far as its names go: every name it lists must be a flat file name
(no folders, no ``..``), so a hand-written record can never make prosthand touch a file outside
its folder.
"""

from __future__ import annotations

import datetime
import fcntl
import hashlib
import json
import os
import shutil
import stat
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ._arrays import jsonable
from ._files import describe_kind, ensure_folder, remove_stale_temporaries, write_atomic
from ._reading import read_regular
from .errors import OutputError

__all__ = ["RunFolder", "read_record", "is_complete", "flat_name_problem", "RECORD", "PREVIOUS", "FORMAT"]

RECORD = "prosthand-run.json"
PREVIOUS = "prosthand-previous-run"
FORMAT = "prosthand-run/1"
_RECORD_MAX_BYTES = 1 << 20  # a record lists a few dozen files: far below


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _file_record(path: Path) -> dict[str, Any]:
    digest = hashlib.sha256()
    size = 0
    with open(path, "rb") as stream:
        for chunk in iter(lambda: stream.read(1 << 20), b""):
            digest.update(chunk)
            size += len(chunk)
    return {"name": path.name, "bytes": size, "sha256": digest.hexdigest()}


def _matches(path: Path, record: dict[str, Any]) -> bool:
    """`path` is a regular file with the recorded size and hash."""
    try:
        info = os.lstat(path)
        if not stat.S_ISREG(info.st_mode) or info.st_size != record.get("bytes"):
            return False
        return _file_record(path)["sha256"] == record.get("sha256")
    except OSError:
        return False


def flat_name_problem(name: Any) -> str | None:
    """Why `name` cannot be an output file's name (``None`` when it can): a flat file name, not starting with
    ``.``, without separators or NUL, at most 255 bytes, other than the record's and the previous run's."""
    if not isinstance(name, str) or not name:
        return "expected a non-empty string"
    if name in (RECORD, PREVIOUS) or name.startswith(".") or "/" in name or "\0" in name \
            or (os.altsep and os.altsep in name) or len(name.encode("utf-8", "surrogatepass")) > 255:
        return f"'{name}' is not a flat file name (no folders, not starting with '.', at most 255 bytes)"
    return None


def _check_entries(entries: Any, where: str) -> None:
    """A record's file list: each entry a flat name, its size and SHA-256; no name twice."""
    if not isinstance(entries, list):
        raise ValueError(f"{where} is not a list")
    seen: set[str] = set()
    for entry in entries:
        if not isinstance(entry, dict):
            raise ValueError(f"{where} holds {entry!r}, not a file entry")
        problem = flat_name_problem(entry.get("name"))
        if problem:
            raise ValueError(f"{where}: {problem}")
        size, digest = entry.get("bytes"), entry.get("sha256")
        if isinstance(size, bool) or not isinstance(size, int) or size < 0 or not (
                isinstance(digest, str) and len(digest) == 64 and all(c in "0123456789abcdef" for c in digest)):
            raise ValueError(f"{where}: '{entry['name']}' lacks a size or a SHA-256")
        if entry["name"] in seen:
            raise ValueError(f"{where}: '{entry['name']}' is listed twice")
        seen.add(entry["name"])


def _check_record(data: Any) -> None:
    """Raise ValueError unless `data` is a run record of :data:`FORMAT` (names flat, entries complete)."""
    if not (isinstance(data, dict) and data.get("format") == FORMAT):
        raise ValueError(f"not of the format {FORMAT}")
    if not isinstance(data.get("status"), str):
        raise ValueError("no status")
    _check_entries(data.get("files"), "its files")
    planned = data.get("planned", [])
    if not isinstance(planned, list) or any(flat_name_problem(n) for n in planned):
        raise ValueError("its planned names are not flat file names")
    if not isinstance(data.get("started_epoch", 0.0), (int, float)) or isinstance(data.get("started_epoch"), bool):
        raise ValueError("its start time is not a number")
    previous = data.get("previous")
    if previous is not None:
        if not isinstance(previous, dict):
            raise ValueError("its 'previous' entry is not a run")
        _check_entries(previous.get("files"), "its previous run's files")


def read_record(folder: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The run record of `folder` (``None`` when it has none).

    Raises:
        OutputError: ``prosthand-run.json`` is there but is not a prosthand run record (not a
            regular file, too large, not JSON, of another format, or listing names that are not
            flat file names: a record never makes prosthand touch a file outside its folder).
    """
    path = Path(folder) / RECORD
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise OutputError(f"{path}: cannot be read ({exc.strerror or exc})") from None

    def refuse(message: str) -> OutputError:
        return OutputError(f"{path}: {message}; it is not a prosthand run record, and the folder is left as it is: "
                           "move the file or choose another output folder")

    if not stat.S_ISREG(mode):
        raise refuse(f"is {describe_kind(mode)}")
    text = read_regular(path, _RECORD_MAX_BYTES, refuse, what="run records")
    try:
        data = json.loads(text.decode("utf-8"))
        _check_record(data)
    except ValueError as exc:  # JSON and Unicode errors are ValueErrors
        raise refuse(str(exc)) from None
    return data


def _is_record_of(prev_folder: Path, previous: dict[str, Any]) -> bool:
    """``prev_folder/prosthand-run.json`` is the record copy of the run `previous` describes (same start)."""
    try:
        copy = read_record(prev_folder)
    except OutputError:
        return False
    return copy is not None and copy.get("started") == previous.get("started")


def is_complete(folder: str | os.PathLike[str]) -> bool:
    """`folder` holds a finished run: its record says ``"complete"`` and every file it lists is intact."""
    record = read_record(folder)
    return (record is not None and record.get("status") == "complete"
            and all(_matches(Path(folder) / f["name"], f) for f in record["files"]))


class RunFolder:
    """An output folder owned by one run while it writes (a context manager; see the module docstring).

    Usage::

        with RunFolder("out", planned=["results.npz", "summary.json"], command="simulate") as folder:
            result.save(folder.path("results.npz")); folder.record("results.npz")
            folder.write("summary.json", data)       # write_atomic + record
            folder.complete()

    Leaving the block without :meth:`complete` or :meth:`fail` marks the run ``"interrupted"``
    (a ``KeyboardInterrupt`` or other ``BaseException``) or ``"failed"`` (an exception).

    Args:
        path: The folder (created with its parents if missing).
        planned: Every file name the run may write (flat names, no folders); the record
            ``prosthand-run.json`` is implied.
        command: What writes it (stored in the record), e.g. ``"simulate"``.
        bytes_needed: An estimate of the run's output size, bytes: less free space is refused.
        metadata: JSON-able facts stored in the record (e.g. the configuration).

    Raises (on entering):
        InputError: `path` is empty or starts with an unexpanded ``~``.
        OutputError: The folder cannot be created or written, is busy (another run holds it),
            holds a file the run would replace that prosthand did not write (or that changed),
            a sub-folder or link at such a name, a foreign ``prosthand-previous-run``, or has too
            little free space. Nothing in the folder has been changed then.
    """

    def __init__(self, path: str | os.PathLike[str], planned: Iterable[str], *, command: str,
                 bytes_needed: int = 0, metadata: dict[str, Any] | None = None, final: str | None = None) -> None:
        self._given = path
        self.planned = tuple(dict.fromkeys(planned))
        for name in self.planned:
            problem = flat_name_problem(name)
            if problem:
                raise OutputError(f"cannot be an output file's name: {problem}")
        if final is not None and final not in self.planned:
            raise OutputError(f"the final file '{final}' is not one of the planned outputs")
        self.final = final
        self.command = command
        self.bytes_needed = int(bytes_needed)
        self.metadata = dict(metadata or {})
        self.folder: Path | None = None
        self.status: str | None = None
        self._lock: int | None = None
        self._record: dict[str, Any] = {}

    # entering: the checks, then setting the previous run aside ------------------------------------
    def __enter__(self) -> "RunFolder":
        folder = ensure_folder(self._given)
        if folder.name == PREVIOUS:
            raise OutputError(f"{folder} is where prosthand keeps a previous run; choose another output folder")
        self.folder = folder
        self._acquire_lock()
        try:
            self._prepare()
        except BaseException as exc:  # an interrupt may land just after the run started
            self.__exit__(type(exc), exc, exc.__traceback__)
            raise
        return self

    def _acquire_lock(self) -> None:
        try:
            self._lock = os.open(self.folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        except OSError as exc:
            raise OutputError(f"cannot open the output folder {self.folder}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._lock)
            self._lock = None
            try:
                other = read_record(self.folder) or {}
            except OutputError:
                other = {}
            who = f" (pid {other.get('pid')}, started {other.get('started')})" if other.get("pid") else ""
            raise OutputError(f"the output folder {self.folder} is in use by another prosthand run{who}; wait "
                              "for it to finish or choose another folder") from None

    def _release_lock(self) -> None:
        if self._lock is not None:
            os.close(self._lock)  # closing the descriptor releases the flock
            self._lock = None

    def _prepare(self) -> None:
        folder = self.folder
        prev_folder = folder / PREVIOUS
        remove_stale_temporaries(folder)
        if os.path.isdir(prev_folder) and not os.path.islink(prev_folder):
            remove_stale_temporaries(prev_folder)
        old = read_record(folder)
        old_status = (old or {}).get("status")
        old_files = list(old["files"]) if old else []
        old_previous = (old or {}).get("previous") or None
        current = {f["name"]: f for f in old_files if _matches(folder / f["name"], f)}
        taken = self._taken_over(old, current) if old_status != "complete" else {}
        # a run killed while it set the previous run aside left some of that run's files at the top
        pending = {f["name"]: f for f in old_previous["files"]
                   if f["name"] not in current and _matches(folder / f["name"], f)} \
            if old_status == "starting" and old_previous else {}
        listed = {f["name"] for f in old_files}
        for name in self.planned:
            self._check_name(folder / name, name in current or name in pending or name in taken, name in listed)
        prev_found = self._check_previous(prev_folder, old_previous)
        self._check_space()
        if old_status == "complete":
            # the old run is set aside (summary.json first: it never stays beside a part of the files);
            # a leftover previous run (its deletion was cut short) goes first
            for path in prev_found:
                path.unlink(missing_ok=True)
            to_delete = list(pending.values())
            to_move = sorted(current.values(), key=lambda f: f["name"] != "summary.json")
            previous = {"folder": PREVIOUS, **{k: old.get(k) for k in ("command", "status", "started", "finished")},
                        "files": to_move} if to_move else None
        else:
            # a failed, interrupted or killed run: its files go, the last complete run stays set aside
            to_delete, to_move = [*current.values(), *taken.values()], list(pending.values())
            previous = old_previous if prev_found or pending else None
        self._record = {"format": FORMAT, "command": self.command, "status": "starting", "pid": os.getpid(),
                        "started": _now(), "started_epoch": time.time(), "finished": None, "reason": None,
                        "planned": list(self.planned), "files": to_delete, "previous": previous,
                        "metadata": self.metadata}
        self._save_record()  # the first write: it proves the folder writable, and lists what follows
        try:
            for entry in to_delete:
                (folder / entry["name"]).unlink(missing_ok=True)
            if to_move:
                prev_folder.mkdir(exist_ok=True)
                if old_status == "complete":
                    write_atomic(prev_folder / RECORD, (json.dumps(old, indent=2) + "\n").encode())
                for entry in to_move:
                    os.replace(folder / entry["name"], prev_folder / entry["name"])
        except OSError as exc:
            raise OutputError(f"cannot set the previous run in {folder} aside ({exc.strerror or exc}); nothing of it "
                              f"is lost: its record {folder / RECORD} lists where each file is") from None
        self.status = "running"
        self._record.update(files=[], status="running")
        self._save_record()

    def _taken_over(self, old: dict[str, Any] | None, current: dict[str, dict[str, Any]]) -> dict[str, dict]:
        """Files an unfinished run wrote but had not recorded yet: at a name it planned, made after it started.

        (When that run started, no file but its own was at those names; one that appeared there since,
        while it ran or after it was killed, is taken as its own.)
        """
        if not old or not isinstance(old.get("started_epoch"), (int, float)):
            return {}
        taken = {}
        for name in old.get("planned", []):
            path = self.folder / name
            try:
                info = os.lstat(path)
            except OSError:
                continue
            if name not in current and stat.S_ISREG(info.st_mode) and info.st_mtime >= old["started_epoch"] - 1.0:
                taken[name] = {"name": name, "bytes": info.st_size, "sha256": _file_record(path)["sha256"]}
        return taken

    def _check_name(self, path: Path, ours: bool, listed: bool) -> None:
        try:
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            return
        if not stat.S_ISREG(mode):
            raise OutputError(f"{path} is {describe_kind(mode)}, and this run writes a file of that name; the folder "
                              "is left as it is: move it or choose another output folder")
        if not ours:
            why = "was changed after prosthand wrote it" if listed else "was not written by prosthand"
            raise OutputError(f"{path} {why}, and this run would replace it; the folder is left as it is: move the "
                              "file or choose another output folder")

    def _check_previous(self, prev_folder: Path, previous: dict[str, Any] | None) -> list[Path]:
        """The files of ``prosthand-previous-run/`` (all of them prosthand's, or an OutputError)."""
        try:
            mode = os.lstat(prev_folder).st_mode
        except FileNotFoundError:
            return []
        if not stat.S_ISDIR(mode):
            raise OutputError(f"{prev_folder} is {describe_kind(mode)}; prosthand keeps a previous run there: move it "
                              "or choose another output folder")
        records = {f["name"]: f for f in (previous or {}).get("files", [])}
        found = []
        for entry in sorted(os.scandir(prev_folder), key=lambda e: e.name):
            path = Path(entry.path)
            if entry.name == RECORD and previous and _is_record_of(prev_folder, previous):
                found.append(path)
            elif entry.name in records and _matches(path, records[entry.name]):
                found.append(path)
            else:
                raise OutputError(f"{path} was not written by prosthand (or changed since), and {prev_folder} is where "
                                  "prosthand keeps the previous run; move it or choose another output folder")
        return found

    def _check_space(self) -> None:
        if self.bytes_needed <= 0:
            return
        try:
            free = shutil.disk_usage(self.folder).free
        except OSError:
            return
        if free < self.bytes_needed:
            raise OutputError(f"the output folder {self.folder} has {free / 1e6:.1f} MB free; this run writes about "
                              f"{self.bytes_needed / 1e6:.1f} MB; the folder is left as it is")

    # writing ------------------------------------------------------------------------------------------
    def path(self, name: str) -> Path:
        """The path of planned output `name` (to give a writer; then :meth:`record` it)."""
        if name not in self.planned:
            raise OutputError(f"'{name}' is not one of this run's planned outputs ({', '.join(self.planned)})")
        if self.status != "running":
            raise OutputError(f"the run in {self.folder} is not writing (status {self.status})")
        return self.folder / name

    def record(self, name_or_path: str | os.PathLike[str]) -> Path:
        """Add a written output to the record (size and SHA-256), so later runs know it is prosthand's."""
        return self.record_all([name_or_path])[0]

    def record_all(self, names_or_paths: Sequence[str | os.PathLike[str]]) -> list[Path]:
        """:meth:`record` for several written outputs, with one rewrite of the record; returns their paths."""
        paths = [self.path(Path(name).name) for name in names_or_paths]
        entries: dict[str, dict[str, Any]] = {}
        for entry in map(_file_record, paths):  # a name given twice: recorded once, at its last place (as record())
            entries.pop(entry["name"], None)
            entries[entry["name"]] = entry
        self._record["files"] = [f for f in self._record["files"] if f["name"] not in entries] + list(entries.values())
        self._save_record()
        return paths

    def write(self, name: str, data: bytes) -> Path:
        """Write planned output `name` atomically and record it."""
        write_atomic(self.path(name), data)
        return self.record(name)

    def previous_text(self) -> str:
        """"; the previous run is kept in DIR/prosthand-previous-run" when one is set aside, else ""."""
        if self._record.get("previous") and (self.folder / PREVIOUS).is_dir():
            return f"; the previous run is kept in {self.folder / PREVIOUS}"
        return ""

    @property
    def files(self) -> list[Path]:
        """The outputs written so far, in order, and the record itself."""
        return [self.folder / f["name"] for f in self._record.get("files", [])] + [self.folder / RECORD]

    def _save_record(self) -> None:
        write_atomic(self.folder / RECORD, (json.dumps(self._record, indent=2, default=jsonable) + "\n").encode())

    # leaving ------------------------------------------------------------------------------------------
    def complete(self, final: bytes | None = None) -> None:
        """Mark the run complete, then delete the previous run set aside in ``prosthand-previous-run/``.

        Args:
            final: The content of the `final` file named when the folder was opened (e.g. the summary),
                written here, just before the record says complete.
        """
        if (final is None) != (self.final is None):
            raise OutputError(f"complete() takes the final file's content exactly when one was named ({self.final})")
        if final is not None:
            self.write(self.final, final)
        self._finish("complete", None)
        previous = self._record.get("previous")
        if previous:
            prev_folder = self.folder / PREVIOUS
            for entry in previous["files"]:
                path = prev_folder / entry["name"]
                if _matches(path, entry):
                    path.unlink()
            if _is_record_of(prev_folder, previous):
                (prev_folder / RECORD).unlink()
            try:
                prev_folder.rmdir()
            except OSError:
                pass  # something was put there meanwhile: keep it, the next run will say so
            self._record["previous"] = None
            self._save_record()

    def fail(self, reason: str, status: str = "failed") -> None:
        """Mark the run failed (or ``"interrupted"``) with a one-line `reason`; the previous run stays aside."""
        self._finish(status, reason)

    def _finish(self, status: str, reason: str | None) -> None:
        if self.status != "running":
            raise OutputError(f"the run in {self.folder} has already ended ({self.status})")
        self.status = status
        self._record.update(status=status, finished=_now(), reason=reason)
        self._save_record()

    def _withdraw_final(self) -> None:
        """Remove the final file of a run that did not complete: it only ever stands beside a complete record."""
        if self.final is None:
            return
        entry = next((f for f in self._record.get("files", []) if f["name"] == self.final), None)
        if entry is not None and _matches(self.folder / self.final, entry):
            (self.folder / self.final).unlink()
            self._record["files"] = [f for f in self._record["files"] if f["name"] != self.final]

    def __exit__(self, kind, exc, traceback) -> None:
        try:
            if self.status == "running":
                interrupted = kind is not None and not issubclass(kind, Exception)
                reason = "interrupted" if interrupted else (f"{exc}" if exc is not None else "ended without complete()")
                try:
                    self._withdraw_final()
                    self.fail(reason.splitlines()[0] if reason else "failed",
                              "interrupted" if interrupted else "failed")
                except (OutputError, OSError):
                    pass  # the disk refuses even the record: the exception in flight says why
        finally:
            self._release_lock()
