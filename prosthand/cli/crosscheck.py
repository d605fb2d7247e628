"""``prosthand crosscheck``: the closed-form model against Pinocchio, and the printed paper's errata.

Prints a table (or ``--json``: ``{"samples", "checks": [...], "errata": [...]}``) and exits
0 when every corrected quantity agrees with its reference within 1e-10 relative, 1
otherwise, 2 on a refused input (e.g. a digit that is not a planar chain). The error
definitions are in :mod:`prosthand.crosscheck`.
"""

from __future__ import annotations

import argparse
import sys

from ..crosscheck import DEFAULT_SEED, TOLERANCE, run_crosscheck
from ..model import load_hand


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def add_parser(sub) -> None:
    from . import add_urdf_options

    p = sub.add_parser("crosscheck", help="check the closed-form model against Pinocchio; measure the errata",
                       description=__doc__.splitlines()[0].strip("`"), epilog=(
                           f"exit status: 0 all checks within {TOLERANCE:.0e} relative, 1 a check failed, "
                           "2 refused input"))
    add_urdf_options(p)
    p.add_argument("--samples", type=_positive_int, default=1000, metavar="N",
                   help="seeded random states per digit (default 1000)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, metavar="S", help=f"random seed (default {DEFAULT_SEED})")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    hand = load_hand(args.urdf, lenient_inertia=args.lenient_inertia)
    report = run_crosscheck(hand, samples=args.samples, seed=args.seed)
    print(report.to_json() if args.json else report.table())
    if not report.passed and args.json:
        print(f"prosthand crosscheck: {sum(not c.passed for c in report.checks)} checks beyond "
              f"{TOLERANCE:.0e} relative", file=sys.stderr)
    return 0 if report.passed else 1
