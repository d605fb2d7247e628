"""Several runs of one hand overlaid: the error norm, each joint's error and each joint's torque."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FormatStrFormatter

from ..errors import InputError
from ..simulation import ERROR_BOUND_DEG, SimulationResult
from ._figure import (CALLER, COLUMN_WIDTH_IN, DPI_RANGE, PAGE_WIDTH_IN, PRINT, SMALL_PT, TIME_SCALES, Margins, Panels,
                      Style, apply_time_axis, check_choice, check_figsize, check_number, envelope, figure_format, finish,
                      grid_params, key, root_figure, time_axis)
from ._limits import JointLimits, resolve_limits

RunArg = SimulationResult | str | os.PathLike[str]
_MARGINS = Margins(left=0.58, top=0.3, bottom=0.45, hgap=0.2, wgap=0.5)  # joint names above panels, symlog ticks


def load_runs(runs: Sequence[RunArg], labels: Sequence[str] | None = None) -> tuple[list[SimulationResult], list[str]]:
    """Runs to compare, read where given as paths, with their labels; checked to share their joints.

    Args:
        runs: Each a :class:`SimulationResult`, an output folder of ``prosthand simulate`` (holding
            ``results.npz``) or a ``.npz`` written by :meth:`SimulationResult.save`.
        labels: One per run. Default: a folder's name (for ``DIR/results.npz`` too), a file's stem,
            or a result's controller; repeated labels get " (2)", " (3)", ...

    Returns:
        (results, labels).

    Raises:
        InputError: No runs, a path that is not a run, labels of the wrong number, or runs whose
            joints differ (the message names the joints only one of them has).
    """
    if isinstance(runs, (str, os.PathLike, SimulationResult)) or not isinstance(runs, Sequence) or not runs:
        raise InputError("runs", "expected a non-empty list of SimulationResults or run folders", runs)
    results = [run if isinstance(run, SimulationResult) else SimulationResult.load_run(run) for run in runs]
    if labels is None:
        labels = _unique([_default_label(run, result) for run, result in zip(runs, results)])
    elif isinstance(labels, str) or len(labels) != len(results) or not all(isinstance(x, str) for x in labels):
        raise InputError("labels", f"expected {len(results)} labels (one per run), got {labels!r}", labels)
    first = set(results[0].joint_names)
    for label, result in zip(labels[1:], results[1:]):
        if set(result.joint_names) != first:
            only_here = sorted(set(result.joint_names) - first)
            only_first = sorted(first - set(result.joint_names))
            raise InputError("runs", f"'{label}' and '{labels[0]}' are runs of different joints (only in '{label}': "
                             f"{', '.join(only_here) or '-'}; only in '{labels[0]}': {', '.join(only_first) or '-'}); "
                             f"compare runs of the same hand", label)
    return results, list(labels)


def _default_label(run: RunArg, result: SimulationResult) -> str:
    if isinstance(run, SimulationResult):
        return str(result.metadata.get("controller") or "run")
    path = Path(os.path.abspath(os.fspath(run)))
    return path.parent.name if path.name == "results.npz" else path.name if path.is_dir() else path.stem


def _unique(labels: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label} ({seen[label]})")
    return out


def compare(runs: Sequence[RunArg], labels: Sequence[str] | None = None, path: str | os.PathLike[str] | None = None,
            *, digit: str | None = None, hand: Any = None, limits: JointLimits | None = None,
            ax: Sequence[Axes] | None = None, figsize: tuple[float, float] | None = None, column: bool | None = None,
            time_scale: str = "log", decimate: bool = True, title: str | None = None,
            dpi: float | None = None) -> Figure:
    """Runs of one hand overlaid, one colour each: the error norm, every joint's error and torque.

    Panels: on top the error norm ||qd - q|| over the shown joints (deg, log scale); below it one
    column per digit, a row per joint of the tracking error (deg; symmetric log scale, linear
    within +-0.1 deg, so the transient and the settled error both show, with the +-1 deg bound
    dashed), then a row per joint of the torque (N m, with the effort limits dotted and each run's
    excess written out when `hand` or `limits` is given).

    Args:
        runs, labels: See :func:`load_runs` (runs may be results or paths).
        path: Also save the figure there (.png, .pdf or .svg, from the suffix).
        digit: Only this digit's joints (one column; default every digit).
        hand, limits: For the effort limits (see :func:`plot_angles`); each run's own joints are matched by name.
        ax: Your Axes instead of a new figure: 1 + 2 n of them for n shown joints (the norm, then
            each joint's error, then each joint's torque, joints in digit order).
        figsize: (width, height), inches. column: 3.5 in wide (default when one digit is shown) or 7 in.
        time_scale: "log" (default: time since each run's start, the first second spread out), or "linear".
        decimate, title, dpi: As for :func:`plot_errors`.

    Returns:
        The Figure.

    Raises:
        InputError: See :func:`load_runs`; an unknown digit, time_scale, a bad path suffix or the
            wrong number of Axes. OutputError: The file cannot be written.
    """
    results, labels = load_runs(runs, labels)
    scale = check_choice("time_scale", time_scale, tuple(s for s in TIME_SCALES if s != "split"))
    first = results[0]
    if digit is not None and digit not in first.digits:
        raise InputError("digit", f"expected None (every digit) or one of {', '.join(first.digits)}, got {digit!r}",
                         digit)
    columns = {d: [first.joint_names[i] for i in idx] for d, idx in first.digits.items() if digit in (None, d)}
    resolved = [resolve_limits(r, hand, limits) for r in results] if (hand is not None or limits is not None) else None
    if path is not None:
        figure_format(path)
    if dpi is not None:
        check_number("dpi", dpi, DPI_RANGE)
    p, norm_ax, error_axes, torque_axes = _layout(ax, columns, figsize, column)
    joints = [name for names in columns.values() for name in names]
    for k, (result, label) in enumerate(zip(results, labels)):
        index = [result.joint_names.index(name) for name in joints]
        axis = time_axis(result.t, scale)
        err = np.degrees(result.error[:, index])
        colour = f"C{k % 10}"
        _draw(norm_ax, axis, np.linalg.norm(err, axis=1), decimate, color=colour, label=label)
        for j, name in enumerate(joints):
            _draw(error_axes[name], axis, err[:, j], decimate, color=colour)
            _draw(torque_axes[name], axis, result.tau[:, index[j]], decimate, color=colour)
    norm_ax.set_yscale("log")
    norm_ax.set_ylabel("||error|| (deg)", **p.style.fonts())
    longest = max(results, key=lambda r: float(r.t[-1] - r.t[0]) if r.t.size else 0.0)
    axis = time_axis(longest.t, scale)  # the x range of the longest run
    for a in [norm_ax, *error_axes.values(), *torque_axes.values()]:
        apply_time_axis(a, axis, p.style, label=not p.created)
        a.grid(alpha=0.3, lw=0.5)
    key(norm_ax, p.style, ncol=min(len(labels), 4))
    _decorate(p, columns, error_axes, torque_axes, results, labels, resolved)
    if p.created:
        height = p.figure.get_size_inches()[1]
        p.figure.supxlabel(axis.label, y=0.04 / height, va="bottom", **p.style.fonts())
        if title != "":
            names = ", ".join(labels) if len(labels) <= 3 else f"{len(labels)} runs"
            p.figure.suptitle(title or f"{names}: {digit or 'every joint'}", y=1 - 0.05 / height, va="top",
                              **p.style.fonts())
    return finish(p, path, dpi)


def _draw(ax: Axes, axis, values: np.ndarray, decimate: bool, **style: Any) -> None:
    x, y = envelope(axis.x, values[axis.index], log=axis.log, decimate=decimate)
    ax.plot(x, y, lw=0.9, **style)


def _layout(ax, columns: dict[str, list[str]], figsize, column: bool | None
            ) -> tuple[Panels, Axes, dict[str, Axes], dict[str, Axes]]:
    """The norm's Axes and each joint's error and torque Axes: a new grid, or the caller's sequence."""
    joints = [name for names in columns.values() for name in names]
    if ax is not None:
        given = [ax] if isinstance(ax, Axes) else list(np.ravel(np.asarray(ax, dtype=object)))
        if len(given) != 1 + 2 * len(joints) or not all(isinstance(a, Axes) for a in given):
            raise InputError("ax", f"compare draws {1 + 2 * len(joints)} panels (the norm, then the error and then the "
                             f"torque of each of {len(joints)} joints); got {len(given)} item(s)", ax)
        p = Panels(root_figure(given[0]), np.array(given, dtype=object), CALLER, False)
        n = len(joints)
        return p, given[0], dict(zip(joints, given[1:1 + n])), dict(zip(joints, given[1 + n:]))
    rows = max(len(names) for names in columns.values())
    wide = len(columns) > 1 if column is None else not column
    size = check_figsize(figsize) or ((PAGE_WIDTH_IN if wide else COLUMN_WIDTH_IN), 1.1 + 2 * rows * 0.95 + _MARGINS.top
                       + _MARGINS.bottom + 2 * rows * _MARGINS.hgap)
    figure = Figure(figsize=size)
    grid = figure.add_gridspec(1 + 2 * rows, len(columns), height_ratios=[1.15] + [1.0] * (2 * rows),
                               **grid_params(size, 1 + 2 * rows, len(columns), _MARGINS))
    norm_ax = figure.add_subplot(grid[0, :])
    error_axes, torque_axes = {}, {}
    for c, names in enumerate(columns.values()):
        for r, name in enumerate(names):
            error_axes[name] = figure.add_subplot(grid[1 + r, c], sharex=norm_ax)
            torque_axes[name] = figure.add_subplot(grid[1 + rows + r, c], sharex=norm_ax)
    for a in figure.axes:
        a.tick_params(labelsize=SMALL_PT)
        a.tick_params(labelbottom=a in [torque_axes[names[-1]] for names in columns.values()])
    return Panels(figure, np.array(figure.axes, dtype=object), PRINT, True), norm_ax, error_axes, torque_axes


def _decorate(p: Panels, columns: dict[str, list[str]], error_axes: dict[str, Axes], torque_axes: dict[str, Axes],
              results: list[SimulationResult], labels: list[str], limits: list[JointLimits] | None) -> None:
    """Scales, bounds, limits, titles and labels of the joint panels."""
    first_column = set(next(iter(columns.values())))
    for name, a in error_axes.items():
        a.set_yscale("symlog", linthresh=0.1 * ERROR_BOUND_DEG, linscale=0.6)
        a.yaxis.set_major_formatter(FormatStrFormatter("%g"))  # 10, 1, 0.1: plain text, not mathtext
        for sign in (1, -1):
            a.axhline(sign * ERROR_BOUND_DEG, color="0.45", lw=0.7, ls="--", zorder=1.5)
        a.set_title(name, pad=2, **p.style.fonts(small=True))
        if name in first_column or not p.created:
            a.set_ylabel("error (deg)", **p.style.fonts())
    for name, a in torque_axes.items():
        a.set_title(name, pad=2, **p.style.fonts(small=True))
        if name in first_column or not p.created:
            a.set_ylabel("torque (N m)", **p.style.fonts())
        if limits is not None:
            _effort(a, name, results, labels, limits, p.style)


def _effort(a: Axes, name: str, results: list[SimulationResult], labels: list[str], limits: list[JointLimits],
            style: Style) -> None:
    """+-effort dotted, and per run that passes it: "label: +excess N m" in its colour."""
    from ._limits import torque_excursions

    drawn = set()
    notes: list[tuple[str, str]] = []
    for k, (result, label, lim) in enumerate(zip(results, labels, limits)):
        i = result.joint_names.index(name)
        effort = float(lim.effort[i])
        if math.isfinite(effort) and effort > 0 and effort not in drawn:
            drawn.add(effort)
            for sign in (1, -1):
                a.axhline(sign * effort, color="0.35", lw=0.8, ls=(0, (1, 1.5)), zorder=1.5, gid="limit")
        for excursion in torque_excursions(result, lim, [i]):
            unit = "N m" if excursion.revolute else "N"
            notes.append((f"{label}: +{excursion.excess:.2g} {unit}", f"C{k % 10}"))  # over the dotted limit
    key(a, style, notes=notes)
