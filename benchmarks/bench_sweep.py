"""Sweep throughput: trials per second on the process pool, the Dask path's overhead, and memory against N.

Four measurements, each printed as a table (and with ``--json`` as one JSON document on stdout):

1. **One trial, profiled** (in this process): the wall time of ``prosthand.experiment.assemble``
   (perturbed plant, plan, controller, checks), of ``Experiment.run`` (the simulation; inside it the
   reference table's sampling of the plan), and of the metrics, for the paper's 20 s scenario; then the
   same trial as a sweep worker runs it (:func:`prosthand.sweep.trial.run_trial` with its plan cache),
   so the saving of the cache shows. Median of 5.
2. **Throughput**: ``--trials`` (default 1000) trials of the default sweep (the paper's 20 s scenario,
   adaptive law, standard parameters, every body's mass and inertia times its own U(0.5, 2) factor) on
   the process pool with one worker per core: wall time of ``run_sweep`` (pool start-up, trials, the
   table, summary and plots), trials per second, and per core. Target: 1000 trials in <= 300 s on 2 cores.
3. **Dask overhead**: the same ``--overhead-trials`` (default 100) trials of about 0.2 s of one core each
   (the paper's scenario, ``--overhead-duration`` s simulated, default 20) on the pool and on a Dask scheduler with
   one single-threaded worker per core, both started here on localhost (``dask scheduler``, ``dask
   worker``; their start-up is reported apart, not counted). Overhead = Dask wall / pool wall - 1.
   Target: <= 15 %.
4. **Memory**: peak resident memory (``ru_maxrss``) of the sweep's own process, and of its largest
   worker, for ``--memory-trials`` (default 1000 and 4000) of the cheapest trial (0.05 s simulated),
   each in a fresh process. Rows stream to part files, so the sweep's process should not grow with N.

Usage::

    python benchmarks/bench_sweep.py [--json] [--quick] [--trials N] [--skip-dask]

``--quick`` is a smoke run (a few short trials everywhere). The JSON: ``{"machine", "profile",
"throughput", "dask_overhead", "memory", "targets"}``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, machine_text, table, verdict  # noqa: E402



def profile_trial(duration: float, repeats: int) -> dict:
    """Where one trial's time goes (s, medians)."""
    from prosthand import load_hand
    from prosthand.experiment import assemble
    from prosthand.outputs import summary
    from prosthand.sweep import SweepSpec
    from prosthand.sweep.trial import run_trial

    hand = load_hand()
    spec = SweepSpec.from_dict({"base": {"simulation": {"duration": duration}},
                                "mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0}}},
                               trials=repeats)
    parts: dict[str, list[float]] = {"assemble": [], "run": [], "simulation_inside_run": [], "metrics": [],
                                     "trial_as_worker": []}
    plans: dict = {}
    for i in range(repeats):
        config = spec.trial(hand, i).config
        t0 = time.perf_counter()
        experiment = assemble(hand, config)
        t1 = time.perf_counter()
        result = experiment.run().result
        t2 = time.perf_counter()
        summary(result, experiment.scenario, config.controller, config.params)
        t3 = time.perf_counter()
        parts["assemble"].append(t1 - t0)
        parts["run"].append(t2 - t1)
        parts["simulation_inside_run"].append(result.metadata["wall_time_s"])
        parts["metrics"].append(t3 - t2)
        run_trial(hand, spec, i, plans=plans)  # warms the plan cache on the first
        t4 = time.perf_counter()
        run_trial(hand, spec, i, plans=plans)
        parts["trial_as_worker"].append(time.perf_counter() - t4)
    out = {k: float(np.median(v)) for k, v in parts.items()}
    out["plain_trial"] = out["assemble"] + out["run"] + out["metrics"]
    out["outside_integrator"] = out["plain_trial"] - out["simulation_inside_run"]
    out["duration_s"] = duration
    return out


def _sweep(spec_data: dict, trials: int, out: Path, **kw) -> tuple[float, dict]:
    from prosthand.sweep import SweepSpec, run_sweep

    spec = SweepSpec.from_dict(spec_data, trials=trials)
    started = time.perf_counter()
    outcome = run_sweep(spec, out, **kw)
    return time.perf_counter() - started, outcome.summary


def throughput(trials: int, duration: float, workdir: Path) -> dict:
    data = {"base": {"simulation": {"duration": duration}},
            "mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0}}}
    load0 = os.getloadavg()
    wall, summary = _sweep(data, trials, workdir / "throughput")
    cores = summary["workers"]
    return {"trials": trials, "duration_s": duration, "workers": cores, "wall_s": wall,
            "trials_per_s": trials / wall, "trials_per_s_per_core": trials / wall / cores,
            "completed": summary["completed"], "failed": summary["failed"],
            "worst_deg": summary["worst_deg"], "load_before": list(load0), "load_after": list(os.getloadavg())}


def dask_overhead(trials: int, duration: float, workers: int, workdir: Path) -> dict:
    data = {"base": {"simulation": {"duration": duration}},
            "mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0}}}
    pool_wall, pool = _sweep(data, trials, workdir / "pool", workers=workers, plots=False)
    from prosthand.sweep.dask_engine import local_cluster

    started = time.perf_counter()
    with local_cluster(workers) as (address, _):
        startup = time.perf_counter() - started
        dask_wall, dask = _sweep(data, trials, workdir / "dask", scheduler=address, plots=False)
    trial_cost = pool["wall_time_s"] * workers / trials
    return {"trials": trials, "duration_s": duration, "workers": workers, "pool_wall_s": pool_wall,
            "dask_wall_s": dask_wall, "dask_cluster_startup_s": startup, "overhead": dask_wall / pool_wall - 1,
            "trial_cost_s": trial_cost, "same_worst_deg": pool["worst_deg"] == dask["worst_deg"]}


_MEMORY_RUN = textwrap.dedent("""
    import json, resource, sys, time
    from prosthand.sweep import SweepSpec, run_sweep
    spec = SweepSpec.from_dict(json.loads(sys.argv[1]), trials=int(sys.argv[2]))
    started = time.perf_counter()
    run_sweep(spec, sys.argv[3], workers=int(sys.argv[4]), plots=sys.argv[5] == "1")
    print(json.dumps({"self_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                      "children_kb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss,
                      "wall_s": time.perf_counter() - started}))
""")


def memory(counts: list[int], workers: int, workdir: Path) -> list[dict]:
    data = {"base": {"simulation": {"duration": 0.05, "output_rate": 100.0}},
            "mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0}}}
    out = []
    for n in counts:
        proc = subprocess.run([sys.executable, "-c", _MEMORY_RUN, json.dumps(data), str(n), str(workdir / f"mem{n}"),
                               str(workers), "1"], capture_output=True, text=True, check=True)
        doc = json.loads(proc.stdout.strip().splitlines()[-1])
        out.append({"trials": n, "sweep_process_peak_MB": doc["self_kb"] / 1024,
                    "largest_worker_peak_MB": doc["children_kb"] / 1024, "wall_s": doc["wall_s"],
                    "table_MB": (workdir / f"mem{n}" / "trials.parquet").stat().st_size / 1e6})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quick", action="store_true", help="smoke run: a few short trials")
    parser.add_argument("--trials", type=int, default=None, help="throughput trials (default 1000)")
    parser.add_argument("--overhead-trials", type=int, default=None)
    parser.add_argument("--overhead-duration", type=float, default=20.0, help="s simulated (20: about 0.2 s a trial)")
    parser.add_argument("--memory-trials", type=int, nargs="+", default=None)
    parser.add_argument("--skip-dask", action="store_true")
    args = parser.parse_args()
    quick = args.quick
    cores = os.cpu_count() or 1
    trials = args.trials or (6 if quick else 1000)
    info = machine()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        workdir = Path(tmp)
        prof = profile_trial(1.2 if quick else 20.0, 2 if quick else 5)
        thr = throughput(trials, 1.2 if quick else 20.0, workdir)
        over = None if args.skip_dask else dask_overhead(args.overhead_trials or (6 if quick else 100),
                                                          1.2 if quick else args.overhead_duration, cores, workdir)
        mem = memory(args.memory_trials or ([10, 40] if quick else [1000, 4000]), cores, workdir)
    targets = [{"target": "1000 paper-scenario trials in <= 300 s (2 cores)",
                "value": f"{thr['wall_s'] * 1000 / thr['trials']:.0f} s for 1000",
                "pass": thr["wall_s"] * 1000 / thr["trials"] <= 300 and not quick}]
    if over:
        targets.append({"target": "Dask on localhost within 15 % of the pool", "value": f"{100 * over['overhead']:+.1f} %",
                        "pass": over["overhead"] <= 0.15})
    growth = mem[-1]["sweep_process_peak_MB"] / mem[0]["sweep_process_peak_MB"] - 1
    targets.append({"target": "memory flat in N (sweep process)", "value": f"{100 * growth:+.1f} % from "
                    f"{mem[0]['trials']} to {mem[-1]['trials']} trials", "pass": growth <= 0.1})
    text = [f"machine: {machine_text(info)}", "", "One trial (paper scenario, s, median):",
            table(["part", "s"], [[k, f"{v:.4f}"] for k, v in prof.items() if k != "duration_s"]), "",
            "Throughput (process pool):",
            table(["trials", "workers", "wall s", "trials/s", "per core", "failed", "load before -> after"],
                  [[thr["trials"], thr["workers"], f"{thr['wall_s']:.1f}", f"{thr['trials_per_s']:.2f}",
                    f"{thr['trials_per_s_per_core']:.2f}", thr["failed"],
                    f"{thr['load_before'][0]:.1f} -> {thr['load_after'][0]:.1f}"]])]
    if over:
        text += ["", "Dask on localhost against the pool:",
                 table(["trials", "trial cost s", "pool wall s", "dask wall s", "overhead", "cluster start s"],
                       [[over["trials"], f"{over['trial_cost_s']:.3f}", f"{over['pool_wall_s']:.1f}",
                         f"{over['dask_wall_s']:.1f}", f"{100 * over['overhead']:+.1f} %",
                         f"{over['dask_cluster_startup_s']:.1f}"]])]
    text += ["", "Memory (peak RSS):",
             table(["trials", "sweep process MB", "largest worker MB", "table MB", "wall s"],
                   [[m["trials"], f"{m['sweep_process_peak_MB']:.0f}", f"{m['largest_worker_peak_MB']:.0f}",
                     f"{m['table_MB']:.2f}", f"{m['wall_s']:.1f}"] for m in mem]), "",
             table(["target", "value", "verdict"], [[t["target"], t["value"], verdict(t["pass"])] for t in targets])]
    emit({"machine": info, "profile": prof, "throughput": thr, "dask_overhead": over, "memory": mem,
          "targets": targets}, "\n".join(text), args.json)


if __name__ == "__main__":
    main()
