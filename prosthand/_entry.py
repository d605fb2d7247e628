"""The console script's entry point: nothing imported before the Ctrl-C handling is in place.

``prosthand`` (and ``python -m prosthand``) call :func:`main` here, which imports the command
line inside a ``try``, so that a Ctrl-C during the first fraction of a second (while numpy and
Pinocchio load) prints one line, like one later, instead of a traceback.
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
