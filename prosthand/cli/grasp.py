"""``prosthand grasp``: the hand closes on the rod, squeezes, and holds it once its support drops away.

The contact simulation runs on MuJoCo reading the hand's URDF (the fingertip pads are the only
geometry that touches the rod); the controller is the paper's adaptive law extended for the grasp
(a squeeze inside the friction cone, adaptation frozen per digit from its pad's first touch) and is
never told the rod's mass or any contact force. It prints a table (held or dropped, the rod's slip,
the forces per digit, the peak torques against the URDF's effort limits) and writes into ``--out``
(default ``./grasp-out``): ``results.npz`` and ``results.csv`` (joint histories), ``contacts.csv``
(the rod's pose and each digit's contact force over time), ``summary.json`` (what ``--json``
prints), plots (``forces.png``, ``friction.png``, ``slip.png``, ``torques.png``) and ``scene.html``
(the motion, the rod moving with it). ``--config FILE.toml`` reads a ``[grasp]`` table of
``prosthand.contact.GraspConfig``'s keys; the options override it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .._files import output_path
from . import add_output_options, check_stop, natural_number
from .simulate import _Progress


def _number(text: str) -> float:
    """The option's text as a float; what is not a number is left to the configuration's check (one line)."""
    try:
        return float(text)
    except ValueError:
        return math.nan


def add_parser(sub) -> None:
    from . import add_urdf_options

    p = sub.add_parser("grasp", help="grasp the rod with contact (MuJoCo) and hold it against gravity",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_urdf_options(p)
    p.add_argument("--object-mass", type=_number, default=None, metavar="KG", help="the rod's mass, kg (default 0.05)")
    p.add_argument("--friction", type=_number, default=None, metavar="MU", help="pad-rod friction coefficient (default 0.8)")
    p.add_argument("--object-size", type=_number, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="the rod's edges, m (default 0.010 0.100 0.010)")
    p.add_argument("--duration", type=_number, default=None, metavar="S", help="simulated time, s (default 10)")
    p.add_argument("--release-time", type=_number, default=None, metavar="S",
                   help="when the rod's support is removed, s (default 4)")
    p.add_argument("--config", metavar="FILE.toml", default=None, help="a [grasp] table (prosthand.contact.GraspConfig)")
    p.add_argument("--seed", type=natural_number, default=None, help="recorded with the run (the scenario is deterministic)")
    add_output_options(p, "grasp-out")
    p.set_defaults(func=run_command)


def print_table(info: dict) -> None:
    verdict = "HELD" if info["held"] else f"DROPPED at {info['drop_time_s']:.3f} s"
    print(f"grasp of a {1e3 * info['object_mass_kg']:.4g} g rod, friction {info['friction']:g}, on the {info['plant']} "
          f"plant: {info['duration_s']:.3g} s simulated in {info['wall_time_s']:.2f} s wall, {info['steps']} control "
          f"periods; support released at {info['release_time_s']:g} s")
    print(f"\n{verdict}; slip of the rod's centre since the release: {info['slip_mm']:.3f} mm")
    print(f"\n{'digit':<9}{'mean normal':>13}{'max normal':>13}{'max |ft|/(mu fn)':>19}")
    for c in info["contacts"]:
        print(f"{c['digit']:<9}{c['mean_normal_force_N']:>11.3f} N{c['max_normal_force_N']:>11.3f} N"
              f"{c['max_friction_ratio']:>19.3f}")
    print(f"\n{'joint':<14}{'peak |tau|':>13}{'after approach':>17}{'effort limit':>15}")
    for j in info["joints"]:
        limit = "-" if j["effort_limit_Nm"] is None else f"{j['effort_limit_Nm']:.3g} N m"
        print(f"{j['name']:<14}{j['peak_torque_Nm']:>9.4f} N m{j['peak_torque_after_approach_Nm']:>13.4f} N m"
              f"{limit:>15}")


def run_command(args: argparse.Namespace) -> int:
    from ..contact import load_grasp_config, run_grasp
    from ..contact.outputs import grasp_to_folder
    from ..model import load_hand

    size = None if args.object_size is None else tuple(args.object_size)
    config = load_grasp_config(args.config).with_options(
        object_mass=args.object_mass, friction=args.friction, object_size=size, duration=args.duration,
        release_time=args.release_time, seed=args.seed)
    out = None if args.no_files else output_path(args.out, "--out")
    hand = load_hand(args.urdf, lenient_inertia=args.lenient_inertia)
    progress = _Progress(not (args.quiet or args.json))

    def report(info: dict) -> None:
        check_stop()
        progress.close()
        if not args.json:
            print_table(info)
            sys.stdout.flush()

    try:
        if out is None:
            info = run_grasp(hand, config, progress=progress).summary()
            report(info)
        else:
            _, info, files = grasp_to_folder(hand, config, out, progress=progress, report=report)
    finally:
        progress.close()
    if args.json:
        print(json.dumps(info, indent=2))
    elif out is not None:
        print(f"\nwrote {len(files)} files into {out}/: {', '.join(Path(p).name for p in files)}")
    return 0
