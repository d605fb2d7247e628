"""The distributed engine: chunks of trials as tasks on a running Dask scheduler (``--scheduler ADDRESS``).

The same task as the local engine's (:func:`prosthand.sweep.trial.run_chunk`) is submitted in a
bounded window (four chunks per worker thread in flight), and results come back as they finish,
to be streamed into the table. Each worker needs prosthand installed (the same version) and the
hand's URDF at the same path (the embedded hand needs nothing). A worker plugin sets the BLAS thread
variables to 1 on every worker (a Dask nanny already starts its worker processes so); start one
single-threaded worker per core (``dask worker ADDRESS --nworkers N --nthreads 1``).

A worker that dies mid-trial costs its task a retry: the scheduler runs it again on another worker
(up to ``distributed.scheduler.allowed-failures`` times, 3 by default), then the chunk is split and
retried alone like the local engine's; only a trial that kills every worker it meets is a failed row.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import signal
import socket
import subprocess
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from ..errors import InputError
from .engine import Chunk, Engine, Retries, Task, WorkerLost
from .trial import pin_blas_threads

__all__ = ["DaskEngine", "local_cluster", "CONNECT_TIMEOUT_S", "WORKERS_TIMEOUT_S"]

CONNECT_TIMEOUT_S = 5.0
"""How long to try to reach the scheduler, s (an unreachable address fails within about this)."""
WORKERS_TIMEOUT_S = 60.0
"""How long to wait for a first worker at a scheduler that has none, s."""


def _plugin():
    from distributed.diagnostics.plugin import WorkerPlugin

    class PinBlasThreads(WorkerPlugin):
        """Set the BLAS thread variables to 1 on each worker (before a trial imports numpy there)."""

        name = "prosthand-pin-blas-threads"

        def setup(self, worker) -> None:
            pin_blas_threads()

    return PinBlasThreads()


class DaskEngine(Engine):
    """Trials on the Dask cluster whose scheduler listens at `address` (e.g. ``tcp://10.0.0.5:8786``).

    Raises:
        InputError: The scheduler cannot be reached within :data:`CONNECT_TIMEOUT_S` s, or has no
            worker after :data:`WORKERS_TIMEOUT_S` s (named ``--scheduler`` with the address).
    """

    name = "dask"

    def __init__(self, address: str, *, connect_timeout: float = CONNECT_TIMEOUT_S,
                 workers_timeout: float = WORKERS_TIMEOUT_S) -> None:
        super().__init__()
        from distributed import Client

        self.address = address
        try:
            self.client = Client(address, timeout=connect_timeout, set_as_default=False)
        except Exception as exc:  # OSError, TimeoutError, ValueError for a malformed address: all one line
            detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError("--scheduler", f"cannot reach a Dask scheduler at {address} within {connect_timeout:g} s "
                             f"({detail})", address) from None
        try:
            self.client.register_plugin(_plugin())
            self.client.wait_for_workers(1, timeout=workers_timeout)
        except Exception as exc:
            self.client.close()
            raise InputError("--scheduler", f"the Dask scheduler at {address} has no worker after {workers_timeout:g} s "
                             f"({type(exc).__name__}); start some with: dask worker {address} --nthreads 1",
                             address) from None
        info = self.client.scheduler_info(n_workers=-1)["workers"]
        self.workers = max(1, sum(int(w.get("nthreads", 1)) for w in info.values()))
        self._tag = secrets.token_hex(4)

    def run(self, task: Task, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, list[dict[str, Any]] | WorkerLost]]:
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        queue = Retries(self, chunks)
        window = 4 * self.workers
        futures: dict[Any, tuple[Chunk, int]] = {}
        stream = as_completed(loop=self.client.loop)

        def submit() -> bool:
            item = queue.next()
            if item is None:
                return False
            chunk, attempt = item
            future = self.client.submit(task, list(chunk), key=f"prosthand-trials-{self._tag}-{chunk[0]}-{len(chunk)}"
                                        f"-{attempt}", pure=False)
            futures[future] = item
            stream.add(future)
            return True

        while len(futures) < window and submit():
            pass
        for future in stream:
            chunk, attempt = futures.pop(future)
            try:
                rows = future.result()
            except KilledWorker as exc:  # the scheduler retried it on other workers already
                lost = queue.lost(chunk, attempt, f"its Dask workers died ({str(exc).splitlines()[0][:200]})")
                if lost is not None:
                    yield chunk, lost
            else:
                yield chunk, rows
            future.release()
            while len(futures) < window and submit():
                pass

    def close(self, abort: bool = False) -> None:
        client, self.client = getattr(self, "client", None), None
        if client is not None:
            try:
                client.close(timeout=5)
            except Exception:  # a scheduler gone away meanwhile: nothing to release
                pass


@contextlib.contextmanager
def local_cluster(workers: int, *, timeout: float = 120.0) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """A Dask scheduler and `workers` single-threaded workers on localhost, as separate processes
    (``dask scheduler``, ``dask worker``; random free port, no dashboards), killed on leaving.

    For tests and benchmarks of the distributed path on one machine. Yields ``(address, worker
    processes)``; each process leads its own session (``os.killpg(p.pid, SIGKILL)`` kills one worker).
    """
    from distributed import Client

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).with_name("dask"))

    def start(*args: str) -> subprocess.Popen:
        return subprocess.Popen([dask, *args, "--dashboard-address", ":0"], start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    processes = [start("scheduler", "--host", "127.0.0.1", "--port", str(port))]
    try:
        processes += [start("worker", address, "--nthreads", "1", "--death-timeout", "60", "--name", f"w{i}")
                      for i in range(workers)]
        with Client(address, timeout=timeout) as client:  # the scheduler is up
            if workers:
                client.wait_for_workers(workers, timeout=timeout)
        yield address, processes[1:]
    finally:
        for process in processes:
            if process.poll() is None:
                try:
                    os.killpg(process.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            process.wait(timeout=30)
