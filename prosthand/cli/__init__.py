"""The ``prosthand`` command line: one module per subcommand.

Each subcommand module defines ``add_parser(subparsers)`` (which registers its
options and sets ``func``) and a ``run(args) -> int``. Whatever goes wrong prints
one line on stderr, never a traceback:

- an error of the :class:`~prosthand.errors.ProsthandError` family: exit status 2;
- the standard output closed early (``prosthand info | head -1``): silence, status 141
  (128 + SIGPIPE, as a shell reports a program killed by its pipe);
- the standard output unwritable (a full disk): one line, status 2;
- Ctrl-C (SIGINT): status 130; SIGTERM: status 143. Both unwind the program, so that no
  temporary file is left and an output folder's record says "interrupted" (a second signal
  while it unwinds is noted, not raised again). SIGINT raises :class:`Interrupted`, a
  ``KeyboardInterrupt`` of its own class, wherever it lands (see there why not the base class);
- anything else (a bug in prosthand, out of memory): one line naming the exception, status 1;
  ``PROSTHAND_DEBUG=1`` shows the traceback.

Importing this module loads nothing heavy: the subcommands (and numpy, Pinocchio) are imported
inside :func:`main`, where an early Ctrl-C is handled like any other.
"""

from __future__ import annotations

import argparse
import errno
import math
import os
import re
import signal
import sys
import warnings
from collections.abc import Sequence

from ..errors import ProsthandError

_SUBCOMMANDS = ("info", "crosscheck", "simulate", "scene", "compare", "config", "models", "identify", "sweep", "grasp")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_INTEGER = re.compile(r"[+-]?\d+")


class Interrupted(KeyboardInterrupt):
    """Raised in the main thread by SIGINT while :func:`main` runs: a ``KeyboardInterrupt`` (whatever handles
    one handles it) of a class of its own.

    Not ``KeyboardInterrupt`` itself: CPython (3.8 on) marks the process as "ended by an unhandled Ctrl-C"
    when an exception of exactly that class leaves code that ``exec`` or ``eval`` runs from a string (the
    methods a dataclass or a namedtuple generates, dozens of them during the imports of a command's
    start-up), even when a caller then handles it. Under ``python -m prosthand`` the interpreter then kills
    itself by SIGINT as it exits (status -2 to its parent, after our one line) instead of exiting with the
    130 that :func:`main` returned, unless a later ``exec`` of a string happened to clear the mark. The mark
    tests the exact class: a subclass never sets it.
    """


class Terminated(BaseException):
    """Raised in the main thread by SIGTERM while :func:`main` runs (unwinds like ``KeyboardInterrupt``)."""


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of every subcommand."""
    from .. import __version__

    parser = argparse.ArgumentParser(prog="prosthand", description=(
        "Dynamics and adaptive control of a five-fingered prosthetic hand (Chen, Naidu, Schoen 2011), "
        "from one URDF, computed by Pinocchio."))
    parser.add_argument("--version", action="version", version=f"prosthand {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _SUBCOMMANDS:
        __import__(f"{__name__}.{name}", fromlist=[name]).add_parser(sub)
    return parser


def add_output_options(parser: argparse.ArgumentParser, folder: str | None = None) -> None:
    """The ``--json`` and ``--quiet`` options shared by the running subcommands, and with a default `folder`
    also ``--out DIR`` and ``--no-files`` (the commands that write a run folder)."""
    if folder is not None:
        parser.add_argument("--out", default=folder, metavar="DIR", help=f"output folder (default ./{folder})")
        parser.add_argument("--no-files", action="store_true", help="write nothing, print only")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_urdf_options(parser: argparse.ArgumentParser) -> None:
    """The ``--urdf`` and ``--lenient-inertia`` options shared by the subcommands."""
    parser.add_argument("--urdf", metavar="PATH", default=None,
                        help="a fixed-base URDF of revolute/prismatic joints, or erd:NAME for one example-robot-data "
                             "ships (`prosthand models` lists them; default: the embedded hand)")
    parser.add_argument("--lenient-inertia", action="store_true",
                        help="accept link inertias that break the triangle inequality, with a warning")


def number(text: str) -> float:
    """An argparse type: a finite decimal number as people write it (``1.5``, ``-2e-3``).

    Python's ``float`` also reads ``1_0`` (as 10), ``inf``, ``nan`` and surrounding blanks:
    refused here, as a value nobody means.
    """
    if not _NUMBER.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected a decimal number such as 1.5 or 2e-3, got '{text}'")
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is too large (expected a finite number)")
    return value


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0 (see :func:`number`)."""
    value = number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def natural_number(text: str) -> int:
    """An argparse type: an integer >= 0 written in decimal digits (no ``1_0``, no ``0x10``)."""
    if not _INTEGER.fullmatch(text) or int(text) < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got '{text}'")
    return int(text)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``prosthand`` console script; returns the exit status."""
    command = "prosthand"
    if sys.stdout is None:  # started with its standard output closed (`>&-`): what it prints goes nowhere
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - for the rest of the process
    restore = _handle_signals()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = f"prosthand {args.command}"
        with warnings.catch_warnings():
            warnings.simplefilter("always", UserWarning)  # prosthand's (URDF, sampled control), each shown
            warnings.simplefilter("ignore", DeprecationWarning)  # the dependencies' own, not for our users
            warnings.showwarning = _one_line_warning
            status = int(args.func(args) or 0)
            check_stop()  # a stop whose exception was lost on the way still ends as a stop
            sys.stdout.flush()  # a full disk or a closed pipe shows here, not at exit
            return status
    except ProsthandError as exc:
        return _fail(command, f"error: {exc}", 2)
    except KeyboardInterrupt:
        return _fail(command, "interrupted", 130)
    except Terminated:
        return _fail(command, "terminated (SIGTERM)", 143)
    except BrokenPipeError:
        _silence_stdout()
        return 141
    except OSError as exc:
        if exc.errno == errno.EPIPE:
            _silence_stdout()
            return 141
        if exc.filename is not None:  # a file the command touched (prosthand's checks should have named it)
            return _fail(command, f"error: {exc.filename}: {exc.strerror or exc}", 2)
        _silence_stdout()  # no file: the standard output (a full disk)
        return _fail(command, f"error: cannot write the output ({exc.strerror or exc})", 2)
    except MemoryError:
        return _fail(command, "error: out of memory", 1)
    except Exception as exc:  # a bug: one line, the traceback on request
        if os.environ.get("PROSTHAND_DEBUG"):
            raise
        text = str(exc).splitlines()[0] if str(exc) else ""
        return _fail(command, f"internal error: {type(exc).__name__}: {text} (please report it; "
                     "PROSTHAND_DEBUG=1 shows the traceback)", 1)
    finally:
        restore()


def _fail(command: str, message: str, status: int) -> int:
    try:
        print(f"{command}: {message}", file=sys.stderr)
    except (OSError, ValueError):
        pass  # stderr closed too: the status says it
    return status


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


_stop: dict[str, int | None] = {"signal": None}  # the first SIGINT or SIGTERM while main runs


def _handle_signals():
    """While :func:`main` runs: SIGINT raises :class:`Interrupted` (a ``KeyboardInterrupt``) and SIGTERM
    :class:`Terminated`, once.

    A second signal while the program unwinds only notes itself (it must not cut the clean-up of
    the first short). The signal is also remembered, so that :func:`check_stop` at the command's
    safe points stops the program even if the first exception was lost (raised inside third-party
    code that swallowed it). Returns the undo.
    """
    _stop["signal"] = None
    try:
        previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})  # an inherited block
    except (ValueError, OSError, AttributeError):  # not the main thread (e.g. main called from a worker thread)
        return lambda: None

    unraisable = sys.unraisablehook

    def quiet_stop(report) -> None:  # the stop raised inside a callback (e.g. importlib's module-lock weakref
        if isinstance(report.exc_value, (KeyboardInterrupt, Terminated)):  # callback) is lost there, not
            return  # printed: it is remembered and raised again at the command's next check_stop()
        unraisable(report)

    sys.unraisablehook = quiet_stop

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sys.unraisablehook = unraisable

    return restore


def _on_signal(signum, frame) -> None:
    first = _stop["signal"] is None
    _stop["signal"] = signum
    if first:
        _raise_stop(signum)


def _raise_stop(signum: int) -> None:
    raise Interrupted() if signum == signal.SIGINT else Terminated()


def check_stop() -> None:
    """Raise the stop a SIGINT or SIGTERM asked for (a command's safe point: progress, between phases)."""
    if _stop["signal"] is not None:
        _raise_stop(_stop["signal"])


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"prosthand: warning: {message}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
