"""Robustness sweeps: thousands of closed-loop runs over what the controller does not know.

A sweep (:func:`load_sweep`, a TOML file: see :mod:`prosthand.sweep.spec`) draws, per trial, the
plant's mass and inertia factors and centre-of-mass shifts, the gains, the law, the noise and the
disturbance from the distributions it names, on top of a base ``prosthand simulate`` configuration.
A trial is a pure function of (sweep seed, trial id) and maps to a full
:class:`~prosthand.config.SimulateConfig`, so any trial can be re-run alone (:func:`rerun_trial`).
:func:`run_sweep` runs the trials on an :class:`Engine` (:class:`LocalEngine`, a process pool; or
:class:`DaskEngine`, a Dask cluster), streams one row per trial into ``trials.parquet``, and writes
``summary.json`` and plots. What the command line runs::

    prosthand sweep --trials 1000 --config sweep.toml --out sweep-out [--scheduler tcp://host:8786]
    prosthand sweep --resume --trials 1000 --config sweep.toml --out sweep-out
    prosthand sweep --rerun sweep-out 17 --out trial-17

Importing this package loads nothing heavy (numpy, Pinocchio and pyarrow load on first use).
"""

from __future__ import annotations

import importlib

__all__ = ["SweepSpec", "Distribution", "Trial", "load_sweep", "run_sweep", "rerun_trial", "SweepOutcome", "Engine",
           "LocalEngine", "DaskEngine", "WorkerLost", "robust_range", "plot_robustness"]

_WHERE = {"SweepSpec": "spec", "Distribution": "spec", "Trial": "spec", "load_sweep": "spec", "run_sweep": "runner",
          "rerun_trial": "runner", "SweepOutcome": "runner", "Engine": "engine", "WorkerLost": "engine",
          "LocalEngine": "local", "DaskEngine": "dask_engine", "robust_range": "report", "plot_robustness": "plots"}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module 'prosthand.sweep' has no attribute '{name}'")
