"""``python -m prosthand`` runs the command line."""

import sys

from ._entry import main, script


def _own_program() -> bool:
    """Whether this process was started as ``python ... -m prosthand`` (not run by runpy from another program)."""
    argv = getattr(sys, "orig_argv", [])
    return "-m" in argv and argv[argv.index("-m") + 1:][:1] == ["prosthand"]


sys.exit(script() if _own_program() else main())
