"""``prosthand identify``: learn the hand's identifiable inertial parameters, physically consistent.

Runs a law with composite adaptation (default: composite-natural, whose estimate is a physical rigid
body per link at every step and whose base parameters converge to within 2 % in 30 s on the excitation
plan; composite-gradient converges as fast but its standard-parameter estimate is not physical: see the
README) on a joint-space multi-sine excitation plan within the joint limits (or, with ``--plan paper``,
the paper's plan), against the plant with the configured
perturbation (``--mass-scale``), and prints per digit the identifiable (base) parameters
estimated against the plant's own, the smallest pseudo-inertia eigenvalue over the run and the
condition number of the plan's information matrix. ``--write-urdf PATH`` saves the final
estimate as the same URDF with the estimated inertials (it loads back through
``prosthand.load_hand``; it needs a physically consistent law, adaptive-natural or
composite-natural: the gradient laws' standard-parameter estimates are not rigid bodies);
``--json`` prints the summary as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..config import load_config
from ..identification import CONSISTENT_LAWS, PLANS, identify, write_urdf
from ..model import load_hand
from .._files import output_file
from . import add_output_options, natural_number, positive_number


PHYSICAL_ONLY_NOT = ("adaptive", "composite-gradient")  # laws whose estimates leave the physical set


def add_parser(sub) -> None:
    from . import add_urdf_options
    from .simulate import mass_scale

    p = sub.add_parser("identify", help="estimate the identifiable inertial parameters on an exciting plan",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_urdf_options(p)
    p.add_argument("--controller", choices=("adaptive",) + CONSISTENT_LAWS, default="composite-natural",
                   help="the law (default composite-natural: physical at every step, and it converges; adaptive "
                        "is the paper's gradient law; adaptive-natural and composite-natural keep every estimate "
                        "physical)")
    p.add_argument("--plan", choices=PLANS, default="excitation", help="the plan tracked (default excitation)")
    p.add_argument("--duration", type=positive_number, default=None, metavar="S",
                   help="simulated time, s (default 30 on the excitation plan)")
    p.add_argument("--config", metavar="FILE.toml", default=None, help="gains and plant (see prosthand.config)")
    p.add_argument("--mass-scale", type=mass_scale, action="append", default=None, metavar="X|NAME=X,...",
                   help="scale the true masses and inertias (the controller is not told)")
    p.add_argument("--seed", type=natural_number, default=None, help="seed of the measurement noise")
    p.add_argument("--write-urdf", metavar="PATH", default=None,
                   help="write the hand's URDF with the estimated inertials here (atomically)")
    add_output_options(p)
    p.set_defaults(func=run_command)


def print_table(info: dict) -> None:
    print(f"{info['scenario']} plan, {info['controller']} law: {info['duration_s']:.3g} s simulated in "
          f"{info['wall_time_s']:.2f} s wall, {info['steps']} steps")
    print(f"physically consistent throughout: {'yes' if info['physically_consistent'] else 'NO'} (smallest "
          f"pseudo-inertia eigenvalue {info['min_pseudo_inertia_eigenvalue']:.3g} kg m^2)")
    cond = info["condition_numbers"]
    print("cond(W^T W) of the plan's base information matrix: "
          + ", ".join(f"{k} {v:.3g}" for k, v in cond.items()))
    print(f"\n{'parameter':<14}{'true':>13}{'estimate':>13}{'error':>10}")
    for p in info["base_parameters"]:
        if p["true"] == 0 and p["estimate"] == 0:
            continue
        error = f"{100 * abs(p['estimate'] / p['true'] - 1):8.2f} %" if p["true"] else f"{'-':>10}"
        print(f"{p['name']:<14}{p['true']:>13.4e}{p['estimate']:>13.4e}{error}")
    print(f"\nworst base-parameter error: {100 * info['worst_base_parameter_error']:.2f} % "
          f"({info['worst_base_parameter']}; near-zero values against 1 % of their digit's largest)")
    worst = max((j["max_abs_err_after_1s_deg"] or 0.0) for j in info["joints"])
    print(f"worst tracking error after 1 s: {worst:.4f} deg")


def run_command(args: argparse.Namespace) -> int:
    from .simulate import _Progress

    config = load_config(args.config).with_options(controller=args.controller, seed=args.seed,
                                                   mass_scale=args.mass_scale)
    if args.write_urdf and args.controller in PHYSICAL_ONLY_NOT:
        print(f"prosthand identify: error: --write-urdf needs a physically consistent law (--controller "
              f"adaptive-natural or composite-natural): the {args.controller} law's standard-parameter estimate "
              f"is not a set of rigid bodies", file=sys.stderr)
        return 2
    target = output_file(args.write_urdf, "--write-urdf") if args.write_urdf else None  # checked before the run
    hand = load_hand(args.urdf, lenient_inertia=args.lenient_inertia)
    progress = _Progress(not (args.quiet or args.json))
    try:
        run = identify(hand, config, plan=args.plan, duration=args.duration, progress=progress)
    finally:
        progress.close()
    info = run.info(hand, config)
    if target is not None:
        info["urdf_written"] = str(write_urdf(hand, run.estimate, target))
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print_table(info)
        if target is not None:
            print(f"wrote the estimated hand to {info['urdf_written']}")
    sys.stdout.flush()
    return 0
