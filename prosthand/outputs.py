"""A simulation's outputs: its JSON summary, and the output folder ``prosthand simulate`` writes.

As a Python API (what ``prosthand simulate --out DIR`` runs)::

    from prosthand import load_hand
    from prosthand.outputs import simulate_to_folder
    run = simulate_to_folder(load_hand(), out="prosthand-out")   # the paper's scenario
    run.info["all_below_1deg_after_1s"], run.files

The folder follows :mod:`prosthand.run_folder`'s rules: a run replaces only files an earlier
prosthand run wrote there, one run at a time, the previous run set aside until the new one is
complete, ``prosthand-run.json`` saying which run the folder holds and whether it finished.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._arrays import jsonable
from .config import SimulateConfig
from .errors import SimulationError
from .experiment import Outcome, assemble, identifiable_estimates
from .model import Hand
from .model.hand import limit_fields
from .run_folder import RECORD, RunFolder
from .simulation import ERROR_BOUND_DEG, SimulationResult

__all__ = ["summary", "limit_report", "describe", "simulation_outputs", "estimate_output_bytes", "start_plots",
           "write_simulation", "plot_helpers", "summary_bytes", "simulate_to_folder", "FolderRun",
           "SCENE_FPS", "scene_fps"]

SCENE_FPS = 30.0  # the animation's frame rate, lowered for long runs to stay within the scene's frame limit
ESTIMATES_RATE = 10.0  # Hz: estimates.csv's rows (the estimates at the output rate, in full, are in results.npz)
ESTIMATES_DIGITS = 7  # significant digits in estimates.csv (float32's precision)


def summary(result: SimulationResult, scenario: str, controller: str, params: str | None,
            model: str | None = None) -> dict[str, Any]:
    """The JSON summary of a run (the shape other tools read: keys scenario, controller, model, params,
    duration_s, wall_time_s, steps, joints [per joint: name, digit, max_abs_err_after_1s_deg,
    settle_time_s, rms_err_deg, peak_torque_Nm], all_below_1deg_after_1s, integrator, rejected_steps),
    then what identifies the run, from its metadata (``None`` when missing): config
    (``SimulateConfig.to_dict()``: ``prosthand.config.from_dict(info["config"])`` rebuilds it), versions
    (Python's and the packages'), seed, commit (of prosthand's git checkout, ``None`` outside one) and
    urdf ("" for the embedded hand, else its absolute path).
    ``model`` is computed torque's "nominal" or "true", ``None`` for laws that read no parameter value."""
    metrics = result.metrics(after=1.0)  # the JSON key says "after 1 s"
    meta = result.metadata
    return {"scenario": scenario, "controller": controller, "model": model, "params": params,
            "duration_s": float(result.t[-1] - result.t[0]), "wall_time_s": meta["wall_time_s"],
            "steps": meta["steps"],
            "joints": [{"name": m.name, "digit": m.digit, "max_abs_err_after_1s_deg": m.max_abs_err_after_deg,
                        "settle_time_s": m.settle_time_s, "rms_err_deg": m.rms_err_deg,
                        "peak_torque_Nm": m.peak_torque_Nm} for m in metrics],
            "all_below_1deg_after_1s": result.all_below(bound_deg=ERROR_BOUND_DEG),
            "integrator": meta.get("integrator"), "rejected_steps": meta.get("rejected_steps"),
            **{key: meta.get(key) for key in ("config", "versions", "seed", "commit", "urdf")}}


def limit_report(plan, hand: Hand) -> list[dict[str, Any]]:
    """The plan's joint-limit violations (reported, never clamped), as JSON-able rows (rad, or m for a
    prismatic joint; s)."""
    return [{"joint": v.joint, "bound": v.bound, "limit": v.limit, "t_start": v.t_start, "t_end": v.t_end,
             "worst_excess": v.worst_excess, "text": str(v)} for v in plan.limit_report(hand)]


def describe(outcome: Outcome, hand: Hand, config: SimulateConfig, *, estimates=None) -> tuple[dict[str, Any], Any]:
    """The summary of a finished run (with the plan's limit report) and its identifiable estimates.

    Args:
        estimates: :func:`~prosthand.experiment.identifiable_estimates` of the run, when computed already.

    Returns:
        (info, estimates): the JSON summary (:func:`summary` plus ``plan_limit_violations``) and
        :func:`~prosthand.experiment.identifiable_estimates` (``None`` when nothing was estimated).
    """
    params = config.params if config.controller == "adaptive" else None
    model = config.model if config.controller == "computed-torque" else None
    info = summary(outcome.result, outcome.scenario, config.controller, params, model)
    info["plan_limit_violations"] = limit_report(outcome.plan, hand)
    return info, identifiable_estimates(outcome.result, hand) if estimates is None else estimates


def simulation_outputs(hand: Hand, config: SimulateConfig, *, scene: bool = True) -> list[str]:
    """Every file name a run of `config` on `hand` may write (partial results of a fault included)."""
    names = ["results.npz", "results.csv"]
    if config.controller not in ("computed-torque", "pd"):  # every law with an internal state
        names += ["estimates.csv", "estimates.png"]
    for digit in hand.digits:
        names += [f"errors_{digit}.png", f"angles_{digit}.png"]
    names.append("torques.png")
    if scene:
        names.append("scene.html")
    return names + ["summary.json", "results_partial.npz", "results_partial.csv"]


def estimate_output_bytes(hand: Hand, config: SimulateConfig) -> int:
    """A generous estimate of a run's output size, bytes (checked against the free space before the run).

    Text columns at 17 bytes a number, the ``.npz`` uncompressed, the scene at 40 bytes per joint
    and frame plus 2 MB of viewer, 150 kB a plot, twice that for the files replaced last.
    """
    options = config.simulation
    rows = options.duration * options.output_rate + 2
    states = 10 * hand.model.nbodies if config.controller == "adaptive" else 0
    numbers = rows * (1 + 5 * hand.nv + 2 * states)
    frames = min(options.duration * SCENE_FPS + 2, _max_frames())
    plots = 2 * len(hand.digits) + 2
    total = numbers * (8 + 17) + frames * hand.nv * 40 + 2e6 + plots * 150e3
    return int(2 * total)


def _max_frames() -> int:
    from .visualization import MAX_FRAMES

    return MAX_FRAMES


def scene_fps(duration: float) -> float:
    """The animation's frame rate for a run of `duration` s: :data:`SCENE_FPS`, lower for a run so long that
    the scene's frame limit would be reached (a finished simulation never fails on its scene)."""
    frames = _max_frames() - 2  # the first frame and the final pose are extra keys
    return SCENE_FPS if duration * SCENE_FPS <= frames else frames / duration


def start_plots(folder: RunFolder, result: SimulationResult, estimates, hand: Hand, *, scene: bool = True,
                workers: int = 1, helpers=None):
    """Start rendering the plots of a finished run into `folder` (what :func:`write_simulation` does first), so
    that they are under way while this process does something else (e.g. prints the run's table).

    Args:
        As for :func:`write_simulation`.

    Returns:
        The plots under way: a context manager (leaving it before ``wait()`` stops them) to give to
        :func:`write_simulation` (``plots=``).
    """
    if helpers:  # the plots, while this process writes the rest
        return helpers.start((result, folder.folder, estimates, limit_fields(hand)))
    from .plots import start_plot_all

    with_scene = scene and result.t.size > 1
    busy = (0.17 if with_scene else 0.0) + result.t.size * 1.2e-4  # s (bench_plots.py): scene, data (0.12 ms a row)
    return start_plot_all(result, folder.folder, estimates, hand=hand, workers=workers, here=True, busy=busy)


def write_simulation(folder: RunFolder, result: SimulationResult, info: dict[str, Any], estimates, hand: Hand, *,
                     scene: bool = True, workers: int = 1, helpers=None, plots=None) -> list[Path]:
    """Write every output file of a finished run into `folder` (each atomically, each recorded).

    The results (``results.npz``, ``results.csv``, ``estimates.csv`` at :data:`ESTIMATES_RATE` Hz with
    :data:`ESTIMATES_DIGITS` significant digits), the plots and the scene; `info`'s ``outputs`` then
    lists every file, ``summary.json`` and the record included. The caller writes ``summary.json``
    and marks the run complete in one step: ``folder.complete(summary_bytes(info))``.

    Args:
        workers: Processes writing the files, this one included (default 1). With 2 or more,
            forked helpers render plots (see ``workers`` of :func:`prosthand.plots.plot_all`: only
            where forking is safe; the files are the same either way) while this process writes the
            results and the scene, then its own share of the plots.
        helpers: A :class:`prosthand._workers.Standby` of :func:`plot_helpers` (forked before the
            simulation, matplotlib imported): it renders every plot while this process writes the rest
            (`workers` is then unused). ``None`` or an empty one: as `workers` says.
        plots: The plots already under way (:func:`start_plots` with the same arguments); ``None``:
            started here (`workers` and `helpers` as said).

    Returns:
        The paths written: the results, the plots, the scene.
    """
    with_scene = scene and result.t.size > 1
    if plots is None:
        plots = start_plots(folder, result, estimates, hand, scene=scene, workers=workers, helpers=helpers)
    with plots:
        written = [folder.record(result.save(folder.path("results.npz"))),
                   folder.record(result.to_csv(folder.path("results.csv")))]
        if result.state.size:
            written.append(folder.record(result.estimates_to_csv(folder.path("estimates.csv"), rate=ESTIMATES_RATE,
                                                                 digits=ESTIMATES_DIGITS)))
        if with_scene:
            from .visualization import export_scene

            fps = scene_fps(float(result.t[-1] - result.t[0]))
            scene_path = export_scene(hand, folder.path("scene.html"), trajectory=(result.t, result.q), fps=fps)
        written += folder.record_all(plots.wait())
    if with_scene:
        written.append(folder.record(scene_path))
    summary_path = folder.path("summary.json")
    info["outputs"] = [str(p) for p in [*written, summary_path, folder.folder / RECORD]]
    return written


def plot_helpers(workers: int = 2):
    """A helper forked now (where forking is safe, and `workers` >= 2; else none) that imports matplotlib and
    renders a first figure while this process loads the hand and simulates, then renders
    :func:`~prosthand.plots.plot_all`'s files for :func:`write_simulation` across `workers` processes
    (itself and one it forks then, warmed up already); if it fails, this process renders them all.

    It needs nothing of the run (the hand's limits come with the result): fork it as early as
    possible, e.g. before the hand is loaded (``prosthand simulate`` does), and pass it to
    :func:`simulate_to_folder` (``helpers=``). A :class:`prosthand._workers.Standby`: use it as a
    context manager, which kills and reaps the helper (and its own helper) on any exit. The
    environment variable ``PROSTHAND_PREFORK=0`` forks none (the plots are then rendered after the
    simulation, as :func:`write_simulation` without helpers: what ``benchmarks/bench_run_files.py``
    compares against)."""
    from ._workers import Standby

    wanted = workers >= 2 and os.environ.get("PROSTHAND_PREFORK", "1") != "0"
    return Standby(workers if wanted else 0, _plot_jobs, warm=_warm_plots)


def _plot_jobs(payload) -> tuple[list, list[float], list[Path]]:
    from .plots._limits import JointLimits
    from .plots._run import plot_all_jobs

    result, folder, estimates, limits = payload
    return plot_all_jobs(result, folder, estimates, limits=JointLimits(*limits))


def _warm_plots() -> None:
    from .plots._run import warm_up

    warm_up()


def summary_bytes(info: dict[str, Any]) -> bytes:
    """``summary.json``'s content: `info` as indented JSON."""
    return (json.dumps(info, indent=2, default=jsonable) + "\n").encode()


@dataclass(frozen=True)
class FolderRun:
    """A run written into an output folder.

    Attributes:
        outcome: The :class:`~prosthand.experiment.Outcome` (result, plan, plant, controller).
        info: The JSON summary written as ``summary.json``.
        estimates: The identifiable estimates ``(names, history, true)`` or ``None``.
        files: Every file written, ``summary.json`` then the record ``prosthand-run.json`` last.
    """

    outcome: Outcome
    info: dict[str, Any]
    estimates: Any
    files: list[Path]


def simulate_to_folder(hand: Hand, config: SimulateConfig = SimulateConfig(), out: str | Path = "prosthand-out", *,
                       progress: Callable[[float], None] | None = None, scene: bool = True,
                       report: Callable[[dict[str, Any], Any], None] | None = None, workers: int = 1,
                       helpers=None) -> FolderRun:
    """Run `config` on `hand` and write every output into the folder `out` (what ``prosthand simulate`` does).

    The run is assembled and checked first (:func:`~prosthand.experiment.assemble`: a bad name or
    value is refused before the folder is touched), then the folder is checked and the previous
    run set aside before the simulation starts (see
    :mod:`prosthand.run_folder`); on a simulation fault the results so far are written as
    ``results_partial.npz`` and ``.csv`` and the record says ``"failed"``.

    Args:
        hand, config: As for :func:`prosthand.experiment.run`.
        out: The output folder (created if missing).
        progress: Called with the simulated fraction in [0, 1].
        scene: Also write ``scene.html``.
        report: Called with ``(info, estimates)`` once the simulation is done, before the files
            are written (the command line prints its table there).
        workers: Processes writing the files (see :func:`write_simulation`; default 1, this process
            alone: a library does not fork its caller unasked; ``prosthand simulate`` uses 2). With 2
            or more, a helper is forked before the simulation (:func:`plot_helpers`) and renders the
            plots (with `workers` processes) while this process writes the other files.
        helpers: A :func:`plot_helpers` the caller forked earlier (e.g. before loading the hand, so that
            matplotlib's import overlaps that too) and closes; ``None``: as `workers` says.

    Raises:
        OutputError: The folder cannot be used (nothing in it changed then) or a file cannot be written.
        SimulationError: The run failed; the message names the partial results' files.
        ConfigError, InputError: Invalid configuration for this hand.
    """
    experiment = assemble(hand, config)  # every check that needs no simulation, before the folder is touched
    with RunFolder(out, simulation_outputs(hand, config, scene=scene), command="simulate", final="summary.json",
                   bytes_needed=estimate_output_bytes(hand, config), metadata={"config": config.to_dict()}) as folder, \
            (contextlib.nullcontext(helpers) if helpers is not None else plot_helpers(workers)) as helpers:
        try:
            outcome = experiment.run(progress)
        except SimulationError as exc:
            raise _save_partial(folder, exc) from None
        estimates = identifiable_estimates(outcome.result, hand)
        with start_plots(folder, outcome.result, estimates, hand, scene=scene, workers=workers,
                         helpers=helpers) as plots:  # under way while the summary is made and the table printed
            info, _ = describe(outcome, hand, config, estimates=estimates)
            if report is not None:
                report(info, estimates)
            write_simulation(folder, outcome.result, info, estimates, hand, scene=scene, plots=plots)
        folder.complete(summary_bytes(info))
    return FolderRun(outcome, info, estimates, folder.files)


def _save_partial(folder: RunFolder, exc: SimulationError) -> SimulationError:
    """Write a failed run's results so far, mark the run failed, and return the error to raise."""
    kept = folder.previous_text()
    partial = exc.partial
    if partial is None or not partial.t.size:
        folder.fail(str(exc).splitlines()[0])
        return SimulationError(f"{exc}{kept}", time=exc.time, joint=exc.joint, partial=partial)
    folder.record(partial.save(folder.path("results_partial.npz")))
    folder.record(partial.to_csv(folder.path("results_partial.csv")))
    folder.fail(str(exc).splitlines()[0])
    return SimulationError(f"{exc}; the results so far are in {folder.folder}/results_partial.npz and .csv{kept}",
                           time=exc.time, joint=exc.joint, partial=partial)

