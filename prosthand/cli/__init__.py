"""The ``prosthand`` command line: one module per subcommand.

Each subcommand module defines ``add_parser(subparsers)`` (which registers its
options and sets ``func``) and a ``run(args) -> int``. Errors of the
:class:`~prosthand.errors.ProsthandError` family print one line on stderr and
exit with status 2, without a traceback; Ctrl-C exits with status 130.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence

from ..errors import ProsthandError
from . import info

SUBCOMMANDS = [info]
for _name in ("crosscheck", "simulate", "scene"):  # registered when their module exists
    try:
        SUBCOMMANDS.append(__import__(f"{__name__}.{_name}", fromlist=[_name]))
    except ModuleNotFoundError as _exc:
        if _exc.name != f"{__name__}.{_name}":
            raise


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of every subcommand."""
    from .. import __version__

    parser = argparse.ArgumentParser(prog="prosthand", description=(
        "Dynamics and adaptive control of a five-fingered prosthetic hand (Chen, Naidu, Schoen 2011), "
        "from one URDF, computed by Pinocchio."))
    parser.add_argument("--version", action="version", version=f"prosthand {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def add_urdf_options(parser: argparse.ArgumentParser) -> None:
    """The ``--urdf`` and ``--lenient-inertia`` options shared by the subcommands."""
    parser.add_argument("--urdf", metavar="PATH", default=None,
                        help="a fixed-base URDF of revolute/prismatic joints (default: the embedded hand)")
    parser.add_argument("--lenient-inertia", action="store_true",
                        help="accept link inertias that break the triangle inequality, with a warning")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``prosthand`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("always", UserWarning)  # prosthand's (URDF, sampled control), each shown
        warnings.simplefilter("ignore", DeprecationWarning)  # the dependencies' own, not for our users
        warnings.showwarning = _one_line_warning
        try:
            return int(args.func(args) or 0)
        except ProsthandError as exc:
            print(f"prosthand {args.command}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"prosthand {args.command}: interrupted", file=sys.stderr)
            return 130


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"prosthand: warning: {message}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
