"""Robots shipped with prosthand's dependencies, found by name.

``example-robot-data`` (a dependency of prosthand) installs 69 URDF files, among them the
Allegro hand and a double pendulum, but its 6.x release ships no Python loader; this module
finds them from the installed distribution's file list (:mod:`importlib.metadata`), without
network access. A model's name is its URDF file's stem (``allegro_right_hand`` for
``allegro_hand_description/urdf/allegro_right_hand.urdf``); a stem that two packages share is
named ``package/stem`` (``anymal_b_simple_description/anymal``), and ``package/stem`` is accepted
for every model. ``prosthand`` is the embedded hand (:func:`prosthand.default_urdf_path`).

``load_hand("erd:NAME")`` and ``--urdf erd:NAME`` on the command line load a model by name;
``prosthand models`` lists them.
"""

from __future__ import annotations

import difflib
import functools
import importlib.metadata
from collections import Counter
from pathlib import Path
from typing import NamedTuple

from .errors import InputError

__all__ = ["ERD_PREFIX", "EMBEDDED", "find", "available", "robots_folder"]

ERD_PREFIX = "erd:"  # the prefix that makes a --urdf value a model name
EMBEDDED = "prosthand"  # the name of the embedded hand
_DISTRIBUTION = "example-robot-data"
_CLOSE_MATCHES = 5  # close matches listed in an unknown name's error


def robots_folder() -> Path:
    """example-robot-data's ``robots`` folder (one subfolder per package).

    Raises:
        InputError: example-robot-data is not installed, or ships no URDF under ``robots/``.
    """
    return _catalogue().root


def available() -> list[tuple[str, Path]]:
    """Every model :func:`find` knows: the embedded hand first, then example-robot-data's by name.

    Returns:
        ``(name, path)`` pairs: ``("prosthand", default_urdf_path())``, then one per URDF file of
        example-robot-data (absolute paths), sorted by name (ignoring case). Ambiguous stems are ``package/stem``.

    Raises:
        InputError: example-robot-data is not installed (see :func:`robots_folder`).
    """
    from .model.hand import default_urdf_path  # Pinocchio only when needed

    return [(EMBEDDED, default_urdf_path())] + sorted(_catalogue().by_name.items(), key=lambda item: item[0].lower())


def find(name: str) -> Path:
    """The URDF file of the model called `name` (see the module docstring for the names).

    Args:
        name: A name as :func:`available` lists it, or ``package/stem``; a leading ``erd:`` is ignored.

    Returns:
        The absolute path of the URDF file.

    Raises:
        InputError: `name` is not a str, or no model has that name (the message lists the
            close matches), or it is a stem that several packages share (the message lists their
            ``package/stem`` names), or example-robot-data is not installed.
    """
    if not isinstance(name, str):
        raise InputError("model", f"expected a model name (a str such as 'allegro_right_hand'), "
                         f"got {type(name).__name__} {name!r}", name)
    key = name.removeprefix(ERD_PREFIX)
    if key == EMBEDDED:
        from .model.hand import default_urdf_path

        return default_urdf_path()
    catalogue = _catalogue()
    for names in (catalogue.by_name, catalogue.qualified):
        if key in names:
            return names[key]
    shared = [q for q in catalogue.qualified if q.split("/", 1)[1] == key]
    if shared:  # a stem of several packages
        raise InputError("model", f"'{key}' names {len(shared)} robots of {_DISTRIBUTION}; give one of "
                         + ", ".join(f"'{q}'" for q in shared), name)
    names = [EMBEDDED, *catalogue.by_name]
    close = difflib.get_close_matches(key, names, n=_CLOSE_MATCHES, cutoff=0.6)
    hint = ("close matches: " + ", ".join(f"'{c}'" for c in close)) if close else "no close match"
    raise InputError("model", f"'{key}' is neither the embedded hand '{EMBEDDED}' nor a robot of "
                     f"{_DISTRIBUTION} {catalogue.version}; {hint}; `prosthand models` lists all {len(names)}", name)


class _Catalogue(NamedTuple):
    root: Path  # the robots/ folder
    version: str  # example-robot-data's
    by_name: dict[str, Path]  # the names available() lists
    qualified: dict[str, Path]  # package/stem of every file


@functools.lru_cache(maxsize=1)  # the installed files do not change while prosthand runs
def _catalogue() -> _Catalogue:
    """The URDF files of the installed example-robot-data."""
    try:
        dist = importlib.metadata.distribution(_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        raise InputError("model", f"{_DISTRIBUTION} is not installed (pip install {_DISTRIBUTION}); "
                         f"only the embedded hand '{EMBEDDED}' is available") from None
    root, qualified = None, {}
    for record in dist.files or ():
        parts = Path(str(record)).parts
        if record.suffix != ".urdf" or "robots" not in parts:
            continue
        # .../robots/<package>/<any folders>/<stem>.urdf; the first "robots" is the collection's
        top = parts.index("robots")
        if len(parts) < top + 3:
            continue
        path = Path(str(dist.locate_file(record))).resolve()
        root = path.parents[len(parts) - top - 2]
        qualified[f"{parts[top + 1]}/{Path(parts[-1]).stem}"] = path
    if root is None:
        raise InputError("model", f"{_DISTRIBUTION} {dist.version} ships no URDF under robots/; "
                         f"only the embedded hand '{EMBEDDED}' is available")
    stems = Counter(key.split("/", 1)[1] for key in qualified)
    by_name = {(key.split("/", 1)[1] if stems[key.split("/", 1)[1]] == 1 else key): path
               for key, path in qualified.items()}
    return _Catalogue(root, dist.version, by_name, qualified)
