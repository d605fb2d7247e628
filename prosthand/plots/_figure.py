"""What every plot shares: the figure and its panels, the column style, the time axis, decimation, saving.

Nothing here changes matplotlib's global state: figures are bare :class:`matplotlib.figure.Figure`
objects (no pyplot, no backend switch, no ``rcParams`` change; font sizes are set on each artist).
Only while a PNG is rendered is one setting different (:data:`PNG_TEXT`, in ``matplotlib.rc_context``,
restored on the way out, also on an error; one PNG at a time across threads, so that none restores what
another changed; a thread of the user's rendering meanwhile would see the setting).
"""

from __future__ import annotations

import io
import math
import os
import threading
from collections.abc import Callable, Sequence
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.ticker import FormatStrFormatter, MaxNLocator, NullLocator

from .._files import output_file, write_atomic
from ..errors import InputError
from ..simulation import SimulationResult

COLUMN_WIDTH_IN = 3.5  # one column of a two-column paper
PAGE_WIDTH_IN = 7.0  # both columns
LABEL_PT = 8.0  # axis labels and titles at the printed size
SMALL_PT = 7.0  # ticks, legends, annotations: the smallest print most journals accept
PNG_COMPRESS_LEVEL = 3  # zlib's level for PNG (Pillow's default 6): ~5 % of a figure's rendering saved, ~5 % larger
# rcParams while a PNG is rendered: text without FreeType's hinting (the glyphs' outlines as they are, as in a
# PDF or SVG; at 150 dpi a few pixels of each glyph's edge differ, the text reads the same): ~10 % of a figure's
# rendering saved (benchmarks/bench_plots.py)
PNG_TEXT = {"text.hinting": "no_hinting"}
PNG_DPI = 150  # a 3.5 inch figure is then 525 px wide (the 7 inch figures of before were 770 px at 110 dpi)
SCREEN_BINS = 1000  # time bins per line (a min and a max each): above any axes' width in pixels
FORMATS = {"png": {}, "pdf": {"CreationDate": None}, "svg": {"Date": None}}  # suffix -> metadata: no date in files
TIME_SCALES = ("linear", "log", "split")
SIZE_RANGE_IN = (0.5, 50.0)  # a figure's width and height, inches
DPI_RANGE = (10.0, 1200.0)
MAX_PIXELS = 100e6  # a PNG of at most this many pixels (400 MB of RGBA while rendering)
LOG_FROM_S = 0.01  # a "log" time axis is linear up to 10 ms after the start (so t = 0 shows), logarithmic beyond


@dataclass(frozen=True)
class Style:
    """Font sizes of a plot: points, or ``None`` to keep matplotlib's (on Axes the caller made)."""

    label: float | None
    small: float | None

    def fonts(self, small: bool = False) -> dict[str, float]:
        """``{"fontsize": pt}`` for a text call, empty when the caller's style applies."""
        size = self.small if small else self.label
        return {} if size is None else {"fontsize": size}


PRINT = Style(LABEL_PT, SMALL_PT)
CALLER = Style(None, None)


@dataclass(frozen=True)
class Panels:
    """The panels of one plot: its root figure, the (rows, cols) grid of Axes, and the style to use.

    ``created`` says whether the plot made the figure (then it also owns the layout).
    """

    figure: Figure
    axes: np.ndarray
    style: Style
    created: bool


def check_result(result: Any) -> SimulationResult:
    """`result` if it is a :class:`SimulationResult`, else an :class:`InputError`."""
    if not isinstance(result, SimulationResult):
        raise InputError("result", f"expected a prosthand SimulationResult (run(hand, config).result, or "
                         f"SimulationResult.load(path)), got {type(result).__name__}", result)
    return result


def check_choice(name: str, value: Any, choices: Sequence[str]) -> str:
    """`value` if it is one of `choices`, else an :class:`InputError` listing them."""
    if not isinstance(value, str) or value not in choices:
        raise InputError(name, f"expected one of {', '.join(map(repr, choices))}, got {value!r}", value)
    return value


def check_number(name: str, value: Any, bounds: tuple[float, float]) -> float:
    """`value` as a float within `bounds` (inclusive), else an :class:`InputError` naming `name`."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if not ok or not bounds[0] <= float(value) <= bounds[1]:
        raise InputError(name, f"expected a number in [{bounds[0]:g}, {bounds[1]:g}], got {value!r}", value)
    return float(value)


def check_figsize(figsize: Any) -> tuple[float, float] | None:
    """`figsize` as (width, height) inches within :data:`SIZE_RANGE_IN`, or ``None``; else an :class:`InputError`."""
    if figsize is None:
        return None
    if not isinstance(figsize, (tuple, list, np.ndarray)) or len(figsize) != 2:
        raise InputError("figsize", f"expected (width, height) in inches, got {figsize!r}", figsize)
    return check_number("figsize", figsize[0], SIZE_RANGE_IN), check_number("figsize", figsize[1], SIZE_RANGE_IN)


def figure_format(path: str | os.PathLike[str], what: str = "path") -> tuple[Path, str]:
    """The absolute output path and the format its suffix names (png, pdf or svg), checked before drawing.

    Args:
        path: The figure's file. what: Its name in the error message (e.g. "--out").

    Raises:
        InputError: `path` is not a usable path, or its suffix is not .png, .pdf or .svg.
        OutputError: `path` is a folder, a link or a device, or its folder does not exist.
    """
    target = output_file(path, what)
    fmt = target.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        shown = f"the suffix '{target.suffix}'" if target.suffix else "no suffix"
        raise InputError(what, f"{target} has {shown}; the suffix sets the format: expected "
                         f"{', '.join('.' + f for f in FORMATS)}", str(path))
    return target, fmt


def save_figure(figure: Figure, path: str | os.PathLike[str], *, dpi: float | None = None) -> Path:
    """Render `figure` in the format its path's suffix names and write it atomically.

    Args:
        figure: A matplotlib Figure (a bare one is enough: no pyplot, no backend needed).
        path: ``.png``, ``.pdf`` or ``.svg`` (any case).
        dpi: Raster resolution, dots per inch (default :data:`PNG_DPI`; PDF and SVG are vector
            graphics, where it only sets the resolution of rasterised artists).

    Returns:
        The absolute path written.

    Raises:
        InputError: An unknown suffix or an unusable path, a dpi outside [10, 1200] or a PNG of more
            than 1e8 pixels (nothing is rendered then).
        OutputError: The file cannot be written (no partial file is left).
    """
    target, fmt = figure_format(path)
    dpi = PNG_DPI if dpi is None else check_number("dpi", dpi, DPI_RANGE)
    width, height = figure.get_size_inches()
    if fmt == "png" and width * height * dpi ** 2 > MAX_PIXELS:
        raise InputError("dpi", f"{width:g} x {height:g} in at {dpi:g} dpi is {width * height * dpi ** 2:.3g} pixels; "
                         f"expected at most {MAX_PIXELS:.0e} (a smaller dpi or figure, or .pdf / .svg)", dpi)
    return write_atomic(target, render_figure(figure, fmt, dpi))


def render_figure(figure: Figure, fmt: str, dpi: float = PNG_DPI) -> bytes:
    """The bytes of `figure` in `fmt` ("png", "pdf" or "svg") at `dpi`, as :func:`save_figure` writes them
    (no date in the metadata; PNG at zlib level :data:`PNG_COMPRESS_LEVEL`, its text unhinted: :data:`PNG_TEXT`)."""
    buffer = io.BytesIO()
    if fmt != "png":
        figure.savefig(buffer, format=fmt, dpi=dpi, metadata=FORMATS[fmt])
        return buffer.getvalue()
    with _PNG_RENDERING, rc_context(PNG_TEXT):  # one at a time: each restores the rcParams it found
        figure.savefig(buffer, format=fmt, dpi=dpi, metadata=FORMATS[fmt],
                       pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return buffer.getvalue()


_PNG_RENDERING = threading.Lock()  # render_figure's PNGs, across threads (rc_context saves and restores all rcParams)


def root_figure(ax: Axes) -> Figure:
    """The top-level Figure of `ax` (through any SubFigure)."""
    figure = ax.figure
    while getattr(figure, "figure", figure) is not figure:  # a SubFigure's .figure is its parent's root
        figure = figure.figure
    return figure


@dataclass(frozen=True)
class Margins:
    """Space around and between the panels of a new figure, inches (fixed: no layout pass at save time).

    A layout engine (constrained or tight) draws the whole figure once more before saving it;
    with the print style's fixed font sizes the space the labels need is known beforehand.
    """

    left: float = 0.72  # a two-line y label and tick labels of up to 5 characters
    right: float = 0.16  # half the last x tick label
    top: float = 0.3  # the title
    bottom: float = 0.36  # the x tick labels and label
    hgap: float = 0.1  # between rows (inner rows have no x tick labels)
    wgap: float = 0.42  # between columns (the y tick labels of the next one)


def grid_params(size: tuple[float, float], rows: int, cols: int, margins: Margins) -> dict[str, float]:
    """``gridspec_kw`` placing a (rows, cols) grid in a figure of `size` inches with `margins`."""
    width, height = size
    left, right = margins.left / width, 1 - margins.right / width
    bottom, top = margins.bottom / height, 1 - margins.top / height
    cell_w = max((width * (right - left) - (cols - 1) * margins.wgap) / cols, 0.1)
    cell_h = max((height * (top - bottom) - (rows - 1) * margins.hgap) / rows, 0.1)
    return {"left": left, "right": right, "bottom": bottom, "top": top, "wspace": margins.wgap / cell_w,
            "hspace": margins.hgap / cell_h}


def panels(ax: Axes | Sequence[Axes] | None, rows: int, cols: int, *, figsize: tuple[float, float] | None,
           column: bool, row_height: float, what: str, margins: Margins = Margins(),
           sharex: bool | str = "col") -> Panels:
    """The (rows, cols) Axes of a plot: new ones in a new Figure, or the caller's.

    Args:
        ax: ``None`` (a new Figure), one Axes (a one-panel plot) or a sequence of rows * cols Axes,
            row by row (a NumPy array of Axes, as from ``plt.subplots``, is flattened).
        figsize: (width, height), inches; default: the column (or page) width, `row_height` per row.
        column: Default width :data:`COLUMN_WIDTH_IN` (else :data:`PAGE_WIDTH_IN`).
        what: The panels, in words, for the error message (e.g. "first second, whole run").
        margins: Of a new figure.

    Raises:
        InputError: `ax` is not an Axes or holds the wrong number of them; `figsize` is not two numbers
            in [0.5, 50] inches.
    """
    figsize = check_figsize(figsize)
    if ax is None:
        width = COLUMN_WIDTH_IN if column else PAGE_WIDTH_IN
        size = figsize if figsize is not None else (width, row_height * rows + margins.top + margins.bottom)
        reuse = _REUSE.get()
        if reuse is not None:
            return reuse._panels((rows, cols, tuple(size), margins, sharex),
                                 lambda: _new_panels(size, rows, cols, margins, sharex))
        return _new_panels(size, rows, cols, margins, sharex)
    given = [ax] if isinstance(ax, Axes) else list(np.ravel(np.asarray(ax, dtype=object)))
    if len(given) != rows * cols or not all(isinstance(a, Axes) for a in given):
        raise InputError("ax", f"this plot draws {rows * cols} panel(s) ({what}); expected "
                         f"{'one Axes' if rows * cols == 1 else f'a sequence of {rows * cols} Axes, row by row'}, "
                         f"got {_describe(ax)}", ax)
    return Panels(root_figure(given[0]), np.array(given, dtype=object).reshape(rows, cols), CALLER, False)


class FigureReuse:
    """New figures drawn again instead of made anew: what :func:`plot_all` does with its figures of one
    digit each (about a quarter of their CPU time saved: the Axes, their ticks and the renderer with its
    text metrics are kept).

    Within :meth:`draw`, a plot function that makes its own figure gets a kept one of the same layout
    if there is one, cleared back to the state of a new one (:func:`clear_panels`); :meth:`keep` puts it
    back once saved. The file is byte for byte that of a new figure (``tests/test_plots.py`` checks
    it for every digit, in both orders), so which process renders which file does not matter.
    """

    def __init__(self) -> None:
        self._free: dict[tuple, Panels] = {}  # layout -> a saved figure, free to be drawn again
        self._out: dict[int, tuple[tuple, Panels]] = {}  # id(figure) -> (layout, panels): drawn, not kept yet
        self._lock = threading.Lock()

    def draw(self, plot: Callable[[], Figure]) -> Figure:
        """``plot()`` (a plot function making its own figure), on a kept figure of its layout when there
        is one; :meth:`keep` the figure once it is saved."""
        token = _REUSE.set(self)
        try:
            return plot()
        finally:
            _REUSE.reset(token)

    def keep(self, figure: Figure) -> None:
        """Keep `figure` (drawn by :meth:`draw` and saved) for the next plot of its layout."""
        with self._lock:
            layout, p = self._out.pop(id(figure), (None, None))
            if p is not None:
                self._free[layout] = p

    def render(self, plot: Callable[[], Figure], path: str | os.PathLike[str], dpi: float | None) -> Path:
        """:meth:`draw`, :func:`save_figure` to `path`, :meth:`keep`: a job of :func:`plot_all`. A figure
        whose drawing or saving failed is not kept."""
        figure = self.draw(plot)
        written = save_figure(figure, path, dpi=dpi)
        self.keep(figure)
        return written

    def _panels(self, layout: tuple, make: Callable[[], Panels]) -> Panels:
        """The Panels of a new figure of `layout`: a kept one, cleared, else ``make()``'s (drawn by its own
        Agg canvas from now on: its renderer, and the text metrics cached for it, last)."""
        with self._lock:
            p = self._free.pop(layout, None)
        if p is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            p = make()
            FigureCanvasAgg(p.figure)
        else:
            clear_panels(p)
        with self._lock:
            self._out[id(p.figure)] = (layout, p)
        return p


_REUSE: ContextVar[FigureReuse | None] = ContextVar("prosthand_figure_reuse", default=None)


def clear_panels(p: Panels) -> None:
    """Take everything a plot drew off the Axes of `p` (its own new figure) and set their scales, limits,
    autoscaling and colour cycle back to a new Axes' (linear, 0 to 1, on, the first colour), so that a
    plot drawn next makes the same figure as on new Axes. Tick objects, labels' Text objects and the
    figure's title stay (each plot sets their text again)."""
    for a in p.axes.flat:
        if a.legend_ is not None:
            a.legend_.remove()
        for artist in [*a.lines, *a.collections, *a.texts, *a.patches, *a.images, *a.artists, *a.tables]:
            artist.remove()
        a.set_xscale("linear")
        a.set_yscale("linear")
        a.relim()
        a.set_xlim(0.0, 1.0)
        a.set_ylim(0.0, 1.0)
        a.set_autoscale_on(True)
        a.set_prop_cycle(None)
    for legend in list(p.figure.legends):
        legend.remove()


def _new_panels(size: tuple[float, float], rows: int, cols: int, margins: Margins, sharex: bool | str) -> Panels:
    figure = Figure(figsize=size)
    axes = figure.subplots(rows, cols, squeeze=False, sharex=sharex, gridspec_kw=grid_params(size, rows, cols, margins))
    for a in axes.flat:
        a.tick_params(labelsize=SMALL_PT)
    return Panels(figure, axes, PRINT, True)


def _describe(ax: Any) -> str:
    if isinstance(ax, (list, tuple, np.ndarray)):
        return f"{len(np.ravel(np.asarray(ax, dtype=object)))} item(s)"
    return type(ax).__name__


def finish(p: Panels, path: str | os.PathLike[str] | None, dpi: float | None) -> Figure:
    """Save the figure when a path was given; return it."""
    if path is not None:
        save_figure(p.figure, path, dpi=dpi)
    return p.figure


@dataclass(frozen=True)
class TimeAxis:
    """How a panel shows time: the samples drawn (an index array), their x values and the axis scale."""

    index: np.ndarray
    x: np.ndarray
    log: bool
    label: str


def time_axis(t: np.ndarray, scale: str, *, until: float | None = None) -> TimeAxis:
    """The samples and x values of `t` (s) on a "linear" or "log" axis.

    A "log" axis shows the time since t[0], linear up to :data:`LOG_FROM_S` and logarithmic beyond
    (matplotlib's "symlog"), so that the start, t = 0, is on it and the first second takes most of it.

    Args:
        until: Keep only t <= t[0] + `until` (the "first second" panel), s.
    """
    start = t[0] if t.size else 0.0
    keep = np.ones(t.shape, bool) if until is None else t <= start + until + 1e-12
    if scale == "log":
        label = f"time (s), log beyond {LOG_FROM_S:g} s"
        return TimeAxis(np.flatnonzero(keep), t[keep] - start, True,
                        label if start == 0 else label.replace("time (s)", f"time since {start:g} s (s)"))
    return TimeAxis(np.flatnonzero(keep), t[keep], False, "time (s)")


def set_symlog(ax: Axes, which: str, linthresh: float, linscale: float) -> None:
    """Make `ax`'s x or y axis (`which`) "symlog", its tick labels plain text ("%g": 10, 1, 0.01, not
    mathtext) and without minor ticks (symlog's default minor ticks fall on the major ones, where they
    are not drawn: computing them cost ~3 % of a figure's rendering, for nothing)."""
    axis = ax.xaxis if which == "x" else ax.yaxis
    (ax.set_xscale if which == "x" else ax.set_yscale)("symlog", linthresh=linthresh, linscale=linscale)
    axis.set_major_formatter(FormatStrFormatter("%g"))
    axis.set_minor_locator(NullLocator())


def apply_time_axis(ax: Axes, axis: TimeAxis, style: Style, *, label: bool = True, scale: bool = True) -> None:
    """Scale (log or linear), limits and label of `ax`'s x axis.

    Args:
        label: Write the axis label. scale: Set the scale and limits (``False`` for a panel sharing its
            x axis with one already set: they are shared, and each setting is done on every sharer).
    """
    if scale and axis.log:
        set_symlog(ax, "x", LOG_FROM_S, 0.5)
    elif scale:  # 0, 5, 10, 15, 20 rather than 0, 2.5, ..., 20: readable at a column's width, fewer labels to render
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5, steps=[1, 2, 5, 10]))
    if scale and axis.x.size > 1:
        ax.set_xlim(axis.x[0], axis.x[-1])
    if label:
        ax.set_xlabel(axis.label, **style.fonts())


def envelope(x: np.ndarray, y: np.ndarray, *, log: bool = False, decimate: bool = True,
             bins: int = SCREEN_BINS) -> tuple[np.ndarray, np.ndarray]:
    """A line thinned to what a screen or a print can show: per time bin, its lowest and highest sample.

    Peaks survive (every bin keeps its extremes, in time order), so the drawn line looks the same
    as the full one at any size up to `bins` pixels wide, at a fraction of the points.

    Args:
        x: (N,) increasing times. y: (N,) values.
        log: Bins equal on a "log" time axis (x >= 0; see :func:`time_axis`) instead of a linear one.
        decimate: ``False`` returns the line untouched (e.g. to zoom in interactively).

    Returns:
        (x, y) of at most 2 * `bins` + 2 samples, a subset of the input.
    """
    n = x.size
    if not decimate or n <= 2 * bins:
        return x, y
    pos = np.where(x < LOG_FROM_S, x / LOG_FROM_S, 1 + np.log(np.maximum(x, LOG_FROM_S) / LOG_FROM_S)) if log else x
    starts = np.unique(np.searchsorted(pos, np.linspace(pos[0], pos[-1], bins + 1)[:-1]))
    ends = np.append(starts[1:], n)
    bin_of = np.repeat(np.arange(starts.size), ends - starts)
    order = np.lexsort((y, bin_of))  # by bin, then value: each bin keeps its slots, lowest first
    keep = np.unique(np.concatenate((order[starts], order[ends - 1], [0, n - 1])))
    return x[keep], y[keep]


def key(ax: Axes, style: Style, *, notes: Sequence[tuple[str, Any]] = (), ncol: int | None = None) -> None:
    """The legend (one row of up to `ncol` entries) and `notes` ((text, colour) lines) in a band at the top
    of `ax`, made free of data by raising the y limit: nothing the plot shows is hidden under them."""
    handles, labels = ax.get_legend_handles_labels()
    ncol = ncol or max(len(handles), 1)
    rows = (math.ceil(len(handles) / ncol) if handles else 0) + len(notes)
    if not rows:
        return
    line = 1.3 * (style.small or FontProperties().get_size_in_points())  # pt per text line
    _headroom(ax, rows * line + 4)
    if handles:
        ax.legend(loc="upper left", ncol=ncol, frameon=False, handlelength=1.4, columnspacing=0.9,
                  handletextpad=0.4, borderaxespad=0.15, borderpad=0.1, **style.fonts(small=True))
    offset = (math.ceil(len(handles) / ncol) if handles else 0) * line + 3
    for k, (text, colour) in enumerate(notes):
        ax.annotate(text, xy=(0, 1), xycoords="axes fraction", xytext=(3, -offset - k * line),
                    textcoords="offset points", va="top", ha="left", color=colour, **style.fonts(small=True))


def _headroom(ax: Axes, points: float) -> None:
    """Raise `ax`'s upper y limit so that the top `points` of the axes hold no data (at most half of it)."""
    figure = root_figure(ax)
    height = ax.get_position().height * figure.get_size_inches()[1] * 72.0
    share = min(points / max(height, 1.0), 0.5)
    scale = ax.yaxis.get_transform()  # linear, log or symlog: the headroom is a share of the drawn height
    lo, hi = scale.transform(np.array([ax.get_ylim()]).T)[:, 0]
    ax.set_ylim(*scale.inverted().transform(np.array([[lo], [lo + (hi - lo) / (1 - share)]]))[:, 0])
