"""``prosthand simulate``: the paper's adaptive controller on a hand whose masses it does not know.

With no arguments it runs the paper's scenario (Table 1 plan, 20 s, pi_hat(0) = 0)
on the embedded hand, prints a table per joint and the identifiable parameter
combinations estimated against true, and writes into ``--out`` (default
``./prosthand-out``): ``results.npz`` and ``results.csv`` (time histories),
``estimates.csv``, ``summary.json``, PNG plots (errors and angles per digit,
torques, estimates) and ``scene.html`` (the motion, in a browser).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from ..config import CONTROLLERS, PARAMS, load_config
from ..errors import OutputError, SimulationError
from ..experiment import identifiable_estimates, run
from ..model import load_hand
from .._files import ensure_folder, write_atomic
from ..simulation import ERROR_BOUND_DEG, SimulationResult


def add_parser(sub) -> None:
    from . import add_urdf_options

    p = sub.add_parser("simulate", help="run the adaptive controller on the paper's scenario",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_urdf_options(p)
    p.add_argument("--controller", choices=CONTROLLERS, default=None, help="control law (default: adaptive)")
    p.add_argument("--params", choices=PARAMS, default=None,
                   help="adaptive law's parameters: Pinocchio's 10 per body, or the closed-form base set")
    p.add_argument("--duration", type=_positive_float, default=None, metavar="S", help="simulated time, s (default 20)")
    p.add_argument("--config", metavar="FILE.toml", default=None, help="gains, plan, perturbations (see prosthand.config)")
    p.add_argument("--mass-scale", type=_positive_float, default=None, metavar="X",
                   help="scale every true mass and inertia by X (the controller is not told)")
    p.add_argument("--seed", type=int, default=None, help="seed of the measurement noise")
    p.add_argument("--out", default="prosthand-out", metavar="DIR", help="output folder (default ./prosthand-out)")
    p.add_argument("--no-files", action="store_true", help="write nothing, print only")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_command)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


class _Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.started = time.perf_counter()

    def __call__(self, fraction: float) -> None:
        if self.enabled:
            bar = "#" * int(30 * fraction)
            sys.stderr.write(f"\rsimulating [{bar:<30}] {100 * fraction:5.1f} %  {time.perf_counter() - self.started:5.1f} s")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def summary(result: SimulationResult, scenario: str, controller: str, params: str | None) -> dict:
    """The JSON summary of a run (the shape other tools read)."""
    metrics = result.metrics()
    return {"scenario": scenario, "controller": controller, "params": params,
            "duration_s": float(result.t[-1] - result.t[0]), "wall_time_s": result.metadata["wall_time_s"],
            "steps": result.metadata["steps"],
            "joints": [{"name": m.name, "digit": m.digit, "max_abs_err_after_1s_deg": m.max_abs_err_after_1s_deg,
                        "settle_time_s": m.settle_time_s, "rms_err_deg": m.rms_err_deg,
                        "peak_torque_Nm": m.peak_torque_Nm} for m in metrics],
            "all_below_1deg_after_1s": result.all_below(bound_deg=ERROR_BOUND_DEG),
            "integrator": result.metadata.get("integrator"), "rejected_steps": result.metadata.get("rejected_steps")}


def limit_report(plan, hand) -> list[dict]:
    """The plan's joint-limit violations (reported, never clamped), as JSON-able rows (rad, or m for a
    prismatic joint; s)."""
    return [{"joint": v.joint, "bound": v.bound, "limit": v.limit, "t_start": v.t_start, "t_end": v.t_end,
             "worst_excess": v.worst_excess, "text": str(v)} for v in plan.limit_report(hand)]


def print_table(info: dict, estimates) -> None:
    print(f"{info['scenario']} scenario, {info['controller']} control"
          + (f" ({info['params']} parameters)" if info["params"] else "")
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


OUTPUT_PATTERNS = ("results.npz", "results.csv", "results_partial.npz", "results_partial.csv", "estimates.csv",
                   "estimates.png", "torques.png", "errors_*.png", "angles_*.png", "scene.html", "summary.json")


def write_outputs(result: SimulationResult, info: dict, estimates, hand, folder: Path, *, scene: bool = True) -> list[Path]:
    """Every output file of a run into `folder`, each written atomically.

    A previous run's files (the names this command writes) are removed first, and
    ``summary.json`` is written last: a folder with a ``summary.json`` holds one
    complete run; one without it, an interrupted one.
    """
    from ..plots import plot_all

    clear_outputs(folder)
    written = [result.save(folder / "results.npz"), result.to_csv(folder / "results.csv")]
    if result.state.size:
        written.append(result.estimates_to_csv(folder / "estimates.csv"))
    written += plot_all(result, folder, estimates)
    if scene and result.t.size > 1:
        from ..visualization import export_scene

        written.append(export_scene(hand, folder / "scene.html", trajectory=(result.t, result.q)))
    summary_path = folder / "summary.json"
    info["outputs"] = [str(p) for p in [*written, summary_path]]
    written.append(write_atomic(summary_path, (json.dumps(info, indent=2) + "\n").encode()))
    return written


def clear_outputs(folder: Path) -> None:
    """Remove the files a previous run of this command left in `folder` (only the names it writes)."""
    for pattern in OUTPUT_PATTERNS:
        for path in folder.glob(pattern):
            try:
                path.unlink()
            except OSError as exc:
                raise OutputError(f"cannot replace {path}: {exc.strerror or exc}") from None


def run_command(args: argparse.Namespace) -> int:
    config = load_config(args.config).with_options(controller=args.controller, params=args.params,
                                                   duration=args.duration, seed=args.seed,
                                                   mass_scale=args.mass_scale)
    hand = load_hand(args.urdf, lenient_inertia=args.lenient_inertia)
    folder = None if args.no_files else ensure_folder(args.out)
    progress = _Progress(not (args.quiet or args.json))
    try:
        outcome = run(hand, config, progress=progress)
    except SimulationError as exc:
        progress.close()
        if exc.partial is not None and folder is not None and exc.partial.t.size:
            clear_outputs(folder)
            exc.partial.save(folder / "results_partial.npz")
            exc.partial.to_csv(folder / "results_partial.csv")
            raise SimulationError(f"{exc}; the results so far are in {folder}/results_partial.npz and .csv",
                                  time=exc.time, joint=exc.joint) from None
        raise
    finally:
        progress.close()
    result = outcome.result
    params = config.params if config.controller == "adaptive" else None
    info = summary(result, outcome.scenario, config.controller, params)
    info["plan_limit_violations"] = limit_report(outcome.plan, hand)
    estimates = identifiable_estimates(result, hand)
    if not args.json:
        print_table(info, estimates)
        sys.stdout.flush()
    if folder is not None:
        write_outputs(result, info, estimates, hand, folder)
    if args.json:
        print(json.dumps(info, indent=2))
    elif folder is not None:
        names = ", ".join(Path(p).name for p in info["outputs"])
        print(f"\nwrote {len(info['outputs'])} files into {folder}/: {names}")
    return 0
