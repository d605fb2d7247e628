"""The local engine: a pool of worker processes on this machine, one hand and one BLAS thread each.

The workers are started with the ``spawn`` method and every BLAS thread variable set to 1 in
their environment (:data:`~prosthand.sweep.trial.BLAS_THREAD_VARIABLES`), so each loads numpy with a
single thread: the pool is the parallelism. A worker ignores Ctrl-C (the sweep's process stops
them and keeps the rows so far). A worker that dies (killed, out of memory) breaks a Python pool
as a whole, and which chunk killed it is not known: the pool is started again and the chunks that
were in flight are run again, one at a time (so that a chunk that kills its worker again is the
one charged; :class:`~prosthand.sweep.engine.Engine`'s retries).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..errors import ConfigError
from .engine import Chunk, Engine, Retries, Task, WorkerLost
from .trial import blas_threads_pinned, pin_blas_threads

__all__ = ["LocalEngine", "MAX_WORKERS"]

MAX_WORKERS = 1024


def _init_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep process's to handle
    pin_blas_threads()


class LocalEngine(Engine):
    """A process pool of `workers` processes (default: the machine's cores).

    Raises:
        ConfigError: `workers` not an integer in [1, MAX_WORKERS] (named ``--workers``).
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        super().__init__()
        workers = (os.cpu_count() or 1) if workers is None else workers
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
            raise ConfigError("--workers", f"expected an integer in [1, {MAX_WORKERS}], got {workers!r}", workers)
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def _start(self) -> ProcessPoolExecutor:
        self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_init_worker)
        return self._pool

    def run(self, task: Task, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, list[dict[str, Any]] | WorkerLost]]:
        queue = Retries(self, chunks)
        pool = self._pool or self._start()
        pending: dict[Future, tuple[Chunk, int]] = {}
        alone = False  # a chunk that was in flight when a worker died runs alone: a second death names it
        while True:
            refused = False  # the pool broke before its futures said so
            while len(pending) < 2 * self.workers and not alone:
                if queue.suspects and pending:
                    break  # let the others finish first
                alone = queue.suspects
                item = queue.next()
                if item is None:
                    break
                try:
                    with blas_threads_pinned():  # the pool starts its processes at a submit: they inherit it
                        pending[pool.submit(task, list(item[0]))] = item
                except BrokenProcessPool:
                    queue.put_back(item)  # it has not run
                    alone, refused = False, True
                    break
            if not pending:
                if not refused:
                    return
                pool = self._restart(pool)
                continue
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            alone = False
            broken = refused
            for future in done:
                chunk, attempt = pending.pop(future)
                try:
                    rows = future.result()
                except BrokenProcessPool:
                    broken = True
                    lost = queue.lost(chunk, attempt, "a worker process died")
                    if lost is not None:
                        yield chunk, lost
                    continue
                yield chunk, rows
            if broken:  # every chunk in flight is lost with the pool
                for future, (chunk, attempt) in list(pending.items()):
                    lost = queue.lost(chunk, attempt, "a worker process died")
                    if lost is not None:
                        yield chunk, lost
                pending.clear()
                pool = self._restart(pool)

    def _restart(self, broken: ProcessPoolExecutor) -> ProcessPoolExecutor:
        _stop(broken, wait=False)
        return self._start()

    def close(self, abort: bool = False) -> None:
        """Stop the pool: after the chunks in flight, or (`abort`, on an interrupt) at once."""
        pool, self._pool = self._pool, None
        if pool is not None:
            _stop(pool, wait=not abort)


def _stop(pool: ProcessPoolExecutor, *, wait: bool) -> None:
    """Shut `pool` down; without `wait`, terminate its processes (also one it started after it broke, which
    its own clean-up does not know of, and which would keep the interpreter from exiting)."""
    def known() -> list:
        return list((getattr(pool, "_processes", None) or {}).values())

    processes = known()  # before the shutdown too: a broken pool's manager may drop a live process from its table
    pool.shutdown(wait=wait, cancel_futures=True)
    manager = getattr(pool, "_executor_manager_thread", None)
    if getattr(pool, "_broken", False) and manager is not None and manager.is_alive():  # a broken pool's manager
        # ends on its own (it only cleans up); once it has, it can start no process we would not see
        manager.join(timeout=5.0)
    processes += [p for p in known() if p not in processes]
    for process in processes:  # their chunks are not recorded: they run again
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5.0)
