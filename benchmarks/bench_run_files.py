"""A fresh ``prosthand simulate --out DIR --quiet``, end to end: start-up, simulation, files; the plot helper
forked at start-up, before the hand is loaded (the default), against plots rendered after the simulation
(``PROSTHAND_PREFORK=0``).

Each run is a new interpreter, as a user's: its files include matplotlib's import and first figure,
which ``bench_plots.py`` (matplotlib already imported) leaves out. Per run (wall clock,
``time.time``): the total, around the subprocess; the start-up, from the launch to the run's start
as its folder's record says (``prosthand-run.json``'s ``started_epoch``: interpreter, imports, hand,
checks; the simulation starts right after); the simulation, ``summary.json``'s ``wall_time_s``; and
the files = total - start-up - simulation (everything after the simulation: the summary, the
files, the interpreter's exit); and the CPU time of the whole process tree (``getrusage`` of the
reaped children: the helpers included). Forked helpers slow a simulation down on a machine with no
idle core: compare the totals too; on one with an idle core, the total drops by what the helper did
there.
The two variants alternate (A, B, A, B, ...) so that a changing machine load hits both alike;
``uptime``'s load averages are printed before and after. The target of issue 14, reported and not
asserted: files <= simulation + 1 s.

Usage::

    python benchmarks/bench_run_files.py [--json] [--quick] [--runs N] [--duration S]

``--json`` prints ``{"machine", "load_before", "load_after", "variants": [{"name", "total_s",
"startup_s", "simulation_s", "files_s", "cpu_s", "target_met", "runs": [[total, start-up, simulation, CPU],
...]}]}`` (medians over ``--runs``, default 5) on
stdout, the table on stderr; ``--quick``: one run of 1 s simulated per variant (a smoke run).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import emit, machine, machine_text, table, verdict

VARIANTS = {"helper forked at start-up (default)": "1", "plots after the simulation (PREFORK=0)": "0"}


def _median(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[len(ordered) // 2] if len(ordered) % 2 else 0.5 * sum(ordered[len(ordered) // 2 - 1:][:2])


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(folder: Path, prefork: str, duration: float | None) -> tuple[float, float, float, float]:
    """(total, start-up, simulation) wall times and the CPU time of one fresh ``prosthand simulate``, s."""
    command = [sys.executable, "-m", "prosthand", "simulate", "--out", str(folder), "--quiet"]
    if duration is not None:
        command += ["--duration", str(duration)]
    launched, cpu = time.time(), _cpu()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, env={**os.environ, "PROSTHAND_PREFORK": prefork})
    total = time.time() - launched
    started = float(json.loads((folder / "prosthand-run.json").read_text())["started_epoch"])
    simulation = float(json.loads((folder / "summary.json").read_text())["wall_time_s"])
    return total, started - launched, simulation, _cpu() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON on stdout (the table on stderr)")
    parser.add_argument("--runs", type=int, default=5, help="runs per variant (median; default 5)")
    parser.add_argument("--duration", type=float, default=None, help="simulated time, s (default: the paper's 20)")
    parser.add_argument("--quick", action="store_true", help="a smoke run: 1 s simulated, one run per variant")
    args = parser.parse_args()
    runs = 1 if args.quick else max(1, args.runs)
    duration = 1.0 if args.quick else args.duration
    load_before = _load()
    measured: dict[str, list[tuple[float, float, float, float]]] = {name: [] for name in VARIANTS}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs):
            for name, prefork in VARIANTS.items():
                measured[name].append(_run(Path(tmp) / f"{prefork}_{k}", prefork, duration))
    variants = []
    for name, rows in measured.items():
        total, startup, simulation, cpu = (_median([row[i] for row in rows]) for i in range(4))
        files = _median([t - u - s for t, u, s, _ in rows])
        variants.append({"name": name, "total_s": total, "startup_s": startup, "simulation_s": simulation,
                         "files_s": files, "cpu_s": cpu, "target_met": files <= simulation + 1.0,
                         "runs": [list(row) for row in rows]})
    document = {"machine": machine(), "load_before": load_before, "load_after": _load(), "variants": variants}
    text = "\n\n".join([
        machine_text(document["machine"]),
        f"load average (1, 5, 15 min): {load_before} before, {document['load_after']} after; medians of {runs} "
        f"runs per variant, alternated",
        table(["variant", "total s", "start-up s", "simulation s", "files s", "CPU s", "files <= simulation + 1 s"],
              [[v["name"], f"{v['total_s']:.3f}", f"{v['startup_s']:.3f}", f"{v['simulation_s']:.3f}",
                f"{v['files_s']:.3f}", f"{v['cpu_s']:.3f}", verdict(v["target_met"])] for v in variants])])
    emit(document, text, args.json)


if __name__ == "__main__":
    main()
