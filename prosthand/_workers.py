"""Rendering several figures at once in forked processes (matplotlib holds the GIL: threads would not help).

This module imports nothing but the standard library (not even :mod:`prosthand.plots`, whose import
is matplotlib's): :class:`Standby` forks its helpers before the work exists, e.g. before a
simulation, and the calling process must not pay matplotlib's import for that.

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

:class:`Standby` forks a helper ahead of its work: it warms up (e.g. imports matplotlib and renders
a first figure) while the parent computes, then waits on its end of a socket pair for a pickled
payload, builds the job list from it with the same function the parent would use, runs the jobs
(across helpers of its own, forked then: the warm-up is paid once) and sends back a reply. It leads
its own process group (a Ctrl-C at the terminal does not reach it: the parent, which handles it,
kills the group as a whole). A helper whose parent is gone reads
end-of-file and exits: it never waits for ever.
"""

from __future__ import annotations

import os
import pickle
import signal
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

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
            pid = _fork(lambda share=share: _run_share(jobs, share))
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


def _run_share(jobs: Sequence[Callable[[], object]], share: list[int]) -> None:
    for k in share:
        jobs[k]()


def _fork(body: Callable[[], object]) -> int | None:
    """Fork a helper running `body` (its exit status 0 if `body` returns, 1 if it raises); its pid, or ``None``
    when the fork failed."""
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
            body()
            status = 0
        except BaseException:  # noqa: BLE001 - reported by the status; the parent runs the share again
            pass
        finally:
            os._exit(status)
    try:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)  # a signal held meanwhile is handled here
    except BaseException:  # e.g. Ctrl-C's KeyboardInterrupt: the caller never learns the pid, so no helper is left
        _kill(pid, group=True)
        raise
    return pid


def _wait(pid: int, deadline: float, group: bool = False) -> bool:
    """Reap helper `pid`; True if it exited with status 0 before `deadline` (else it is killed, with its process
    group if `group`)."""
    while True:
        try:
            done, status = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:  # reaped elsewhere (SIGCHLD ignored): its outcome is unknown
            return False
        if done:
            return os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
        if time.monotonic() > deadline:
            _kill(pid, group)
            return False
        time.sleep(0.005)


def _kill(pid: int, group: bool = False) -> None:
    """Kill helper `pid` (with its process group, which it leads, if `group`) and reap it."""
    try:
        (os.killpg if group else os.kill)(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):  # gone already (the group too), or not yet its own group
        if group:
            _kill(pid)
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass


Build = Callable[[Any], tuple[Sequence[Callable[[], Any]], Sequence[float], Any]]  # payload -> (jobs, costs, reply)


class Standby:
    """A helper forked ahead of its work, warmed up and waiting for a payload (see the module docstring).

    The helper is the leader of its own process group: it runs the jobs of the payload across
    `workers` processes (itself and helpers it forks then, already warmed up: :func:`run_jobs`), and
    killing the group ends them all. A context manager: leaving it kills and reaps the helper,
    whatever happened. Without a helper (forking unsafe, `workers` < 1, the fork failed),
    :meth:`start` returns a batch that runs every job in this process.

    Args:
        workers: Processes running the jobs once they come (the helper and those it forks).
        build: ``build(payload) -> (jobs, costs, reply)``, called in the helper on the payload of
            :meth:`start` (and in this process if the helper failed): `reply` (picklable) is what
            :meth:`StandbyBatch.wait` returns once every job has run. It is inherited through the fork,
            never pickled: it may hold what existed before the fork (e.g. a model).
        warm: Called in the helper right after the fork (e.g. an import); its failure fails the helper.
    """

    def __init__(self, workers: int, build: Build, warm: Callable[[], object] | None = None) -> None:
        self._build, self._helper = build, _Helper()
        if workers < 1 or not can_fork():
            return
        try:
            mine, theirs = socket.socketpair()
        except OSError:  # e.g. no descriptor left: no helper, the jobs run here
            return
        try:
            pid = _fork(lambda: _stand_by(theirs, mine, build, warm, workers))
            if pid is None:
                mine.close()
                return
            self._helper.pid, self._helper.link = pid, mine
            _group(pid)
        except BaseException:  # a signal between the fork and here: no helper may be left behind
            self._helper.stop()
            raise
        finally:
            theirs.close()

    def __bool__(self) -> bool:
        return self._helper.pid is not None

    def start(self, payload: Any) -> "StandbyBatch":
        """Send `payload` to the helper (from a thread: this process goes on meanwhile), which runs the jobs.

        Returns:
            The :class:`StandbyBatch` to wait on (the jobs run in this process if there is no helper).
        """
        helper = self._helper
        if helper.pid is not None:
            try:
                data = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001 - e.g. out of memory: no helper, the jobs run here
                helper.stop()
            else:
                helper.sender = threading.Thread(target=_send, args=(helper.link, data), daemon=True)
                helper.sender.start()
        return StandbyBatch(self._build, payload, helper)

    def close(self) -> None:
        """Kill and reap the helper unless its batch has (shared with :class:`StandbyBatch`: whichever closes
        first stops it, so a signal between :meth:`start` and the batch's own ``with`` leaves none behind)."""
        self._helper.stop()

    def __enter__(self) -> "Standby":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class StandbyBatch:
    """The jobs of :meth:`Standby.start` under way in the helper. A context manager, as :class:`Batch`."""

    def __init__(self, build: Build, payload: Any, helper: "_Helper") -> None:
        self._build, self._payload, self._helper = build, payload, helper
        self._started = time.monotonic()

    def wait(self) -> Any:
        """Wait for the helper (all the jobs are run here if it failed or hung: the outcome of a serial run).

        Returns:
            The `reply` of ``build(payload)``.

        Raises:
            Whatever `build` or a job raises in this process.
        """
        try:
            helper = self._helper
            if helper.pid is not None:
                deadline = time.monotonic() + max(_WAIT_AT_LEAST_S, 10 * (time.monotonic() - self._started))
                ok = _wait(helper.pid, deadline, group=True)
                helper.pid = None  # reaped (killed with its group first if it failed): never signalled again
                reply = _receive(helper.link, deadline) if ok else b""
                self.close()
                try:
                    return pickle.loads(reply)
                except Exception:  # noqa: BLE001 - no reply or a broken one: everything is redone here
                    pass
            jobs, _, reply = self._build(self._payload)
            for job in jobs:
                job()
            return reply
        finally:
            self.close()

    def close(self) -> None:
        """Kill and reap the helper (and the processes it forked) if still running; their files may be missing."""
        self._helper.stop()

    def __enter__(self) -> "StandbyBatch":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Helper:
    """A :class:`Standby`'s helper process: its pid, its end of the link and the thread sending it the payload,
    shared by the Standby and its batch; :meth:`stop` is idempotent."""

    __slots__ = ("pid", "link", "sender")

    def __init__(self) -> None:
        self.pid: int | None = None
        self.link: socket.socket | None = None
        self.sender: threading.Thread | None = None

    def stop(self) -> None:
        """Kill and reap the process and its group (if not reaped yet), close the link, join the sender."""
        pid, link, sender = self.pid, self.link, self.sender
        self.pid = self.link = self.sender = None
        _stop(pid, link, sender)


def _stand_by(link: socket.socket, parents: socket.socket, build: Build, warm: Callable[[], object] | None,
              workers: int) -> None:
    """A :class:`Standby` helper's life: warm up, wait for the payload (none: leave), run the jobs, reply."""
    _group(0)
    parents.close()  # the parent's end: end of file here once the parent has gone
    if warm is not None:
        warm()
    data = _receive(link, None)
    if not data:
        return  # end of file without work: the parent is gone or needs nothing
    jobs, costs, reply = build(pickle.loads(data))
    run_jobs(jobs, costs, workers)
    link.sendall(pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL))
    link.close()


def _group(pid: int) -> None:
    """Make `pid` (0: this process) the leader of a new process group (called on both sides of the fork)."""
    try:
        os.setpgid(pid, pid)
    except OSError:  # the helper has already done it, or exited
        pass


def _send(link: socket.socket, data: bytes) -> None:
    try:
        link.sendall(data)
        link.shutdown(socket.SHUT_WR)
    except OSError:  # the helper is gone: the jobs are redone by the parent
        pass


def _receive(link: socket.socket, deadline: float | None) -> bytes:
    """Everything until end of file (b"" past `deadline`, or on an error)."""
    chunks = []
    try:
        while True:
            if deadline is not None:
                link.settimeout(max(deadline - time.monotonic(), 0.001))
            chunk = link.recv(1 << 20)
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)
    except OSError:
        return b""


def _stop(pid: int | None, link: socket.socket | None, sender: threading.Thread | None) -> None:
    """Kill and reap helper `pid` and its group, close its link and join the thread sending to it."""
    if pid is not None:
        _kill(pid, group=True)
    if link is not None:
        link.close()
    if sender is not None:
        sender.join()
