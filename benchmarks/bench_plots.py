"""The cost of a run's files against its simulation: plots (serial and with a forked helper), data, scene.

What ``prosthand simulate`` writes after its simulation (``prosthand.outputs.write_simulation``):
first the whole of it, into a fresh output folder, with ``workers=2`` as ``prosthand simulate``
runs it (plots rendered in a forked helper while this process writes the data and the scene) and
with ``workers=1``; then piece by piece on the same result: ``plot_all`` (the 12 PNGs of the
paper's scenario, with the hand's limits) with ``workers=1`` and ``workers=2``, ``results.npz``,
``results.csv``, ``estimates.csv`` (as simulate writes it: 10 Hz, 7 digits) and ``scene.html``; and
each kind of figure alone (build, then render to PNG bytes; CPU time of this process; errors and
angles also drawn again on the previous digit's figure, as plot_all draws all but its first of each),
and plot_all's jobs one after the other (CPU). Every number is the median of ``--repeats`` runs (wall
time, ``time.perf_counter``, unless CPU is said). The target, reported and not
asserted: all files (``write_simulation`` with ``workers=2``) within the simulation's own wall time
plus one second. matplotlib is imported before anything is timed here: a fresh ``prosthand simulate``
also pays its import and first figure (in a helper forked before the simulation, where it can),
which ``bench_run_files.py`` measures end to end.

Usage::

    python benchmarks/bench_plots.py [--json] [--quick] [--result results.npz] [--repeats N]

``--result`` times the files of a saved run (e.g. ``prosthand simulate --out DIR`` then
``DIR/results.npz``; its recorded simulation wall time is used); by default the paper's scenario
is simulated first (``--quick``: 1 s of it, one repeat). ``--json`` prints
``{"machine", "simulation_wall_s", "files": [{"name", "wall_s", "bytes"}], "files_total_s",
"target_s", "figures": [{"name", "build_cpu_s", "render_cpu_s"}], "jobs_cpu_s"}`` on stdout (``jobs_cpu_s``: CPU
time of plot_all's jobs run one after the other in this process), the tables on stderr.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _common import emit, machine, machine_text, median_of, table, verdict
from prosthand import load_hand
from prosthand.config import SimulateConfig
from prosthand.experiment import identifiable_estimates, run
from prosthand.outputs import (ESTIMATES_DIGITS, ESTIMATES_RATE, estimate_output_bytes, scene_fps,
                                simulation_outputs, summary, summary_bytes, write_simulation)
from prosthand.run_folder import RunFolder
from prosthand.plots import plot_all, plot_angles, plot_errors, plot_estimates, plot_torques
from prosthand.plots._figure import FigureReuse, render_figure
from prosthand.plots._run import plot_all_jobs
from prosthand.simulation import SimulationResult
from prosthand.visualization import export_scene


def _timed(call, repeats: int) -> float:
    def once() -> float:
        started = time.perf_counter()
        call()
        return time.perf_counter() - started

    return median_of(repeats, once)[0]


def _size(paths) -> int:
    return sum(Path(p).stat().st_size for p in (paths if isinstance(paths, list) else [paths]))


def _write_run(result: SimulationResult, hand, folder: Path, estimates, workers: int) -> list[Path]:
    """Every file of ``prosthand simulate`` for `result` into the new folder `folder`, as simulate writes them."""
    config = SimulateConfig()
    info = summary(result, "paper", "adaptive", "standard")
    with RunFolder(folder, simulation_outputs(hand, config), command="simulate", final="summary.json",
                   bytes_needed=estimate_output_bytes(hand, config)) as run_folder:
        write_simulation(run_folder, result, info, estimates, hand, workers=workers)
        run_folder.complete(summary_bytes(info))
    return [p for p in folder.iterdir() if p.is_file()]


def time_files(result: SimulationResult, hand, folder: Path, repeats: int) -> list[dict]:
    """Wall time (median) and size of each output of `result` written into `folder`."""
    estimates = identifiable_estimates(result, hand)
    fps = scene_fps(float(result.t[-1] - result.t[0]))
    runs = iter(range(10 ** 6))
    writers = {
        "write_simulation, workers=2 (all files)": lambda: _write_run(result, hand, folder / f"run{next(runs)}",
                                                                      estimates, 2),
        "write_simulation, workers=1": lambda: _write_run(result, hand, folder / f"run{next(runs)}", estimates, 1),
        "plot_all, workers=2 (12 PNGs)": lambda: plot_all(result, folder, estimates, hand=hand, workers=2),
        "plot_all, workers=1": lambda: plot_all(result, folder, estimates, hand=hand, workers=1),
        "results.npz": lambda: result.save(folder / "results.npz"),
        "results.csv": lambda: result.to_csv(folder / "results.csv"),
        "estimates.csv": lambda: result.estimates_to_csv(folder / "estimates.csv", rate=ESTIMATES_RATE,
                                                         digits=ESTIMATES_DIGITS),
        "scene.html": lambda: export_scene(hand, folder / "scene.html", trajectory=(result.t, result.q), fps=fps),
    }
    rows = []
    for name, write in writers.items():
        rows.append({"name": name, "wall_s": _timed(write, repeats), "bytes": _size(write())})
    return rows


def time_figures(result: SimulationResult, hand, repeats: int) -> list[dict]:
    """CPU time to build each kind of figure and to render it to PNG bytes (medians): a new figure, and
    (errors, angles) one drawn again as plot_all draws its figures of one digit after the first
    (``FigureReuse``: the previous digit's figure cleared and drawn on)."""
    estimates = identifiable_estimates(result, hand)
    digits = list(result.digits)
    digit = digits[-1]
    builders = {f"errors ({digit})": lambda: plot_errors(result, digit),
                f"angles ({digit})": lambda: plot_angles(result, digit, hand=hand),
                "torques (every digit)": lambda: plot_torques(result, hand=hand)}
    if estimates is not None:
        builders["estimates (every digit)"] = lambda: plot_estimates(result, estimates)
    rows = [_figure_row(name, build, repeats) for name, build in builders.items()]
    plots = {"errors": lambda d: plot_errors(result, d), "angles": lambda d: plot_angles(result, d, hand=hand)}
    for kind, plot in plots.items():
        reuse = FigureReuse()
        before = reuse.draw(lambda: plot(digits[0]))
        render_figure(before, "png")
        reuse.keep(before)  # the figure of the digit before, saved: drawn again below
        rows.append(_figure_row(f"{kind} ({digit}), drawn again",
                                lambda plot=plot, reuse=reuse: reuse.draw(lambda: plot(digit)), repeats,
                                after=reuse.keep))
    return rows


def _figure_row(name: str, build, repeats: int, after=lambda figure: None) -> dict:
    builds, renders = [], []
    for _ in range(repeats):
        started = time.process_time()
        figure = build()
        built = time.process_time()
        render_figure(figure, "png")  # as save_figure renders it
        builds.append(built - started)
        renders.append(time.process_time() - built)
        after(figure)
    return {"name": name, "build_cpu_s": sorted(builds)[len(builds) // 2],
            "render_cpu_s": sorted(renders)[len(renders) // 2]}


def time_all_jobs(result: SimulationResult, hand, folder: Path, repeats: int) -> float:
    """CPU time of plot_all's jobs (the 12 PNGs, written) run one after the other in this process (median)."""
    estimates = identifiable_estimates(result, hand)

    def once() -> float:
        jobs, _, _ = plot_all_jobs(result, folder, estimates, hand=hand)
        started = time.process_time()
        for job in jobs:
            job()
        return time.process_time() - started

    return median_of(repeats, once)[0]


def render(info: dict, document: dict) -> str:
    files = [[r["name"], f"{r['wall_s']:.3f}", f"{r['bytes'] / 1e3:.0f}"] for r in document["files"]]
    figures = [[r["name"], f"{1e3 * r['build_cpu_s']:.0f}", f"{1e3 * r['render_cpu_s']:.0f}"]
               for r in document["figures"]]
    total, target = document["files_total_s"], document["target_s"]
    return "\n\n".join([
        machine_text(info),
        f"simulation wall time: {document['simulation_wall_s']:.3f} s",
        table(["file", "wall s", "kB"], files),
        f"all files (write_simulation with workers=2, as prosthand simulate): {total:.3f} s; target <= simulation + 1 s = "
        f"{target:.3f} s: {verdict(total <= target)}",
        table(["figure", "build, ms CPU", "render to PNG, ms CPU"], figures),
        f"plot_all's jobs (the PNGs) one after the other in this process: {document['jobs_cpu_s']:.3f} s CPU"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON on stdout (the tables on stderr)")
    parser.add_argument("--quick", action="store_true", help="a smoke run: 1 s simulated, one repeat")
    parser.add_argument("--result", default=None, metavar="NPZ", help="time the files of this saved run")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats per item (median; default 3)")
    args = parser.parse_args()
    repeats = 1 if args.quick else max(1, args.repeats)
    hand = load_hand()
    if args.result is not None:
        result = SimulationResult.load(args.result)
    else:
        config = SimulateConfig().with_options(duration=1.0 if args.quick else None)
        result = run(hand, config).result
    with tempfile.TemporaryDirectory() as folder:
        files = time_files(result, hand, Path(folder), repeats)
        jobs_cpu = time_all_jobs(result, hand, Path(folder), repeats)
    simulation = float(result.metadata["wall_time_s"])
    document = {"machine": machine(), "simulation_wall_s": simulation, "files": files,
                "files_total_s": files[0]["wall_s"], "target_s": simulation + 1.0,
                "figures": time_figures(result, hand, repeats), "jobs_cpu_s": jobs_cpu}
    emit(document, render(document["machine"], document), args.json)


if __name__ == "__main__":
    main()
