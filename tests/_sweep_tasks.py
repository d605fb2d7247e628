"""Tasks for the sweep engines' tests, in a module that imports nothing heavy (a pool worker imports it)."""

from __future__ import annotations

import os
from pathlib import Path


def die_once(marker_dir: str, trial_ids: list[int]) -> list[dict]:
    """A task whose worker dies the first time it meets trial 5, and every time it meets trial 6."""
    marker = Path(marker_dir) / "died"
    if 6 in trial_ids or (5 in trial_ids and not marker.exists()):
        marker.touch()
        os._exit(1)
    return [{"trial": i} for i in trial_ids]
