"""Pictures of a sweep: the worst error's histogram, the worst error against each factor, the failure map.

prosthand's plotting conventions (:mod:`prosthand.plots`): bare ``Figure`` objects (no pyplot, no
global state), 8 pt labels and 7 pt ticks, files written atomically in the format their suffix
names. Each function reads the columns it needs from a sweep folder (batch by batch) and returns
the Figure; `path` also saves it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from ..plots._figure import LABEL_PT, PAGE_WIDTH_IN, SMALL_PT, Margins, panels, save_figure
from ..simulation import ERROR_BOUND_DEG
from .report import scale_columns
from .table import read_columns, read_metadata, TABLE

__all__ = ["plot_worst_histogram", "plot_factors", "plot_failure_map", "plot_robustness", "PLOTS"]

PLOTS = ("sweep_worst.png", "sweep_factors.png", "sweep_failures.png")
_OK, _ABOVE, _FAILED = "#1f77b4", "#ff7f0e", "#d62728"


def _load(folder: Path, extra: list[str]) -> dict[str, np.ndarray]:
    return read_columns(folder, ["trial", "status", "worst_deg", *extra])


def _factor_names(folder: Path) -> list[str]:
    path = folder / TABLE
    if not path.is_file():
        from .table import part_files

        path = part_files(folder)[0]
    return [n for n in read_metadata(path).get("factor_columns", []) if n not in ("controller", "params")]


def _classes(data: dict[str, np.ndarray], bound: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks: below the bound, above it (both with a positive worst error: a run of at least 1 s), failed."""
    failed = data["status"] != "ok"
    worst = data["worst_deg"].astype(float)
    shown = ~failed & np.isfinite(worst) & (worst > 0)
    return shown & (worst < bound), shown & ~(worst < bound), failed


def _title(ax, text: str) -> None:
    ax.set_title(text, fontsize=LABEL_PT)


def _log(ax, which: str, size: float = SMALL_PT) -> None:
    """A logarithmic x or y axis, its ticks written as plain numbers (0.1, 1, 10; within a decade, 0.6, 2)."""
    axis = ax.xaxis if which == "x" else ax.yaxis
    (ax.set_xscale if which == "x" else ax.set_yscale)("log")

    def minor(value: float, _position) -> str:  # labelled only on an axis of about a decade or less
        low, high = sorted(axis.get_view_interval())
        decades = math.log10(high / low) if low > 0 else math.inf
        digit = f"{value:.0e}"[0]
        return f"{value:g}" if decades < 0.7 or (decades < 1.7 and digit in "25") else ""

    axis.set_major_formatter(FuncFormatter(lambda value, _position: f"{value:g}"))
    axis.set_minor_formatter(FuncFormatter(minor))
    ax.tick_params(axis=which, which="both", labelsize=size)


def plot_worst_histogram(folder: str | os.PathLike[str], path: str | os.PathLike[str] | None = None, *,
                         bound_deg: float = ERROR_BOUND_DEG) -> Figure:
    """Histogram of each completed trial's worst joint error after 1 s (deg, log bins), the bound marked."""
    folder = Path(folder)
    data = _load(folder, [])
    good, above, failed = _classes(data, bound_deg)
    worst = data["worst_deg"].astype(float)[good | above]
    worst = worst[np.isfinite(worst) & (worst > 0)]
    p = panels(None, 1, 1, figsize=None, column=True, row_height=2.0, what="histogram")
    ax = p.axes[0, 0]
    if worst.size:
        lo, hi = min(worst.min(), bound_deg) / 1.2, max(worst.max(), bound_deg) * 1.2
        ax.hist(worst, bins=np.geomspace(lo, hi, 40), color=_OK)
        _log(ax, "x")
    ax.axvline(bound_deg, color=_FAILED, lw=0.8, ls="--")
    ax.set_xlabel("worst joint |e| after 1 s, deg", fontsize=LABEL_PT)
    ax.set_ylabel("trials", fontsize=LABEL_PT)
    _title(ax, f"{int(good.sum())} below {bound_deg:g} deg, {int(above.sum())} above, {int(failed.sum())} failed")
    if path is not None:
        save_figure(p.figure, path)
    return p.figure


def plot_factors(folder: str | os.PathLike[str], path: str | os.PathLike[str] | None = None, *,
                 bound_deg: float = ERROR_BOUND_DEG, columns: int = 4) -> Figure:
    """The worst error (deg, log) against each sampled factor, one panel per factor; failed trials on top."""
    folder = Path(folder)
    names = _factor_names(folder)
    data = _load(folder, names)
    good, above, failed = _classes(data, bound_deg)
    n = max(1, len(names))
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    p = panels(None, rows, cols, figsize=(PAGE_WIDTH_IN, 1.45 * rows + 0.7), column=False, row_height=1.45,
               what="factors", sharex=False, margins=Margins(hgap=0.5, wgap=0.45, bottom=0.4))
    worst = data["worst_deg"].astype(float)
    finite = worst[np.isfinite(worst) & (worst > 0)]
    top = max(finite.max() if finite.size else bound_deg, bound_deg) * 3
    for k, ax in enumerate(p.axes.flat):
        if k >= len(names):
            ax.set_visible(False)
            continue
        x = data[names[k]].astype(float)
        ax.scatter(x[good | above], worst[good | above], s=2, color=_OK, lw=0)
        ax.scatter(x[failed], np.full(int(failed.sum()), top), s=6, color=_FAILED, marker="x", lw=0.6)
        ax.axhline(bound_deg, color=_FAILED, lw=0.6, ls="--")
        _log(ax, "y", SMALL_PT - 1)  # the bound's line is always there: a positive value to scale
        ax.tick_params(labelsize=SMALL_PT - 1)
        if names[k].startswith(("mass_scale.", "inertia_scale.")) and x.size and np.all(x > 0):
            _log(ax, "x", SMALL_PT - 1)
            ax.set_xlim(x.min() / 1.1, x.max() * 1.1)  # also when no trial has a point to show
        ax.set_xlabel(names[k], fontsize=SMALL_PT)
        if k % cols == 0:
            ax.set_ylabel("worst |e|, deg", fontsize=SMALL_PT)
    if path is not None:
        save_figure(p.figure, path)
    return p.figure


def plot_failure_map(folder: str | os.PathLike[str], path: str | os.PathLike[str] | None = None, *,
                     bound_deg: float = ERROR_BOUND_DEG) -> Figure:
    """Each trial at (smallest, largest) of its mass and inertia factors (or its first two factors),
    coloured: below the bound, above it, failed."""
    folder = Path(folder)
    names = _factor_names(folder)
    scales = scale_columns(names)
    data = _load(folder, scales or names[:2])
    good, above, failed = _classes(data, bound_deg)
    p = panels(None, 1, 1, figsize=(3.5, 3.0), column=True, row_height=2.4, what="failure map",
               margins=Margins(left=0.7, bottom=0.45))
    ax = p.axes[0, 0]
    if scales:
        f = np.stack([data[n].astype(float) for n in scales], axis=1)
        x, y = f.min(axis=1), f.max(axis=1)
        xlabel, ylabel = "smallest factor of the trial", "largest factor of the trial"
        _log(ax, "x")
        _log(ax, "y")
    elif len(names) >= 2:
        x, y = data[names[0]].astype(float), data[names[1]].astype(float)
        xlabel, ylabel = names[0], names[1]
    else:
        x = data[names[0]].astype(float) if names else data["trial"].astype(float)
        y = data["worst_deg"].astype(float)
        xlabel, ylabel = (names[0] if names else "trial"), "worst |e|, deg"
    for mask, colour, label in ((good, _OK, f"below {bound_deg:g} deg"), (above, _ABOVE, "above"),
                                (failed, _FAILED, "failed")):
        ax.scatter(x[mask], y[mask], s=3 if colour == _OK else 6, color=colour, lw=0, label=f"{label} ({int(mask.sum())})")
    ax.set_xlabel(xlabel, fontsize=LABEL_PT)
    ax.set_ylabel(ylabel, fontsize=LABEL_PT)
    ax.legend(fontsize=SMALL_PT, loc="best", markerscale=2)
    if path is not None:
        save_figure(p.figure, path)
    return p.figure


def plot_robustness(folders: dict[str, str | os.PathLike[str]], path: str | os.PathLike[str] | None = None, *,
                    bound_deg: float = ERROR_BOUND_DEG) -> Figure:
    """Worst error against each trial's spread ``max over bodies of max(f, 1/f)`` of its mass and inertia
    factors, one panel per sweep (`folders`: label -> folder); the bound and the robust range marked."""
    from .report import robust_range

    items = list(folders.items())
    p = panels(None, 1, len(items), figsize=(PAGE_WIDTH_IN, 2.9), column=False, row_height=2.2,
               what="one panel per sweep", sharex=False, margins=Margins(left=0.6, bottom=0.45, top=0.45, wgap=0.8))
    for ax, (label, folder) in zip(p.axes.flat, items):
        folder = Path(folder)
        scales = scale_columns(_factor_names(folder))
        data = _load(folder, scales)
        good, above, failed = _classes(data, bound_deg)
        f = np.stack([data[n].astype(float) for n in scales], axis=1)
        spread = np.exp(np.abs(np.log(f)).max(axis=1))
        worst = data["worst_deg"].astype(float)
        finite = worst[np.isfinite(worst) & (worst > 0)]
        top = max(finite.max() if finite.size else bound_deg, bound_deg) * 3
        ax.scatter(spread[good], worst[good], s=3, color=_OK, lw=0, label=f"below ({int(good.sum())})")
        ax.scatter(spread[above], worst[above], s=5, color=_ABOVE, lw=0, label=f"above ({int(above.sum())})")
        ax.scatter(spread[failed], np.full(int(failed.sum()), top), s=8, color=_FAILED, marker="x", lw=0.6,
                   label=f"failed ({int(failed.sum())})")
        ax.axhline(bound_deg, color=_FAILED, lw=0.6, ls="--")
        answer = robust_range(folder, scales, bound_deg=bound_deg)
        if answer and not answer["all_below"]:
            ax.axvline(answer["factor"], color="0.3", lw=0.6, ls=":")
        _log(ax, "x")
        _log(ax, "y")
        ax.set_xlabel("spread: largest max(f, 1/f) of the trial", fontsize=SMALL_PT)
        ax.set_ylabel("worst |e| after 1 s, deg", fontsize=SMALL_PT)
        text = "" if not answer else (f"every trial below, spread up to {answer['factor']:.3g}" if answer["all_below"]
                                      else f"below for spread < {answer['factor']:.3g}")
        ax.set_title(f"{label}\n{text}", fontsize=SMALL_PT)
        ax.legend(fontsize=SMALL_PT - 1, loc="upper left", markerscale=2)
    if path is not None:
        save_figure(p.figure, path)
    return p.figure
