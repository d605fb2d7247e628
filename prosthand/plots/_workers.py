"""Rendering several figures at once in forked processes (matplotlib holds the GIL: threads would not help).

A figure takes ~0.1-0.4 s to render, mostly its text; the dozen files of a run take seconds on
one core. :func:`start_jobs` forks helpers that render a share of the files each, while the
calling process renders its own share (:func:`run_jobs`) or does something else, such as
writing the run's other files, until it waits for them. It forks only where that is safe and
useful: on Linux, from the main thread of a process with no other Python thread (a fork copies
only the calling thread: a lock held by another one would stay locked in the helper) and with
more than one CPU to run on; otherwise, and whenever a helper fails, the calling process renders
everything itself, so the outcome (the files, or the error) is always that of a serial run.

A helper blocks nothing of its parent's: it is forked with SIGINT and SIGTERM blocked, resets
them to their default action (so Ctrl-C or a SIGTERM just ends it; the parent handles them),
writes its files through :func:`prosthand._files.write_atomic` (a temporary tagged with its own
pid, removed by the next writer once it is gone) and leaves by ``os._exit`` (no buffers
flushed, no exit handlers run twice). The parent waits for it with a deadline, and kills and
reaps it on any exit, Ctrl-C included.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from typing import TypeVar

T = TypeVar("T")

_WAIT_AT_LEAST_S = 60.0  # a helper slower than this (and than 10 times the batch so far) is taken for stuck
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def can_fork() -> bool:
    """Whether forking helpers is safe here (see the module docstring) and there is a second CPU for them."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return False
    if threading.current_thread() is not threading.main_thread() or threading.active_count() > 1:
        return False
    try:
        return len(os.sched_getaffinity(0)) > 1
    except OSError:
        return False


class Batch:
    """Jobs started by :func:`start_jobs`: shares running in helper processes, the rest run by :meth:`wait`.

    Use it as a context manager, so that no helper outlives an error raised before :meth:`wait`.
    """

    def __init__(self, jobs: Sequence[Callable[[], T]], local: list[int], helpers: dict[int, list[int]]) -> None:
        self._jobs, self._local, self._helpers = jobs, local, helpers
        self._started = time.monotonic()

    def wait(self) -> list[T | None]:
        """Run this process's share, wait for the helpers, and redo here the share of any that failed.

        Returns:
            Per job, its return value when this process ran it, else ``None``.

        Raises:
            Whatever a job raises (a job that failed in a helper is run again here).
        """
        out: list[T | None] = [None] * len(self._jobs)
        try:
            for k in self._local:
                out[k] = self._jobs[k]()
            deadline = time.monotonic() + max(_WAIT_AT_LEAST_S, 10 * (time.monotonic() - self._started))
            for pid, share in list(self._helpers.items()):
                ok = _wait(pid, deadline)
                del self._helpers[pid]
                if not ok:  # the helper failed or hung: its files are made here (or its error raised here)
                    for k in share:
                        out[k] = self._jobs[k]()
            return out
        finally:
            self.close()

    def close(self) -> None:
        """Kill and reap the helpers still running (their files may be missing)."""
        for pid in list(self._helpers):
            _kill(pid)
            del self._helpers[pid]

    def __enter__(self) -> "Batch":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def start_jobs(jobs: Sequence[Callable[[], T]], costs: Sequence[float], workers: int, *, here: bool = True,
               busy: float = 0.0) -> Batch:
    """Start `jobs` (each writes its files and returns a value) across `workers` processes.

    Args:
        jobs: Callables; those run in a helper must have their effect in files (their return
            value stays in the helper: ``None`` is returned in its place).
        costs: Relative cost of each job, to share them out evenly.
        workers: Processes to use, the calling one included (1: all in this process, at ``wait``).
        here: The calling process takes a share (run by :meth:`Batch.wait`); ``False``: the helpers
            take them all, and this process is free until it waits (e.g. to write other files).
        busy: With `here`, the cost (in the units of `costs`) of the other work this process does
            before :meth:`Batch.wait`: its share is smaller by about that much.

    Returns:
        The :class:`Batch`; its :meth:`~Batch.wait` returns what :func:`run_jobs` does.
    """
    wanted = min(workers - 1, len(jobs) - 1 if here else len(jobs))  # helpers, each with a share
    if wanted < 1 or not can_fork():
        return Batch(jobs, list(range(len(jobs))), {})
    shares = _share(costs, wanted + 1 if here else wanted, busy if here else 0.0)
    local, helper_shares = (shares[0], shares[1:]) if here else ([], shares)
    helpers: dict[int, list[int]] = {}
    batch = Batch(jobs, local, helpers)
    try:
        for share in helper_shares:
            pid = _fork(jobs, share)
            if pid is None:
                local.extend(share)  # no helper: done here
            else:
                helpers[pid] = share
    except BaseException:
        batch.close()
        raise
    return batch


def run_jobs(jobs: Sequence[Callable[[], T]], costs: Sequence[float], workers: int) -> list[T | None]:
    """Run `jobs` across `workers` processes, this one included (see :func:`start_jobs`) and wait for them.

    Returns:
        Per job, its return value when this process ran it, else ``None``.

    Raises:
        Whatever a job raises (run again in this process when it failed in a helper).
    """
    with start_jobs(jobs, costs, workers) as batch:
        return batch.wait()


def _share(costs: Sequence[float], n: int, head_start: float = 0.0) -> list[list[int]]:
    """Job indices in `n` groups of about equal total cost (largest first, each to the lightest group), the
    first group starting at `head_start`."""
    groups: list[list[int]] = [[] for _ in range(n)]
    totals = [float(head_start)] + [0.0] * (n - 1)
    for k in sorted(range(len(costs)), key=lambda k: -costs[k]):
        lightest = totals.index(min(totals))
        groups[lightest].append(k)
        totals[lightest] += costs[k]
    return [sorted(g) for g in groups]


def _fork(jobs: Sequence[Callable[[], object]], share: list[int]) -> int | None:
    """Fork a helper running `share`; its pid, or ``None`` when the fork failed (the parent runs them)."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # Python >= 3.12 on OS threads (BLAS pools)
            pid = os.fork()
    except OSError:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        return None
    if pid == 0:  # the helper: never returns
        status = 1
        try:
            for sig in _STOP_SIGNALS:
                signal.signal(sig, signal.SIG_DFL)
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
            for k in share:
                jobs[k]()
            status = 0
        except BaseException:  # noqa: BLE001 - reported by the status; the parent runs the share again
            pass
        finally:
            os._exit(status)
    signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    return pid


def _wait(pid: int, deadline: float) -> bool:
    """Reap helper `pid`; True if it exited with status 0 before `deadline` (else it is killed)."""
    while True:
        try:
            done, status = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:  # reaped elsewhere (SIGCHLD ignored): its outcome is unknown
            return False
        if done:
            return os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
        if time.monotonic() > deadline:
            _kill(pid)
            return False
        time.sleep(0.005)


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ChildProcessError, ProcessLookupError):
        pass
