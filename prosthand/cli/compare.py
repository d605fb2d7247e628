"""``prosthand compare``: runs of one hand overlaid in one figure (the error norm, each joint's error and torque).

Each RUN is an output folder of ``prosthand simulate`` (holding ``results.npz``) or a
``results.npz`` file. The figure's format follows the suffix of ``--out`` (.png, .pdf, .svg).
The effort limits come from the URDF the runs were made with (recorded in them; ``--urdf``
overrides it). Runs of different joints are refused.

Example::

    prosthand simulate --controller pd --out run_pd
    prosthand simulate --out run_adaptive
    prosthand compare run_pd run_adaptive --digit little --out little.pdf
"""

from __future__ import annotations

import argparse
import warnings

from ..errors import InputError, ProsthandError
from ..model import load_hand


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="overlay runs: error norm, errors and torques per joint",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", metavar="RUN", help="an output folder of prosthand simulate, or a results.npz")
    p.add_argument("--out", required=True, metavar="FIG", help="the figure: .png, .pdf or .svg")
    p.add_argument("--labels", default=None, metavar="A,B,...",
                   help="one label per run, comma-separated (default: the folder names)")
    p.add_argument("--digit", default=None, help="only this digit's joints (default: every joint)")
    p.add_argument("--time", choices=("log", "linear"), default="log",
                   help="time axis: log beyond 10 ms, so the first second is spread out (default), or linear")
    p.add_argument("--urdf", metavar="PATH", default=None,
                   help="the hand whose effort limits to draw (default: the one the runs were made with)")
    p.add_argument("--lenient-inertia", action="store_true",
                   help="accept link inertias of --urdf that break the triangle inequality")
    p.add_argument("--no-limits", action="store_true", help="draw no effort limits")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..plots import compare, load_runs
    from ..plots._figure import figure_format

    out, _ = figure_format(args.out, "--out")  # a bad suffix or folder, before any run is read
    labels = None if args.labels is None else [label.strip() for label in args.labels.split(",")]
    if labels is not None and len(labels) != len(args.runs):
        raise InputError("--labels", f"expected {len(args.runs)} comma-separated labels (one per run), got "
                         f"{len(labels)}: {args.labels!r}", args.labels)
    results, labels = load_runs(args.runs, labels)
    if args.digit is not None and args.digit not in results[0].digits:
        raise InputError("--digit", f"expected one of {', '.join(results[0].digits)} (the runs' digits), got "
                         f"{args.digit!r}", args.digit)
    hand = None if args.no_limits else _hand(args, results[0])
    compare(results, labels, out, digit=args.digit, hand=hand, time_scale=args.time)
    shown = f"digit {args.digit}" if args.digit else "every joint"
    print(f"wrote {out}: {len(results)} runs ({', '.join(labels)}), {shown}")
    return 0


def _hand(args: argparse.Namespace, first):
    """The hand whose limits to draw: --urdf, else the one the first run recorded ("" is the embedded hand)."""
    if args.urdf is not None:
        return load_hand(args.urdf, lenient_inertia=args.lenient_inertia)
    recorded = str(first.metadata.get("urdf", "")) or None
    try:
        return load_hand(recorded, lenient_inertia=args.lenient_inertia)
    except ProsthandError as exc:  # the run's URDF moved or changed: the figure is still worth having
        warnings.warn(f"effort limits not drawn: the runs' URDF cannot be loaded ({str(exc).splitlines()[0]}); "
                      f"give it with --urdf", UserWarning, stacklevel=1)
        return None
