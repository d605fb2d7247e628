"""A sweep's output folder: one sweep per folder, continued with ``--resume``, never a user's file touched.

The folder holds ``prosthand-sweep.json`` (the record), ``parts/part-NNNNNN.parquet`` while the sweep
runs (see :mod:`prosthand.sweep.table`), then ``trials.parquet``, ``summary.json`` and the plots. The
rules, after :mod:`prosthand.run_folder`'s:

1. **One sweep at a time**: an exclusive ``flock`` on the folder (released by the kernel however the
   process ends); a second sweep into a busy folder is refused.
2. **Only an empty folder or a sweep's own.** A folder that is not empty and has no sweep record is
   refused (naming a file in it); so is a sweep folder without ``--resume`` (naming its state).
3. **A resumed sweep is the same sweep**: the record holds the sweep's identity (the normalised
   sweep file, the base configuration, trials, seed, the hand's URDF); ``--resume`` with another one
   is refused, naming the keys that differ and both values.
4. **Only its own files are replaced**: an output the record lists must still have the recorded size
   and SHA-256 (each output is recorded as soon as it is written); after a session that was killed
   (its record still says "running"), a file at an output's name written since that session started
   is its own; anything else is refused.

The record says ``"status": "running"`` while a session works, ``"complete"`` once every output is
written, ``"interrupted"`` or ``"failed"`` with a reason; ``sessions`` lists each session's engine,
workers, trials run and wall time.
"""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import stat
import time
from pathlib import Path
from typing import Any

from .._arrays import jsonable
from .._files import ensure_folder, remove_stale_temporaries, write_atomic
from .._reading import read_regular
from ..errors import OutputError
from ..run_folder import _file_record, _matches

__all__ = ["SweepFolder", "read_sweep_record", "RECORD", "FORMAT", "differences"]

RECORD = "prosthand-sweep.json"
FORMAT = "prosthand-sweep/1"
_RECORD_MAX_BYTES = 16 << 20


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def read_sweep_record(folder: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The sweep record of `folder` (``None`` when it has none).

    Raises:
        OutputError: ``prosthand-sweep.json`` is there but is not a sweep record.
    """
    path = Path(folder) / RECORD
    if not os.path.lexists(path):
        return None

    def refuse(message: str) -> OutputError:
        return OutputError(f"{path}: {message}; it is not a prosthand sweep record, and the folder is left as it is")

    if os.path.islink(path):
        raise refuse("is a symbolic link")
    try:  # read_regular refuses a FIFO, a device or a folder at that name
        data = json.loads(read_regular(path, _RECORD_MAX_BYTES, refuse, what="sweep records").decode("utf-8"))
    except ValueError as exc:
        raise refuse(str(exc)) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("identity"), dict) \
            or not isinstance(data.get("files", []), list) or not isinstance(data.get("sessions", []), list):
        raise refuse(f"not of the format {FORMAT}")
    for entry in data.get("files", []):
        name = entry.get("name") if isinstance(entry, dict) else None
        if not isinstance(name, str) or "/" in name or name.startswith(".") or name in (RECORD, ""):
            raise refuse(f"it lists {name!r}, not a flat file name")
    return data


def _flat(data: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(data, dict):
        out: dict[str, Any] = {}
        for key, value in data.items():
            out.update(_flat(value, f"{prefix}.{key}" if prefix else str(key)))
        return out or {prefix: {}}
    return {prefix: data}


def differences(stored: dict[str, Any], asked: dict[str, Any]) -> list[str]:
    """What differs between two identities, one ``key: X in the folder, Y asked`` per key."""
    a, b = _flat(stored), _flat(asked)
    out = []
    for key in sorted(set(a) | set(b)):
        if a.get(key, "(unset)") != b.get(key, "(unset)"):
            out.append(f"{key}: {json.dumps(a.get(key, '(unset)'))} in the folder, {json.dumps(b.get(key, '(unset)'))} "
                       "asked")
    return out


class SweepFolder:
    """The output folder of a sweep session (a context manager; see the module docstring).

    Args:
        path: The folder (created if missing). identity: The sweep's identity (plain data).
        outputs: The names of the final files (``trials.parquet``, ``summary.json``, the plots).
        resume: Continue the sweep the folder holds (an empty folder starts one).
        metadata: More to keep in the record (versions, the hand).

    Raises (on entering):
        OutputError: Busy, not empty and not a sweep, a sweep without `resume`, another sweep's
            identity, or an output that prosthand did not write; nothing is changed then.
    """

    def __init__(self, path, identity: dict[str, Any], outputs: list[str], *, resume: bool,
                 metadata: dict[str, Any] | None = None) -> None:
        self._given = path
        self.identity = identity
        self.outputs = list(outputs)
        self.resume = resume
        self.metadata = dict(metadata or {})
        self.path: Path | None = None
        self.record: dict[str, Any] = {}
        self.status: str | None = None
        self._lock: int | None = None
        self._started = time.perf_counter()

    def __enter__(self) -> "SweepFolder":
        self.path = ensure_folder(self._given)
        self._lock = os.open(self.path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._release()
            raise OutputError(f"the output folder {self.path} is in use by another prosthand sweep; wait for it "
                              "to finish or choose another folder") from None
        try:
            self._prepare()
        except BaseException:
            self._release()
            raise
        return self

    def _prepare(self) -> None:
        folder = self.path
        remove_stale_temporaries(folder)
        old = read_sweep_record(folder)
        if old is None:
            entries = sorted(os.listdir(folder))
            if entries:
                raise OutputError(f"{folder} is not empty and holds no sweep (it has '{entries[0]}'"
                                  f"{f' and {len(entries) - 1} more' if len(entries) > 1 else ''}); prosthand sweep "
                                  "writes into an empty folder or continues its own sweep: choose another folder")
            self.record = {"format": FORMAT, "command": "sweep", "identity": self.identity, "sessions": [], "files": [],
                           "planned": self.outputs}
        else:
            status = old.get("status")
            if not self.resume:
                raise OutputError(f"{folder} holds a sweep ({status}, started {old.get('started')}); continue it with "
                                  "--resume, or choose another folder")
            diff = differences(old["identity"], self.identity)
            if diff:
                shown = "; ".join(diff[:4]) + (f"; and {len(diff) - 4} more" if len(diff) > 4 else "")
                raise OutputError(f"{folder} holds another sweep, refused for --resume: {shown}")
            self._check_outputs(old)
            self.record = old
        self.record.update(status="running", pid=os.getpid(), started=self.record.get("started") or _now(),
                           finished=None, reason=None, metadata=self.metadata)
        self.record["sessions"].append({"started": _now(), "started_epoch": time.time(), "finished": None,
                                        "trials_run": 0, "wall_time_s": None})
        self.status = "running"
        self.save()

    def _check_outputs(self, old: dict[str, Any]) -> None:
        listed = {f["name"]: f for f in old.get("files", []) if isinstance(f, dict)}
        last = old["sessions"][-1] if old.get("sessions") and isinstance(old["sessions"][-1], dict) else {}
        killed = old.get("status") == "running"  # a session killed before it could record what it wrote last
        since = last.get("started_epoch") if isinstance(last.get("started_epoch"), (int, float)) else None
        for name in self.outputs:
            path = self.path / name
            try:
                info = os.lstat(path)
            except FileNotFoundError:
                continue
            if not stat.S_ISREG(info.st_mode):
                raise OutputError(f"{path} is not a regular file, and this sweep writes a file of that name; the "
                                  "folder is left as it is: move it or choose another folder")
            ours = (name in listed and _matches(path, listed[name])) or (
                killed and since is not None and info.st_mtime >= since - 1.0)
            if not ours:
                why = "was changed after prosthand wrote it" if name in listed else "was not written by this sweep"
                raise OutputError(f"{path} {why}, and the sweep would replace it; the folder is left as it is: move "
                                  "the file or choose another folder")

    def save(self) -> None:
        write_atomic(self.path / RECORD, (json.dumps(self.record, indent=2, default=jsonable) + "\n").encode())

    def session(self, **values: Any) -> None:
        """Update this session's entry (trials_run, engine, workers, retries) and save the record."""
        self.record["sessions"][-1].update(values, wall_time_s=time.perf_counter() - self._started)
        self.save()

    def written(self, path: Path) -> Path:
        """Record an output just written (size and SHA-256), so that a later session knows it is this sweep's."""
        entry = _file_record(Path(path))
        self.record["files"] = [f for f in self.record["files"] if f["name"] != entry["name"]] + [entry]
        self.save()
        return Path(path)

    def complete(self) -> None:
        """Mark the sweep complete (every output written and recorded)."""
        self._finish("complete", None)

    def _finish(self, status: str, reason: str | None) -> None:
        self.status = status
        self.record.update(status=status, finished=_now(), reason=reason)
        self.record["sessions"][-1].update(finished=_now(), wall_time_s=time.perf_counter() - self._started)
        self.save()

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def __exit__(self, kind, exc, traceback) -> None:
        try:
            if self.status == "running":
                interrupted = kind is not None and not issubclass(kind, Exception)
                reason = "interrupted" if interrupted else (str(exc).splitlines()[0] if exc else "ended early")
                try:
                    self._finish("interrupted" if interrupted else "failed", reason)
                except (OutputError, OSError):
                    pass  # the disk refuses even the record: the exception in flight says why
        finally:
            self._release()
