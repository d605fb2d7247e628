"""The console script's entry point: nothing imported before the Ctrl-C handling is in place.

``prosthand`` (and ``python -m prosthand``) call :func:`script` here, whose :func:`main` imports the command
line inside a ``try``, so that a Ctrl-C during the first fraction of a second (while numpy and
Pinocchio load) prints one line, like one later, instead of a traceback.

A finished command then ends the process at once (:func:`_end`): the standard streams flushed and
the exit handlers run, as at any exit, but without the interpreter's teardown of every module,
which takes ~0.2 s after a run (numpy's, SciPy's, meshcat's and Pinocchio's modules unloaded one
by one) and changes nothing: every output file is complete and closed, every helper process reaped,
before the command returns.
"""

import sys


def main() -> int:
    """Run ``prosthand`` with ``sys.argv``; returns the exit status (130 after Ctrl-C)."""
    try:
        from .cli import main as run

        return run()
    except KeyboardInterrupt:  # during the imports, or one that escaped main's own handling
        print("prosthand: interrupted", file=sys.stderr)
        return 130


def script() -> int:
    """The ``prosthand`` console script (and ``python -m prosthand``): :func:`main`, then the process ends with its
    status (:func:`_end`), as the program it is. Returns the status only where :func:`_end` does."""
    return _end(main())


def _end(status: int) -> int:
    """End the process with `status` now, as the interpreter would at exit minus its teardown; or return
    `status` (the interpreter's own exit then) when that is not safe: a profiler or tracer running (it
    writes its results after the program returns), another thread still running (the interpreter joins
    it first) or a standard stream that cannot be flushed (its own exit reports that)."""
    import atexit
    import os
    import signal
    import threading

    if sys.getprofile() is not None or sys.gettrace() is not None or threading.active_count() > 1:
        return status
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)
    if run_exit_handlers is None:  # not CPython: its own exit
        return status
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the command is over: a Ctrl-C now cannot cut the exit short
    if not _flushed():
        return status
    run_exit_handlers()
    if not _flushed():  # what the exit handlers printed
        return status
    os._exit(status)


def _flushed() -> bool:
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):
        return False
    return True
