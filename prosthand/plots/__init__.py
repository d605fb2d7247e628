"""Plots of simulation runs (angles in degrees), in the manner of the paper's Figures 8-17, and overlays of runs.

Every plot function takes a :class:`~prosthand.simulation.SimulationResult` and returns its
:class:`matplotlib.figure.Figure`; results also have :meth:`~prosthand.simulation.SimulationResult.plot`::

    from prosthand import load_hand
    from prosthand.config import SimulateConfig
    from prosthand.experiment import run
    from prosthand.plots import compare, plot_angles

    hand = load_hand()
    adaptive = run(hand, SimulateConfig().with_options(duration=2)).result
    pd = run(hand, SimulateConfig().with_options(controller="pd", duration=2)).result
    fig = adaptive.plot("errors", digit="little")               # a Figure; fig.savefig(...) as usual
    plot_angles(adaptive, "little", "angles.pdf", hand=hand)   # with the joint limits, saved as PDF
    compare([pd, adaptive], ["PD", "adaptive"], "compare.svg", digit="little", hand=hand)

The plots: :func:`plot_errors` (one panel per digit: the time logarithmic beyond 10 ms, the error
linear within +-1 deg and logarithmic beyond; or the first second beside the whole run, zoomed), :func:`plot_angles`
(desired and actual, joint limits), :func:`plot_torques` (effort limits), :func:`plot_estimates`
(estimate / true, and the true-zero parameters as they are), :func:`compare` (runs overlaid; also
``prosthand compare``), :func:`plot_all` (the PNGs of an output folder; :func:`start_plot_all`
renders them in a forked helper while the caller writes other files).

Conventions shared by every function:

- ``path``: also save the figure there, in the format its suffix names: ``.png``, ``.pdf`` or ``.svg``
  (anything else is an :class:`~prosthand.errors.InputError`, raised before anything is drawn). The
  file is rendered in memory and written atomically (:func:`prosthand._files.write_atomic`).
- ``ax``: draw into your Axes instead of a new figure; an Axes for a one-panel plot, else a sequence
  of Axes (row by row; each function's docstring says how many). The figure returned is theirs.
- ``figsize``, ``column``: by default a figure is 3.5 inches wide, one column of a two-column
  paper, with 8 pt labels and 7 pt ticks, legends and notes; ``column=False`` makes it 7 in wide.
  On your own Axes, your fonts are kept.
- ``time_scale``: "linear", or "log": the time since the start, linear up to 10 ms and logarithmic
  beyond, so that the first second takes most of the axis and t = 0 is on it.
- ``hand`` or ``limits``: the joint and effort limits to draw (a result does not hold its hand);
  excursions beyond them are shaded and written out (:func:`limit_excursions`).
- ``decimate`` (default ``True``): each line is drawn as its min/max envelope over 1000 time bins
  (:func:`envelope`), which looks the same at any print size (peaks are kept) for a fraction of
  the 10001 samples of a 20 s run; ``False`` draws every sample (e.g. to zoom in interactively).

Importing this module changes no global state: no backend switch, no ``pyplot``, no ``rcParams``;
a figure is a bare ``Figure``, and saving needs no display.
"""

from __future__ import annotations

from ._compare import compare, load_runs
from ._figure import COLUMN_WIDTH_IN, FORMATS, PAGE_WIDTH_IN, envelope, save_figure
from ._limits import Excursion, JointLimits, limit_excursions
from ._run import (KINDS, PendingPlots, plot_all, plot_angles, plot_errors, plot_estimates, plot_result, plot_torques,
                   start_plot_all)

__all__ = ["plot_errors", "plot_angles", "plot_torques", "plot_estimates", "plot_all", "start_plot_all",
           "PendingPlots", "plot_result", "compare",
           "load_runs", "limit_excursions", "JointLimits", "Excursion", "save_figure", "envelope", "FORMATS",
           "KINDS", "COLUMN_WIDTH_IN", "PAGE_WIDTH_IN"]
