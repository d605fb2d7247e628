"""``prosthand sweep``: many closed-loop runs over the unknown (masses, inertias, centres of mass, gains, ...).

Without ``--config`` it runs the paper's scenario (adaptive law, standard parameters) with every
body's mass and inertia scaled by its own factor from U(0.5, 2). A sweep file (TOML; every key
optional, unknown keys refused) says what varies and with which distribution, over a base
``prosthand simulate`` configuration (see ``prosthand.sweep.spec``). Trials run on a local process
pool (``--workers``, default: every core) or on a running Dask cluster (``--scheduler ADDRESS``).

Writes into ``--out`` (default ``./prosthand-sweep``): ``trials.parquet`` (one row per trial: id,
seed, status and reason, every sampled factor, per-joint max error after 1 s, settle time and peak
torque, worst joint, steps, wall time; the package versions in the file's metadata),
``summary.json``, ``sweep_worst.png``, ``sweep_factors.png``, ``sweep_failures.png`` and the record
``prosthand-sweep.json``. Rows are written as trials finish: after a kill, ``--resume`` (with the
same arguments) runs only the missing trials; it also starts a sweep in an empty folder.

``prosthand sweep --rerun DIR TRIAL_ID --out run/`` re-runs one trial of the sweep in DIR alone and
writes its full ``prosthand simulate`` outputs into run/.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from ..errors import ConfigError
from . import add_output_options, add_urdf_options, check_stop


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="robustness sweep: many runs over unknown masses, inertias, gains, ...",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_urdf_options(p)
    p.add_argument("--trials", default=None, metavar="N", help="number of trials (default: the file's, else 1000)")
    p.add_argument("--config", default=None, metavar="SWEEP.toml", help="what varies (see prosthand.sweep.spec)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default ./prosthand-sweep; with --rerun, the trial's simulate folder)")
    p.add_argument("--workers", default=None, metavar="K", help="local worker processes (default: the cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (its workers run the trials)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out: run only the missing trials")
    p.add_argument("--seed", default=None, metavar="S", help="the sweep's seed (default: the file's, else 0)")
    p.add_argument("--rerun", nargs=2, default=None, metavar=("DIR", "TRIAL_ID"),
                   help="re-run trial TRIAL_ID of the sweep in DIR alone, writing its simulate outputs into --out")
    add_output_options(p)
    p.set_defaults(func=run_command)


def _integer(option: str, text: str | None, low: int) -> int | None:
    """`text` as an integer >= `low` (None stays None), else a one-line ConfigError naming the option and value."""
    if text is None:
        return None
    stripped = text.strip()
    if not (stripped.lstrip("+-").isdigit() and stripped.isascii()) or int(stripped) < low:
        raise ConfigError(option, f"expected an integer >= {low}, got '{text}'", text)
    return int(stripped)


class _Progress:
    """One line on stderr (a terminal only): trials done of all, failures, retries, elapsed, ETA."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.started = time.perf_counter()
        self.first: int | None = None

    def __call__(self, done: int, failed: int, total: int, retries: int) -> None:
        check_stop()  # a safe point after every chunk
        if not self.enabled:
            return
        if self.first is None:
            self.first = done - 1
        elapsed = time.perf_counter() - self.started
        rate = (done - self.first) / elapsed if elapsed > 0 else 0.0
        eta = f"{(total - done) / rate:5.0f} s" if rate > 0 else "    ?"
        bar = "#" * int(24 * done / total)
        sys.stderr.write(f"\rsweep [{bar:<24}] {done}/{total} trials, {failed} failed"
                         + (f", {retries} retries" if retries else "") + f", {elapsed:.0f} s, ETA {eta}  ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 100 + "\r")
            sys.stderr.flush()


def print_summary(summary: dict, folder) -> None:
    rate = summary.get("trials_per_s")
    print(f"{summary['trials']} trials ({summary['engine']} engine, {summary['workers']} workers): "
          f"{summary['completed']} completed, {summary['failed']} failed"
          + (f"; {rate:.2f} trials/s" if rate else ""))
    print(f"every joint below {summary['bound_deg']:g} deg after 1 s in {100 * summary['fraction_all_below_1deg']:.1f} % "
          "of the trials")
    if summary["worst_deg"] is not None:
        print(f"worst error {summary['worst_deg']:.4g} deg, 95th percentile {summary['p95_worst_deg']:.4g} deg, "
              f"median {summary['median_worst_deg']:.4g} deg")
    answer = summary.get("robust_range")
    if answer:
        if answer["all_below"]:
            print(f"every trial kept the bound, with factors up to x{answer['factor']:.3g} (and 1/{answer['factor']:.3g})")
        else:
            print(f"every trial with all factors within (1/{answer['factor']:.3g}, {answer['factor']:.3g}) kept the bound "
                  f"({answer['trials_inside']} trials); trial {answer['first_above_trial']} at that spread did not")
    print(f"wrote trials.parquet, summary.json and the plots into {folder}/")


def run_command(args: argparse.Namespace) -> int:
    if args.rerun is not None:
        return _rerun(args)
    from ..sweep.runner import run_sweep
    from ..sweep.spec import load_sweep

    trials = _integer("--trials", args.trials, 1)
    seed = _integer("--seed", args.seed, 0)
    workers = _integer("--workers", args.workers, 1)
    spec = load_sweep(args.config, trials=trials, seed=seed)
    progress = _Progress(not (args.quiet or args.json))
    try:
        outcome = run_sweep(spec, args.out or "prosthand-sweep", urdf=args.urdf, lenient_inertia=args.lenient_inertia,
                            workers=workers, scheduler=args.scheduler, resume=args.resume, progress=progress)
    finally:
        progress.close()
    if args.json:
        print(json.dumps(outcome.summary, indent=2))
    else:
        print_summary(outcome.summary, outcome.folder)
    return 0


def _rerun(args: argparse.Namespace) -> int:
    from ..sweep.runner import rerun_trial
    from .simulate import print_table

    folder, text = args.rerun
    trial = _integer("--rerun TRIAL_ID", text, 0)
    for option in ("trials", "config", "workers", "scheduler", "seed"):
        if getattr(args, option) is not None:
            raise ConfigError(f"--{option}", "does not apply to --rerun (the trial is rebuilt from the sweep's record)")
    if args.resume or args.urdf:
        raise ConfigError("--resume" if args.resume else "--urdf", "does not apply to --rerun")
    if args.out is None:
        raise ConfigError("--out", "--rerun needs the folder to write the trial's simulate outputs into (--out DIR)")
    run = rerun_trial(folder, trial, args.out)
    if args.json:
        print(json.dumps(run.info, indent=2))
    else:
        print_table(run.info, run.estimates)
        print(f"\nwrote trial {trial} of {folder} into {args.out}/")
    return 0
