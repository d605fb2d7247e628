"""The plots of one run: tracking errors, angles, torques, parameter estimates, and the output folder's set."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..errors import InputError
from ..simulation import ERROR_BOUND_DEG, SimulationResult
from ._figure import (DPI_RANGE, TIME_SCALES, FigureReuse, Margins, Panels, TimeAxis, apply_time_axis, check_choice,
                      check_number, check_result, envelope, figure_format, finish, key, panels, save_figure, set_symlog,
                      time_axis)
from ._limits import Excursion, JointLimits, angle_excursions, resolve_limits, torque_excursions
from .._workers import Batch, start_jobs

AxesArg = Axes | Sequence[Axes] | None
PathArg = str | os.PathLike[str] | None
KINDS = ("errors", "angles", "torques", "estimates")
_ZERO_TRUE = 1e-12  # |true| at most this times the largest |true|: a parameter whose true value is zero
_FIRST_SECOND = 1.0  # s: the transient panel of the error plot
_KIND_COLUMNS = 6  # entries per row of the estimates' legend
# Build and render to PNG of plot_all's figures, s (benchmarks/bench_plots.py, paper's hand, 2 cores): an errors or
# angles figure (one digit: the mean of a process's first, 0.12 or 0.14, and those drawn again on it, 0.09 or 0.11),
# and per panel of the torques (one per digit) and estimates (per digit, and "true = 0")
RENDER_COST_S = {"errors": 0.10, "angles": 0.12, "torques": 0.085, "estimates": 0.08}


def _digits(result: SimulationResult, digit: str | None) -> list[str]:
    if digit is None:
        return list(result.digits)
    if not isinstance(digit, str) or digit not in result.digits:
        raise InputError("digit", f"expected None (every digit) or one of {', '.join(result.digits)}, got {digit!r}",
                         digit)
    return [digit]


def _check_output(path: PathArg, dpi: float | None) -> None:
    """Refuse a bad suffix, folder or dpi before anything is drawn."""
    if path is not None:
        figure_format(path)
    if dpi is not None:
        check_number("dpi", dpi, DPI_RANGE)


def _title(p: Panels, title: str | None, default: str) -> None:
    if p.created and title != "":
        height = p.figure.get_size_inches()[1]
        p.figure.suptitle(default if title is None else title, y=1 - 0.05 / height, va="top", **p.style.fonts())


def _controller(result: SimulationResult) -> str:
    meta = result.metadata
    name = meta.get("controller") or meta.get("config", {}).get("controller") or ""
    return f"{name}, {meta['params']}" if name == "adaptive" and meta.get("params") else str(name)


def _line(ax: Axes, axis: TimeAxis, values: np.ndarray, decimate: bool, **style: Any):
    x, y = envelope(axis.x, values[axis.index], log=axis.log, decimate=decimate)
    return ax.plot(x, y, **style)[0]


def _short(name: str, digit: str) -> str:
    """A joint's name without its digit's (the panel says it): "little_dip" -> "dip"."""
    return name[len(digit) + 1:] if name.startswith(digit + "_") and len(name) > len(digit) + 1 else name


def _notes(excursions: list[Excursion], colours: dict[str, str], digit: str) -> list[tuple[str, str]]:
    """Each excursion's text (the joint's name without the digit's: it fits a column) in its joint's colour."""
    return [(str(replace(e, joint=_short(e.joint, digit))), colours[e.joint]) for e in excursions]


def _limit_lines(ax: Axes, values: list[tuple[str, float]], colours: dict[str, str]) -> None:
    """Dotted lines at the limits ((joint, value) pairs): in the joint's colour, grey where joints share a value."""
    by_value: dict[float, list[str]] = {}
    for joint, value in values:
        if math.isfinite(value):
            by_value.setdefault(round(value, 9), []).append(joint)
    for value, joints in by_value.items():
        colour = colours[joints[0]] if len(joints) == 1 else "0.35"
        ax.axhline(value, color=colour, lw=0.8, ls=(0, (1, 1.5)), zorder=1.5, gid="limit")


def plot_errors(result: SimulationResult, digit: str | None = None, path: PathArg = None, *, ax: AxesArg = None,
                figsize: tuple[float, float] | None = None, column: bool = True, time_scale: str = "log",
                error_scale: str | None = None, decimate: bool = True, title: str | None = None,
                dpi: float | None = None) -> Figure:
    """Tracking errors e = qd - q (deg) against time, one row of panels per digit, with the +-1 deg bound.

    By default one panel per digit carries both the transient and the tracking: the time is
    logarithmic beyond 10 ms (the first second takes most of the axis) and the error linear within
    +-1 deg (the bound) and logarithmic beyond (the first second's tens of degrees show too).

    Args:
        result: The run. digit: One digit's name, or ``None`` for every digit (one row each).
        path: Also save the figure there; the suffix sets the format (.png, .pdf, .svg).
        ax: Draw into these Axes instead of a new figure: per digit, one Axes for time_scale "log" or
            "linear", two for "split" (first second, whole run), row by row.
        figsize: (width, height), inches. column: Default width 3.5 in (one paper column), else 7 in.
        time_scale: "log" (default): one panel, the time since the start linear up to 10 ms and
            logarithmic beyond (t = 0 is on it); "linear": one panel; "split": two, the first second
            beside the whole run zoomed to +-max(2 deg, 1.1 max|e| after 1 s) (linear).
        error_scale: The error axis: "symlog" (linear within +-1 deg, logarithmic beyond) or "linear";
            default "symlog" for one panel, "linear" for "split" (whose zoom panel is always linear).
        decimate: Draw each line thinned to its min/max envelope over 1000 time bins (looks the same;
            ``False`` draws every sample, e.g. to zoom in interactively).
        title: The figure's title (default: the controller; "" for none; only on a new figure).
        dpi: PNG resolution (default 150).

    Returns:
        The Figure (the one `ax` belongs to, when given).

    Raises:
        InputError: Not a result, an unknown digit or time_scale, the wrong number of Axes, or a path
            whose suffix is not .png, .pdf or .svg. OutputError: The file cannot be written.
    """
    result = check_result(result)
    digits = _digits(result, digit)
    split = check_choice("time_scale", time_scale, TIME_SCALES) == "split"
    symlog = check_choice("error_scale", ("linear" if split else "symlog") if error_scale is None else error_scale,
                          ("symlog", "linear")) == "symlog"
    _check_output(path, dpi)
    p = panels(ax, len(digits), 2 if split else 1, figsize=figsize, column=column, row_height=1.1,
               what="per digit: first second, whole run" if split else "one per digit",
               margins=Margins(top=0.45) if split else Margins())
    err = np.degrees(result.error)
    late = result.t - result.t[0] >= _FIRST_SECOND if result.t.size else np.zeros(0, bool)
    zoom = max(2 * ERROR_BOUND_DEG, 1.1 * float(np.abs(err[late]).max())) if late.any() else 2 * ERROR_BOUND_DEG
    axes_of = ([time_axis(result.t, "linear", until=_FIRST_SECOND), time_axis(result.t, "linear")] if split
               else [time_axis(result.t, time_scale)])
    for row, name in enumerate(digits):
        for col, axis in enumerate(axes_of):
            a = p.axes[row, col]
            for i in result.digits[name]:
                _line(a, axis, err[:, i], decimate, lw=0.9, label=_short(result.joint_names[i], name))
            for sign in (1, -1):
                a.axhline(sign * ERROR_BOUND_DEG, color="0.45", lw=0.7, ls="--", zorder=1.5)
            if split and col == 1:
                a.set_ylim(-zoom, zoom)
            elif symlog:
                set_symlog(a, "y", ERROR_BOUND_DEG, 1.0)
            apply_time_axis(a, axis, p.style, label=row == len(digits) - 1 or not p.created,
                            scale=row == 0 or not p.created)
            a.grid(alpha=0.3, lw=0.5)
        p.axes[row, 0].set_ylabel(f"{name}\nerror (deg)", **p.style.fonts())
        key(p.axes[row, 0], p.style)
    if split:
        p.axes[0, 0].set_title("first second", **p.style.fonts())
        p.axes[0, 1].set_title("whole run, zoom", **p.style.fonts())
    _title(p, title, f"Tracking error ({_controller(result)}); dashed: ±{ERROR_BOUND_DEG:g} deg")
    return finish(p, path, dpi)


def plot_angles(result: SimulationResult, digit: str | None = None, path: PathArg = None, *, hand: Any = None,
                limits: JointLimits | None = None, ax: AxesArg = None, figsize: tuple[float, float] | None = None,
                column: bool = True, time_scale: str = "linear", decimate: bool = True, title: str | None = None,
                dpi: float | None = None) -> Figure:
    """Desired and actual joint angles (deg) against time, one panel per digit, with the joint limits.

    The desired angle is a thick light line under the actual one (thin, same colour), so both show
    where they coincide. With the limits (from `hand` or `limits`), dotted lines mark them (grey where
    joints share a value) and where an angle leaves them the excess is shaded and written out, e.g.
    "dip exceeds its 80 deg limit by 4.1 deg" (the panel names the digit; :func:`limit_excursions`
    gives the same as data).

    Args:
        result, digit, path, figsize, column, decimate, title, dpi: As for :func:`plot_errors`.
        hand: The :class:`~prosthand.model.Hand` of the run (for its URDF's limits), or
        limits: :class:`JointLimits`; neither: no limits drawn.
        ax: One Axes per digit. time_scale: "linear" (default) or "log".

    Returns:
        The Figure.

    Raises:
        InputError: As for :func:`plot_errors`; also a hand without the result's joints.
        OutputError: The file cannot be written.
    """
    result = check_result(result)
    digits = _digits(result, digit)
    scale = check_choice("time_scale", time_scale, ("linear", "log"))
    resolved = resolve_limits(result, hand, limits)
    _check_output(path, dpi)
    p = panels(ax, len(digits), 1, figsize=figsize, column=column, row_height=1.25, what="one per digit")
    axis = time_axis(result.t, scale)
    q, qd = np.degrees(result.q), np.degrees(result.q_desired)
    for row, name in enumerate(digits):
        a, joints = p.axes[row, 0], result.digits[name]
        colours = {}
        for i in joints:
            line = _line(a, axis, q[:, i], decimate, lw=0.9, zorder=3, label=_short(result.joint_names[i], name))
            colours[result.joint_names[i]] = line.get_color()
            _line(a, axis, qd[:, i], decimate, lw=2.8, alpha=0.3, color=line.get_color(), zorder=2,
                  solid_capstyle="butt")
        notes = [] if resolved is None else _draw_angle_limits(a, axis, result, resolved, name, colours, decimate)
        a.plot([], [], color="0.3", lw=2.8, alpha=0.3, label="desired")
        a.set_ylabel(f"{name}\nangle (deg)", **p.style.fonts())
        apply_time_axis(a, axis, p.style, label=row == len(digits) - 1 or not p.created,
                        scale=row == 0 or not p.created)
        a.grid(alpha=0.3, lw=0.5)
        key(a, p.style, notes=notes)
    _title(p, title, "Joint angles; thick, light: desired" + ("; dotted: limits" if resolved is not None else ""))
    return finish(p, path, dpi)


def _draw_angle_limits(a: Axes, axis: TimeAxis, result: SimulationResult, limits: JointLimits, digit: str,
                       colours: dict[str, str], decimate: bool) -> list[tuple[str, str]]:
    """Dotted lines at the position limits, the excursions shaded; returns their notes."""
    joints = result.digits[digit]
    names = [result.joint_names[i] for i in joints]
    _limit_lines(a, [(n, math.degrees(bound[i])) for bound in (limits.lower, limits.upper)
                     for n, i in zip(names, joints)], colours)
    excursions = angle_excursions(result, limits, joints)
    for excursion in excursions:
        i = result.joint_names.index(excursion.joint)
        x, y = envelope(axis.x, np.degrees(result.q[axis.index, i]), log=axis.log, decimate=decimate)
        edge = math.degrees(excursion.limit)
        beyond = y > edge if excursion.bound == "upper" else y < edge
        a.fill_between(x, y, edge, where=beyond, interpolate=True, color=colours[excursion.joint], alpha=0.35,
                       lw=0, zorder=2.5)
    return _notes(excursions, colours, digit)


def plot_torques(result: SimulationResult, digit: str | None = None, path: PathArg = None, *, hand: Any = None,
                 limits: JointLimits | None = None, ax: AxesArg = None, figsize: tuple[float, float] | None = None,
                 column: bool = True, time_scale: str = "log", decimate: bool = True, title: str | None = None,
                 dpi: float | None = None) -> Figure:
    """Commanded joint torques (N m) against time, one panel per digit, with the effort limits.

    With the limits (from `hand` or `limits`), dotted lines mark +-effort and where |tau| passes it
    the excess is shaded and written out, the worst value over every integration step
    (``result.tau_peak``), e.g. "mcp exceeds its 0.5 N m limit by 0.15 N m" (the panel names the digit).

    Args:
        result, digit, path, hand, limits, figsize, column, decimate, title, dpi: As for :func:`plot_angles`.
        ax: One Axes per digit.
        time_scale: "log" (default: the transient of the first milliseconds shows; see
            :func:`~prosthand.plots._figure.time_axis`) or "linear".

    Returns:
        The Figure.

    Raises:
        InputError, OutputError: As for :func:`plot_angles`.
    """
    result = check_result(result)
    digits = _digits(result, digit)
    scale = check_choice("time_scale", time_scale, ("linear", "log"))
    resolved = resolve_limits(result, hand, limits)
    _check_output(path, dpi)
    p = panels(ax, len(digits), 1, figsize=figsize, column=column, row_height=1.0, what="one per digit")
    axis = time_axis(result.t, scale)
    for row, name in enumerate(digits):
        a, joints = p.axes[row, 0], result.digits[name]
        colours = {}
        for i in joints:
            line = _line(a, axis, result.tau[:, i], decimate, lw=0.9, label=_short(result.joint_names[i], name))
            colours[result.joint_names[i]] = line.get_color()
        notes = [] if resolved is None else _draw_effort_limits(a, axis, result, resolved, name, colours, decimate)
        a.set_ylabel(f"{name}\n(N m)", **p.style.fonts())
        apply_time_axis(a, axis, p.style, label=row == len(digits) - 1 or not p.created,
                        scale=row == 0 or not p.created)
        a.grid(alpha=0.3, lw=0.5)
        key(a, p.style, notes=notes)
    _title(p, title, f"Joint torques ({_controller(result)})" + ("; dotted: effort limits" if resolved else ""))
    return finish(p, path, dpi)


def _draw_effort_limits(a: Axes, axis: TimeAxis, result: SimulationResult, limits: JointLimits, digit: str,
                        colours: dict[str, str], decimate: bool) -> list[tuple[str, str]]:
    """Dotted lines at +-effort, the excursions shaded; returns their notes."""
    joints = result.digits[digit]
    names = [result.joint_names[i] for i in joints]
    efforts = {n: float(limits.effort[i]) if limits.effort[i] > 0 else math.nan for n, i in zip(names, joints)}
    _limit_lines(a, [(n, sign * e) for sign in (1, -1) for n, e in efforts.items()], colours)
    excursions = torque_excursions(result, limits, joints)
    for excursion in excursions:
        i = result.joint_names.index(excursion.joint)
        x, y = envelope(axis.x, result.tau[axis.index, i], log=axis.log, decimate=decimate)
        for sign in (1, -1):
            a.fill_between(x, y, sign * excursion.limit, where=sign * y > excursion.limit, interpolate=True,
                           color=colours[excursion.joint], alpha=0.35, lw=0, zorder=2.5)
    return _notes(excursions, colours, digit)


def plot_estimates(result: SimulationResult, estimates: tuple[list[str], np.ndarray, np.ndarray] | None = None,
                   path: PathArg = None, *, hand: Any = None, digit: str | None = None, ax: AxesArg = None,
                   figsize: tuple[float, float] | None = None, column: bool = True, time_scale: str = "linear",
                   decimate: bool = True, title: str | None = None, dpi: float | None = None) -> Figure:
    """Parameter estimates against their true values: one panel per digit of estimate / true, and one
    panel of the estimates whose true value is zero, drawn as they are (SI units; a ratio to zero
    means nothing).

    A parameter belongs to a digit when its name starts with the digit's name ("little.ZZ3R",
    "little_distal.m"); others go to a last panel "other". "Zero" is |true| <= 1e-12 of the
    largest |true|.

    Args:
        result: A run of the adaptive controller.
        estimates: ``(names (k,), history (N, k), true (k,))``, e.g.
            :func:`prosthand.experiment.identifiable_estimates` (what ``prosthand simulate`` plots). Default:
            those of `hand` when given, else the controller's raw state (``result.state`` against
            ``result.true_state``).
        hand: The run's :class:`~prosthand.model.Hand`, for the identifiable combinations.
        digit: Only this digit's parameters (and its zero-valued ones).
        ax: One Axes per panel, in the order above: the digits with a nonzero-true parameter, then
            "true = 0" if any, then "other" if any.
        path, figsize, column, time_scale ("linear" or "log"), decimate, title, dpi: As for :func:`plot_angles`.

    Returns:
        The Figure.

    Raises:
        InputError: A run without estimates, inconsistent `estimates` shapes, or as for
            :func:`plot_errors`. OutputError: The file cannot be written.
    """
    result = check_result(result)
    _digits(result, digit)
    names, history, true = _estimates(result, estimates, hand)
    scale = check_choice("time_scale", time_scale, ("linear", "log"))
    rows = _estimate_rows(names, true, list(result.digits), digit)
    _check_output(path, dpi)
    # one colour per parameter name across the digits ("ZZ1R" alike everywhere): one legend for all panels
    kinds = list(dict.fromkeys(names[k].split(".", 1)[-1] for _, members, as_ratio in rows if as_ratio
                               for k in members))
    legend_rows = math.ceil(len(kinds) / _KIND_COLUMNS)
    p = panels(ax, len(rows), 1, figsize=figsize, column=column, row_height=1.1,
               what=", ".join(label for label, _, _ in rows), margins=Margins(top=0.3 + 0.14 * legend_rows))
    axis = time_axis(result.t, scale)
    for row, (label, members, as_ratio) in enumerate(rows):
        a = p.axes[row, 0]
        if as_ratio:
            for k in members:
                kind = names[k].split(".", 1)[-1]
                _line(a, axis, history[:, k] / true[k], decimate, lw=0.9, color=f"C{kinds.index(kind) % 10}",
                      label=kind)
            a.axhline(1.0, color="0.45", lw=0.7, ls="--", zorder=1.5)
            # linear within +-2 (where a converging estimate is), logarithmic beyond (a ratio of 100 shows too)
            set_symlog(a, "y", 2.0, 1.5)
            a.set_ylabel(f"{label}\nestimate / true", **p.style.fonts())
        else:
            unit = _draw_zero_true(a, axis, names, history, members, result, decimate)
            a.set_ylabel(f"{label}\nestimate ({unit})", **p.style.fonts())
            key(a, p.style)
        apply_time_axis(a, axis, p.style, label=row == len(rows) - 1 or not p.created,
                        scale=row == 0 or not p.created)
        a.grid(alpha=0.3, lw=0.5)
    _kind_legend(p, [a for a, (_, _, as_ratio) in zip(p.axes[:, 0], rows) if as_ratio], kinds)
    _title(p, title, f"Parameter estimates ({_controller(result)})")
    return finish(p, path, dpi)


def _kind_legend(p: Panels, ratio_axes: list[Axes], kinds: list[str]) -> None:
    """The parameter names' legend: under the title of a new figure, else in the first ratio panel."""
    if not ratio_axes:
        return
    handles = {label: h for a in ratio_axes for h, label in zip(*a.get_legend_handles_labels())}
    if not p.created:
        key(ratio_axes[0], p.style, ncol=_KIND_COLUMNS)
        return
    height = p.figure.get_size_inches()[1]
    p.figure.legend([handles[k] for k in kinds], kinds, loc="upper center", bbox_to_anchor=(0.5, 1 - 0.2 / height),
                    ncol=_KIND_COLUMNS, frameon=False, handlelength=1.4, columnspacing=0.9, handletextpad=0.4,
                    borderpad=0.1, **p.style.fonts(small=True))


def _draw_zero_true(a: Axes, axis: TimeAxis, names: list[str], history: np.ndarray, members: list[int],
                    result: SimulationResult, decimate: bool) -> str:
    """Estimates of true-zero parameters, one colour (and one legend entry) per digit, in units of a power
    of ten of SI (returned, e.g. "1e-3 SI"), so that the tick labels stay short."""
    largest = float(np.abs(history[:, members]).max()) if history.size else 0.0
    exponent = math.floor(math.log10(largest)) if largest > 0 and math.isfinite(largest) else 0
    colours: dict[str, Any] = {}
    for k in members:
        owner = _owner(names[k], list(result.digits)) or "other"
        first = owner not in colours
        colours.setdefault(owner, f"C{len(colours) % 10}")
        _line(a, axis, history[:, k] / 10.0 ** exponent, decimate, lw=0.9, color=colours[owner],
              label=owner if first else None)
    a.axhline(0.0, color="0.45", lw=0.7, ls="--", zorder=1.5)
    return "SI" if exponent == 0 else f"1e{exponent} SI"


def _owner(name: str, digits: list[str]) -> str | None:
    head = name.split(".", 1)[0]
    return next((d for d in digits if head == d or head.startswith(d + "_")), None)


def _estimates(result: SimulationResult, estimates, hand) -> tuple[list[str], np.ndarray, np.ndarray]:
    if estimates is None and hand is not None:
        from ..experiment import identifiable_estimates

        estimates = identifiable_estimates(result, hand)
    if estimates is None:
        if not result.state_names:
            raise InputError("result", f"has no parameter estimates (controller "
                             f"{_controller(result) or 'unknown'}); plot_estimates needs an adaptive run", None)
        estimates = (result.state_names, result.state,
                     result.true_state if result.true_state.size else np.full(len(result.state_names), np.nan))
    try:
        names, history, true = estimates
        names = [str(n) for n in names]
        history, true = np.asarray(history, dtype=float), np.asarray(true, dtype=float)
    except (TypeError, ValueError):
        raise InputError("estimates", "expected (names, history (N, k), true (k,))", estimates) from None
    if history.shape != (result.t.size, len(names)) or true.shape != (len(names),):
        raise InputError("estimates", f"expected names (k,), history ({result.t.size}, k) and true (k,), got "
                         f"{len(names)} names, history {history.shape}, true {true.shape}", estimates)
    return names, history, true


def _estimate_rows(names: list[str], true: np.ndarray, digits: list[str], digit: str | None
                   ) -> list[tuple[str, list[int], bool]]:
    """(label, parameter indices, drawn as ratio) per panel: digits, then "true = 0", then "other"."""
    largest = float(np.nanmax(np.abs(true))) if np.isfinite(true).any() else 0.0
    zero = ~(np.abs(true) > _ZERO_TRUE * largest)  # nan (no truth known) counts as zero: drawn as it is
    owner = [_owner(n, digits) for n in names]
    keep = [k for k, o in enumerate(owner) if digit is None or o == digit]
    if digit is not None:
        digits = [digit]
    rows = [(d, [k for k in keep if owner[k] == d and not zero[k]], True) for d in digits]
    rows = [r for r in rows if r[1]]
    zeros = [k for k in keep if zero[k]]
    others = [k for k in keep if owner[k] is None and not zero[k]]
    if zeros:
        rows.append(("true = 0" if np.isfinite(true[zeros]).all() else "no true value", zeros, False))
    if others:
        rows.append(("other", others, True))
    if not rows:
        raise InputError("digit", f"no parameter estimate belongs to {digits[0]!r}", digits[0])
    return rows


def plot_result(result: SimulationResult, kind: str = "errors", digit: str | None = None, ax: AxesArg = None,
                **options: Any) -> Figure:
    """One of the plots above by name: what :meth:`SimulationResult.plot` calls.

    Args:
        kind: "errors", "angles", "torques" or "estimates". digit, ax, options: passed on.

    Raises:
        InputError: An unknown kind, or as the plot function raises.
    """
    plot = {"errors": plot_errors, "angles": plot_angles, "torques": plot_torques,
            "estimates": plot_estimates}[check_choice("kind", kind, KINDS)]
    return plot(result, digit=digit, ax=ax, **options)


def plot_all(result: SimulationResult, folder: str | os.PathLike[str],
             estimates: tuple[list[str], np.ndarray, np.ndarray] | None, *, hand: Any = None,
             limits: JointLimits | None = None, dpi: float | None = None, workers: int = 1) -> list[Path]:
    """Every plot of a run into `folder` as PNG: errors_<digit>.png, angles_<digit>.png, torques.png and,
    when `estimates` is given, estimates.png (each atomically), with the default options of each plot.

    Args:
        result: The run. folder: An existing folder.
        estimates: ``(names, history, true)`` as for :func:`plot_estimates`, or ``None`` for no estimates plot.
        hand, limits: The limits to draw on the angle and torque plots (see :func:`plot_angles`).
        dpi: PNG resolution (default 150).
        workers: Processes rendering the files at once, this one included (default 1: this process
            alone). More than one forks helpers, only where forking is safe (Linux, no other thread in
            this process, a second CPU; see :mod:`prosthand._workers`), about halving the time
            on two cores; the files are the same either way. Opt-in: a library does not fork its
            caller's process unasked.

    Returns:
        The absolute paths written, in the order above.

    Raises:
        InputError: As for the plot functions. OutputError: A file cannot be written.
    """
    with start_plot_all(result, folder, estimates, hand=hand, limits=limits, dpi=dpi, workers=workers,
                        here=True) as pending:
        return pending.wait()


class PendingPlots:
    """The files of :func:`start_plot_all` being rendered. A context manager: leaving it before
    :meth:`wait` (e.g. on an error) stops the rendering."""

    def __init__(self, batch: Batch, targets: list[Path]) -> None:
        self._batch, self._targets = batch, targets

    def wait(self) -> list[Path]:
        """Wait until every file is written (those of a failed helper are rendered here).

        Returns:
            The absolute paths written, in :func:`plot_all`'s order.

        Raises:
            InputError, OutputError: As for :func:`plot_all`.
        """
        self._batch.wait()
        return list(self._targets)

    def close(self) -> None:
        """Stop the rendering still under way (the files not yet written stay missing)."""
        self._batch.close()

    def __enter__(self) -> "PendingPlots":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_plot_all(result: SimulationResult, folder: str | os.PathLike[str],
                   estimates: tuple[list[str], np.ndarray, np.ndarray] | None, *, hand: Any = None,
                   limits: JointLimits | None = None, dpi: float | None = None, workers: int = 2,
                   here: bool = False, busy: float = 0.0) -> PendingPlots:  # started in the background: a helper by definition
    """Start rendering :func:`plot_all`'s files in a forked helper, so that this process can write other
    files meanwhile::

        with start_plot_all(result, folder, estimates, hand=hand) as plots:
            result.save(folder / "results.npz")      # while the plots are rendered
            paths = plots.wait()

    Where forking is not possible (see `workers` of :func:`plot_all`), the files are rendered in
    this process by :meth:`PendingPlots.wait`.

    Args:
        result, folder, estimates, hand, limits, dpi: As for :func:`plot_all`.
        workers: Processes, this one included (default 2: one helper renders every file).
        here: This process also renders a share, in :meth:`PendingPlots.wait`.
        busy: With `here`, the time this process spends on other work before it waits, s (on the
            machine of :data:`RENDER_COST_S`'s measurements): its share is that much smaller.

    Returns:
        The :class:`PendingPlots`; its ``wait()`` returns the paths.

    Raises:
        InputError: Not a result, bad limits or dpi. OutputError: `folder` missing, or a file there that
            is not a regular one (both checked before any rendering starts).
    """
    jobs, costs, targets = plot_all_jobs(result, folder, estimates, hand=hand, limits=limits, dpi=dpi)
    return PendingPlots(start_jobs(jobs, costs, workers, here=here, busy=busy), targets)


def plot_all_jobs(result: SimulationResult, folder: str | os.PathLike[str],
                  estimates: tuple[list[str], np.ndarray, np.ndarray] | None, *, hand: Any = None,
                  limits: JointLimits | None = None, dpi: float | None = None
                  ) -> tuple[list[Callable[[], Path]], list[float], list[Path]]:
    """:func:`plot_all`'s files as jobs: ``(jobs, costs, targets)``, job ``k`` rendering and writing ``targets[k]``
    (and returning it) at a cost of about ``costs[k]`` s. The same arguments give the same list, in any process
    (what :class:`prosthand._workers.Standby`'s helpers rely on).

    Raises:
        As :func:`start_plot_all`, before any rendering.
    """
    result = check_result(result)
    resolved = resolve_limits(result, hand, limits)
    if dpi is not None:
        check_number("dpi", dpi, DPI_RANGE)
    cost = RENDER_COST_S
    # file, figure, cost (s), the figures kept for the next one of their kind (one digit each: same layout)
    jobs: list[tuple[str, Callable[[], Figure], float, FigureReuse | None]] = []
    per_digit = {"errors": FigureReuse(), "angles": FigureReuse()}
    for name in result.digits:
        jobs.append((f"errors_{name}.png", lambda name=name: plot_errors(result, name), cost["errors"],
                     per_digit["errors"]))
        jobs.append((f"angles_{name}.png", lambda name=name: plot_angles(result, name, limits=resolved),
                     cost["angles"], per_digit["angles"]))
    jobs.append(("torques.png", lambda: plot_torques(result, limits=resolved), cost["torques"] * len(result.digits),
                 None))
    if estimates is not None:
        jobs.append(("estimates.png", lambda: plot_estimates(result, estimates),
                     cost["estimates"] * (len(result.digits) + 1), None))
    targets = [figure_format(Path(folder) / file)[0] for file, _, _, _ in jobs]
    return ([(lambda draw=draw, target=target: save_figure(draw(), target, dpi=dpi)) if reuse is None else
             (lambda draw=draw, target=target, reuse=reuse: reuse.render(draw, target, dpi))
             for (_, draw, _, reuse), target in zip(jobs, targets)], [cost for _, _, cost, _ in jobs], targets)


def warm_up() -> None:
    """Render a small figure with text to PNG in memory: what a process's first figure pays once (the fonts
    loaded, the canvas set up), paid ahead (e.g. by a helper forked before a simulation)."""
    from ._figure import render_figure

    figure = Figure(figsize=(1.0, 0.5))
    axes = figure.add_subplot()
    axes.plot([0.0, 1.0], [0.0, 1.0], label="warm")
    axes.set_xlabel("t (s)")
    axes.legend()
    render_figure(figure, "png")
