"""The engine interface: run chunks of trials somewhere, hand back their rows as they finish.

An engine takes a task (a picklable function of a list of trial ids returning one row per id,
:func:`prosthand.sweep.trial.run_chunk` bound to a :class:`~prosthand.sweep.trial.Job`) and an
iterator of chunks, keeps a bounded number of chunks in flight (so that memory does not grow with
the number of trials), and yields ``(chunk, rows)`` in completion order. A worker that dies costs
its chunks a retry; a chunk whose worker died :attr:`Engine.max_attempts` times is split into single
trials, and a single trial that loses its worker that many times comes back as :class:`WorkerLost`
(the caller writes it as a failed row). Two implementations: :class:`~prosthand.sweep.local.LocalEngine`
(a process pool on this machine) and :class:`~prosthand.sweep.dask_engine.DaskEngine` (a running
Dask scheduler and its workers).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

__all__ = ["Engine", "WorkerLost", "Chunk", "Task"]

Chunk = tuple[int, ...]
Task = Callable[[list[int]], list[dict[str, Any]]]


@dataclass(frozen=True)
class WorkerLost:
    """A chunk whose worker died on every attempt. attempts: how many; detail: the last error, one line."""

    attempts: int
    detail: str


class Engine(ABC):
    """Runs chunks of trials (see the module docstring); a context manager (``close`` on leaving).

    Attributes:
        name: "local" or "dask". workers: How many trials run at once. retries: Chunks run again
            after a worker died, so far. max_attempts: Attempts of a chunk before it is split (and of
            a single trial before it is :class:`WorkerLost`).
    """

    name: str = ""
    workers: int = 0
    max_attempts: int = 3

    def __init__(self) -> None:
        self.retries = 0

    @abstractmethod
    def run(self, task: Task, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, list[dict[str, Any]] | WorkerLost]]:
        """Yield ``(chunk, rows)`` (or ``(chunk, WorkerLost)``) as chunks finish, in completion order."""

    def close(self, abort: bool = False) -> None:
        """Release the workers (idempotent); `abort`: at once, dropping the chunks in flight (an interrupt)."""

    def __enter__(self) -> "Engine":
        return self

    def __exit__(self, kind, exc, traceback) -> None:
        self.close(abort=kind is not None)


class Retries:
    """The retry book-keeping both engines share: the chunks to run again, and which ones to give up.

    ``lost(chunk, attempt, detail)`` queues the chunk again (attempt + 1), splits a many-trial chunk
    that has used its attempts into single trials, and returns a :class:`WorkerLost` for a single
    trial that has (the caller yields it).
    """

    def __init__(self, engine: Engine, chunks: Iterable[Chunk]) -> None:
        self.engine = engine
        self._fresh = iter(chunks)
        self._again: deque[tuple[Chunk, int]] = deque()
        self._front: list[tuple[Chunk, int]] = []

    @property
    def suspects(self) -> bool:
        """Chunks wait to run again (an engine that cannot tell which chunk killed a worker runs them alone)."""
        return bool(self._again) and not self._front

    def next(self) -> tuple[Chunk, int] | None:
        """The next chunk to submit and its attempt number (0 for a first run), or None when there is none."""
        if self._front:
            return self._front.pop()
        if self._again:
            return self._again.popleft()
        chunk = next(self._fresh, None)
        return None if chunk is None else (tuple(chunk), 0)

    def put_back(self, item: tuple[Chunk, int]) -> None:
        """A chunk that could not be submitted (it did not run): first in line again, no attempt charged."""
        self._front.append(item)

    def lost(self, chunk: Chunk, attempt: int, detail: str) -> WorkerLost | None:
        self.engine.retries += 1
        if attempt + 1 < self.engine.max_attempts:
            self._again.append((chunk, attempt + 1))
        elif len(chunk) > 1:
            self._again.extend(((i,), 0) for i in chunk)  # each trial alone, with attempts of its own
        else:
            return WorkerLost(attempt + 1, detail)
        return None
