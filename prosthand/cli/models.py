"""``prosthand models``: the robots ``--urdf erd:NAME`` can name (example-robot-data's and the embedded hand).

With ``--check``, each is loaded as prosthand loads a URDF (a fixed base, revolute and prismatic
joints, consistent inertias, readable meshes) and the answer is ``ok``, ``lenient`` (loads with
``--lenient-inertia`` only) or ``refused``, with the one-line reason. Loading all of them takes
about 20 s: name the ones to check.
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

from ..errors import ProsthandError, URDFError
from ..models import available, find, robots_folder

_STATUS_WIDTH = 9  # "refused" and a blank


def add_parser(sub) -> None:
    p = sub.add_parser("models", help="list the robots --urdf erd:NAME can load", description=__doc__)
    p.add_argument("names", nargs="*", metavar="NAME", help="only these models (default: all)")
    p.add_argument("--check", action="store_true", help="load each and say whether prosthand can (slow: ~0.3 s each)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def check(path: Path) -> dict:
    """Whether :func:`~prosthand.model.load_hand` loads the URDF at `path`.

    Returns:
        ``{"status", "reason", "warnings"}``: status ``"ok"``, ``"lenient"`` (loads with
        ``lenient_inertia=True`` only; the reason is the strict refusal) or ``"refused"`` (the
        reason is the refusal, lenient); a reason is the error's message without the file's path,
        ``None`` for ``"ok"``. ``warnings`` holds the messages of the warnings a successful load gave
        (without the path, too).
    """
    try:
        return {"status": "ok", "reason": None, "warnings": _load(path, lenient_inertia=False)}
    except URDFError as exc:  # perhaps an inertia that --lenient-inertia accepts
        strict = _reason(exc)
    except ProsthandError as exc:
        return {"status": "refused", "reason": _reason(exc), "warnings": []}
    try:
        return {"status": "lenient", "reason": strict, "warnings": _load(path, lenient_inertia=True)}
    except ProsthandError as exc:
        return {"status": "refused", "reason": _reason(exc), "warnings": []}


def _load(path: Path, *, lenient_inertia: bool) -> list[str]:
    """Load the URDF at `path`; the messages of the warnings the load gave."""
    from ..model import load_hand

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_hand(path, lenient_inertia=lenient_inertia)
    return [str(w.message).removeprefix(f"{path}: ") for w in caught]  # the row names the file


def _reason(exc: ProsthandError) -> str:
    """The error's message without the file's path it starts with (the row names the file)."""
    text = str(exc)
    return text.removeprefix(f"{exc.path}: ") if isinstance(exc, URDFError) else text


def run(args: argparse.Namespace) -> int:
    """List the models (all, or those named), checked with ``--check``; JSON with ``--json``."""
    models = [(name, find(name)) for name in args.names] if args.names else available()
    rows = [{"name": name, "path": str(path), **(check(path) if args.check else {})} for name, path in models]
    if args.json:
        print(json.dumps({"robots": str(robots_folder()), "models": rows}, indent=2))
        return 0
    root = robots_folder()
    width = max(len(row["name"]) for row in rows) + 2
    print(f"{len(rows)} model{'s' * (len(rows) != 1)}; load one with --urdf erd:NAME. Paths relative to {root}")
    for row in rows:
        path = Path(row["path"])
        shown = path.relative_to(root) if path.is_relative_to(root) else path
        status = f"{row['status']:<{_STATUS_WIDTH}}" if args.check else ""
        print(f"{row['name']:<{width}}{status}{shown}")
        for note in _notes(row) if args.check else ():
            print(f"{'':<{width + _STATUS_WIDTH}}{note}")
    return 0


def _notes(row: dict) -> list[str]:
    """The lines under a checked model: why it is refused or lenient, or the warnings of an ok load."""
    if row["status"] == "ok":
        return [f"warning: {w}" for w in row["warnings"]]
    return [row["reason"]]  # a lenient load's warnings repeat the strict reason's inertias
