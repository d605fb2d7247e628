"""What a sweep's table says: ``summary.json``, and the factor range over which every trial kept its bound.

Both read only the few columns they need (a number or two per trial), batch by batch.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..simulation import ERROR_BOUND_DEG
from .table import read_columns, read_metadata

__all__ = ["summarize", "robust_range", "scale_columns", "SCALE_PREFIXES"]

SCALE_PREFIXES = ("mass_scale.", "inertia_scale.")


def scale_columns(names: list[str]) -> list[str]:
    """The factor columns that scale a body's mass or inertia."""
    return [n for n in names if n.startswith(SCALE_PREFIXES)]


def robust_range(folder: Path, columns: list[str] | None = None, *, bound_deg: float = ERROR_BOUND_DEG) -> dict | None:
    """The factor range over which every trial kept every joint below `bound_deg` (after 1 s).

    A trial's spread is ``s = max over its scale factors f of max(f, 1/f)`` (1: the URDF's hand;
    2: some body is twice or half as heavy). The answer is the smallest spread of a trial that
    failed or went above the bound: every trial whose factors all lie within ``(1/s, s)`` kept the
    bound. When every trial kept it, the answer is the largest spread sampled (``all_below``). One-sided:
    ``below_largest_factor`` is the smallest "largest factor" of a trial that did not keep the bound
    (every trial whose factors were all below it kept the bound, however light its lightest body).

    Args:
        folder: The sweep folder. columns: The factor columns (default: every mass and inertia scale).

    Returns:
        ``{"columns", "factor", "all_below", "trials_inside", "trials", "first_above_trial",
        "below_largest_factor", "trials_below_largest_factor", "sampled"}`` (sampled: the smallest and
        largest factor drawn), or ``None``
        when the sweep has no scale factor or no row.
    """
    meta = read_metadata(_table_path(folder))
    names = scale_columns(meta.get("factor_columns", [])) if columns is None else columns
    if not names:
        return None
    data = read_columns(folder, ["trial", "status", "all_below_1deg", "worst_deg", *names])
    if not data["trial"].size:
        return None
    factors = np.stack([data[n].astype(float) for n in names], axis=1)
    spread = np.exp(np.abs(np.log(factors)).max(axis=1))
    worst = data["worst_deg"].astype(float)
    good = (data["status"] == "ok") & (np.nan_to_num(worst, nan=math.inf) < bound_deg)
    bad = ~good
    largest, smallest = factors.max(axis=1), factors.min(axis=1)
    if bad.any():
        k = int(np.argmin(np.where(bad, spread, np.inf)))
        factor, worst_trial = float(spread[k]), int(data["trial"][k])
        inside = int(np.count_nonzero(spread < factor))
        heavy = float(largest[bad].min())
    else:
        factor, worst_trial, inside, heavy = float(spread.max()), None, int(spread.size), float(largest.max())
    return {"columns": names, "factor": factor, "all_below": not bool(bad.any()), "trials_inside": inside,
            "trials": int(spread.size), "first_above_trial": worst_trial,
            "below_largest_factor": heavy, "trials_below_largest_factor": int(np.count_nonzero(largest < heavy)),
            "sampled": [float(smallest.min()), float(largest.max())]}


def _table_path(folder: Path) -> Path:
    from .table import TABLE, part_files

    table = folder / TABLE
    return table if table.is_file() else part_files(folder)[0]


def summarize(folder: Path, *, trials: int, wall_time_s: float, trials_run: int, engine: str, workers: int,
              extra: dict[str, Any] | None = None, bound_deg: float = ERROR_BOUND_DEG) -> dict[str, Any]:
    """``summary.json``: ``trials, completed, failed, fraction_all_below_1deg, worst_deg, p95_worst_deg,
    wall_time_s, trials_per_s, engine, workers``, then more.

    ``completed`` counts the trials that ran to the end (status ok), ``failed`` the failed rows;
    ``fraction_all_below_1deg`` is over every trial of the sweep (a failed or missing trial is not
    below); ``worst_deg`` and ``p95_worst_deg`` are over the completed trials (``None`` without any);
    ``wall_time_s`` adds up every session's, and ``trials_per_s`` is the trials run over it.
    """
    data = read_columns(folder, ["trial", "status", "worst_deg", "all_below_1deg"])
    ok = data["status"] == "ok"
    worst = data["worst_deg"][ok].astype(float) if data["trial"].size else np.zeros(0)
    worst = worst[np.isfinite(worst)]
    below = int(np.count_nonzero(ok & (data["all_below_1deg"] == True)))  # noqa: E712 (None when run < 1 s)
    out: dict[str, Any] = {
        "trials": trials, "completed": int(np.count_nonzero(ok)), "failed": int(np.count_nonzero(~ok)),
        "fraction_all_below_1deg": below / trials,
        "worst_deg": float(worst.max()) if worst.size else None,
        "p95_worst_deg": float(np.percentile(worst, 95)) if worst.size else None,
        "wall_time_s": wall_time_s, "trials_per_s": trials_run / wall_time_s if wall_time_s > 0 else None,
        "engine": engine, "workers": workers, "bound_deg": bound_deg, "all_below_1deg": below,
        "missing": trials - int(data["trial"].size),
        "median_worst_deg": float(np.median(worst)) if worst.size else None,
    }
    out["robust_range"] = robust_range(folder, bound_deg=bound_deg)
    out.update(extra or {})
    return out
