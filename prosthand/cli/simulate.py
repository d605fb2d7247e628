"""``prosthand simulate``: the paper's adaptive controller on a hand whose masses it does not know.

With no arguments it runs the paper's scenario (Table 1 plan, 20 s, pi_hat(0) = 0)
on the embedded hand, prints a table per joint and the identifiable parameter
combinations estimated against true, and writes into ``--out`` (default
``./prosthand-out``): ``results.npz`` and ``results.csv`` (time histories: q, its
desired value, q_dot, its desired value, the error and the torque per joint),
``estimates.csv``, ``summary.json`` (the metrics, and the configuration, versions,
seed and commit that identify the run, as the CSV headers do), PNG plots (errors and
angles per digit with the joint limits, torques with the effort limits, estimates)
and ``scene.html`` (the motion, in a browser).

The folder's record, ``prosthand-run.json``, lists the files of the run with their
hashes and says ``"status": "complete"`` once every file is written. A run replaces
only files an earlier prosthand run wrote there (unchanged since), refuses a folder
with other files of those names or one that another run is writing, and keeps the
previous run in ``prosthand-previous-run/`` until it has finished.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

from ..config import CONTROLLERS, MODELS, PARAMS, load_config
from ..fingertips import PLAN_KINDS
from ..experiment import run
from ..model import load_hand
from ..outputs import describe, plot_helpers, simulate_to_folder
from .._files import output_path
from . import add_output_options, check_stop, natural_number, positive_number

FILE_WORKERS = 2  # plot processes: a helper forked at start-up (where safe) and one it forks for the files


def mass_scale(text: str) -> float | dict[str, float]:
    """An argparse type: ``X`` (every body) or ``NAME=X[,NAME=X...]`` (digits or bodies, checked against
    the hand when the run starts), each X a positive decimal number (:func:`positive_number`)."""
    if "=" not in text:
        return positive_number(text)
    scales: dict[str, float] = {}
    for entry in text.split(","):
        name, _, value = entry.partition("=")
        if not name or not value:
            raise argparse.ArgumentTypeError(f"expected X or NAME=X[,NAME=X...] (a digit or body of the hand), "
                                             f"got '{text}'")
        if name in scales:
            raise argparse.ArgumentTypeError(f"'{name}' is given twice in '{text}'")
        try:
            scales[name] = positive_number(value)
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{name}: {exc}") from None
    return scales


def add_parser(sub) -> None:
    from . import add_urdf_options

    p = sub.add_parser("simulate", help="run the adaptive controller on the paper's scenario",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_urdf_options(p)
    p.add_argument("--controller", choices=CONTROLLERS, default=None, help="control law (default: adaptive)")
    p.add_argument("--params", choices=PARAMS, default=None,
                   help="adaptive law's parameters: Pinocchio's 10 per body, or the closed-form base set")
    p.add_argument("--duration", type=positive_number, default=None, metavar="S", help="simulated time, s (default 20)")
    p.add_argument("--output-rate", type=positive_number, default=None, metavar="HZ",
                   help="rate of the results' uniform time grid, Hz (default 50: five samples per closed-loop time "
                        "constant; 500 makes the files ten times larger; the peak torque is over every step either "
                        "way)")
    p.add_argument("--config", metavar="FILE.toml", default=None, help="gains, plan, perturbations (see prosthand.config)")
    p.add_argument("--plan", choices=PLAN_KINDS, default=None, dest="plan_kind",
                   help="the plan: paper (Table 1, the paper's hand), fingertip (fingertip cubics by numerical IK, "
                        "any hand with fingertip frames) or joint-cubic (default: paper on the paper's hand, else "
                        "joint-cubic); replaces the configuration's [plan] kind")
    p.add_argument("--model", choices=MODELS, default=None,
                   help="computed torque's model: nominal, the URDF as given (default), or true, the perturbed "
                        "plant's")
    p.add_argument("--mass-scale", type=mass_scale, action="append", default=None, metavar="X|NAME=X,...",
                   help="scale every true mass and inertia by X, or those of digits and bodies (little=3,"
                        "little_distal=0.5; repeatable); replaces the configuration's (the controller is not told)")
    p.add_argument("--seed", type=natural_number, default=None, help="seed of the measurement noise")
    add_output_options(p, "prosthand-out")
    p.set_defaults(func=run_command)


class _Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.started = time.perf_counter()

    def __call__(self, fraction: float) -> None:
        check_stop()  # a safe point about a hundred times per run
        if self.enabled:
            bar = "#" * int(30 * fraction)
            sys.stderr.write(f"\rsimulating [{bar:<30}] {100 * fraction:5.1f} %  {time.perf_counter() - self.started:5.1f} s")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def print_table(info: dict, estimates) -> None:
    print(f"{info['scenario']} scenario, {info['controller']} control"
          + (f" ({info['params']} parameters)" if info["params"] else "")
          + (f" ({info['model']} model)" if info.get("model") else "")
          + f": {info['duration_s']:.3g} s simulated in {info['wall_time_s']:.2f} s wall, {info['steps']} steps")
    wj = max(14, *(len(j["name"]) + 2 for j in info["joints"]))
    wd = max(8, *(len(j["digit"]) + 2 for j in info["joints"]))
    print(f"\n{'joint':<{wj}}{'digit':<{wd}}{'max|e| after 1 s':>18}{'|e| < 1 deg from':>18}{'RMS e':>11}"
          f"{'peak |tau|':>13}")
    for j in info["joints"]:
        settle = "never" if j["settle_time_s"] is None else f"{j['settle_time_s']:.3f} s"
        late = j["max_abs_err_after_1s_deg"]
        late_text = f"{late:>14.4f} deg" if late is not None else f"{'(run < 1 s)':>18}"
        print(f"{j['name']:<{wj}}{j['digit']:<{wd}}{late_text}{settle:>18}"
              f"{j['rms_err_deg']:>7.3f} deg{j['peak_torque_Nm']:>9.4f} N m")
    verdict = {True: "yes", False: "NO", None: "- (the run is shorter than 1 s)"}[info["all_below_1deg_after_1s"]]
    print(f"\nevery joint below 1 deg after 1 s: {verdict}")
    if info.get("plan_limit_violations"):
        print("the plan leaves the joint limits (reported, not clamped; the plant has no joint stops):")
        for v in info["plan_limit_violations"]:
            print(f"  {v['text']}")
    if estimates is not None:
        names, history, true = estimates
        print("\nidentifiable parameters (closed-form base set), final estimate against true:")
        print(f"{'parameter':<18}{'true':>13}{'estimate':>13}{'ratio':>9}")
        for name, t, e in zip(names, true, history[-1]):
            if abs(t) <= 1e-15 and abs(e) <= 1e-15:
                continue  # a combination that is zero and stays zero (e.g. MY on an on-axis hand, PD)
            ratio = f"{e / t:9.3f}" if abs(t) > 1e-15 else f"{'-':>9}"
            print(f"{name:<18}{t:>13.4e}{e:>13.4e}{ratio}")


def run_command(args: argparse.Namespace) -> int:
    config = load_config(args.config).with_options(controller=args.controller, model=args.model,
                                                   params=args.params, duration=args.duration, seed=args.seed,
                                                   output_rate=args.output_rate, mass_scale=args.mass_scale,
                                                   plan_kind=args.plan_kind)
    out = None if args.no_files else output_path(args.out, "--out")
    # The plot helper is forked first: matplotlib's import (~0.6 s) overlaps the hand's loading and the simulation.
    with contextlib.nullcontext() if out is None else plot_helpers(FILE_WORKERS) as helpers:
        return _run(args, config, out, helpers)


def _run(args: argparse.Namespace, config, out: Path | None, helpers) -> int:
    hand = load_hand(args.urdf, lenient_inertia=args.lenient_inertia)
    progress = _Progress(not (args.quiet or args.json))

    def report(info: dict, estimates) -> None:
        check_stop()  # between the simulation and the files
        progress.close()
        if not args.json:
            print_table(info, estimates)
            sys.stdout.flush()

    try:
        if out is None:
            outcome = run(hand, config, progress=progress)
            info, estimates = describe(outcome, hand, config)
            report(info, estimates)
        else:
            info = simulate_to_folder(hand, config, out, progress=progress, report=report,
                                      workers=FILE_WORKERS, helpers=helpers).info
    finally:
        progress.close()
    if args.json:
        print(json.dumps(info, indent=2))
    elif out is not None:
        names = ", ".join(Path(p).name for p in info["outputs"])
        print(f"\nwrote {len(info['outputs'])} files into {out}/: {names}")
    return 0
