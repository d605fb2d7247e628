"""``prosthand info``: digits, joints with limits, links with masses, centres of mass and inertias."""

from __future__ import annotations

import argparse
import json

import numpy as np

from ..model import Hand, load_hand


def add_parser(sub) -> None:
    from . import add_urdf_options

    p = sub.add_parser("info", help="describe the hand model", description=__doc__)
    add_urdf_options(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=run)


def describe(hand: Hand) -> dict:
    """The JSON description of `hand`, SI units and radians.

    ``bodies`` has one entry per joint: the link it moves (with any links fixed to
    that link, as Pinocchio merges them), its mass (kg), centre of mass (m) and
    inertia about the centre of mass (kg m^2), both in the link's frame, and its
    length (m, to the next joint or the fingertip frame). ``total_mass`` is the
    mass of every link in the URDF, ``moving_mass`` that of the bodies (links fixed
    to the root, such as a palm, do not move and are not part of the dynamics).
    """
    lengths = hand.link_lengths()
    bodies, moving = [], 0.0
    for i, name in enumerate(hand.body_names):
        inertia = hand.model.inertias[i + 1]
        moving += inertia.mass
        bodies.append({"name": name, "joint": hand.joint_names[i], "mass": float(inertia.mass),
                       "com": np.asarray(inertia.lever).tolist(),
                       "inertia": np.asarray(inertia.inertia).tolist(), "length": lengths[name]})
    joints = [{"name": n, "type": hand.joint_types[i], "digit": hand.digit_of_joint(i),
               "lower": float(hand.lower[i]), "upper": float(hand.upper[i]),
               "effort": float(hand.effort[i]), "velocity": float(hand.velocity[i])}
              for i, n in enumerate(hand.joint_names)]
    return {"urdf": hand.urdf_path, "nq": hand.nq, "nv": hand.nv, "joint_names": hand.joint_names,
            "digits": {d: [hand.joint_names[i] for i in idx] for d, idx in hand.digits.items()},
            "fingertip_frames": hand.fingertip_frames, "gravity": hand.gravity_vector.tolist(),
            "joints": joints, "bodies": bodies, "moving_mass": float(moving),
            "total_mass": float(sum(link.mass for link in hand.description.links.values()))}


def run(args: argparse.Namespace) -> int:
    hand = load_hand(args.urdf, lenient_inertia=args.lenient_inertia)
    info = describe(hand)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    digits = len(hand.digits)
    print(f"{info['urdf']}\n{hand.nq} joint{'s' * (hand.nq != 1)} in {digits} digit{'s' * (digits != 1)}; gravity "
          f"{np.array2string(hand.gravity_vector, precision=3)} m/s^2\n")
    print(f"{'digit':<10}{'joint':<14}{'limits':<24}{'effort':>10}{'velocity':>12}")
    for i in (i for idx in hand.digits.values() for i in idx):
        j = info["joints"][i]
        unit = ("N m", "rad/s") if j["type"] == "revolute" else ("N", "m/s")
        print(f"{j['digit']:<10}{j['name']:<14}{hand.limit_text(i):<24}{j['effort']:>6.3g} {unit[0]:<3}"
              f"{j['velocity']:>7.3g} {unit[1]}")
    print(f"\n{'body':<18}{'length m':>10}{'mass kg':>11}  {'CoM in link frame (m)':<28}"
          "Ixx, Iyy, Izz about CoM (kg m^2)")
    for b in (info["bodies"][i] for idx in hand.digits.values() for i in idx):
        com = ", ".join(f"{c:.4g}" for c in b["com"])
        moments = ", ".join(f"{b['inertia'][k][k]:.4e}" for k in range(3))
        print(f"{b['name']:<18}{b['length']:>10.4g}{b['mass']:>11.6f}  ({com}){'':<{max(0, 26 - len(com))}}{moments}")
    print(f"\nmoving mass {info['moving_mass']:.6f} kg, total mass {info['total_mass']:.6f} kg (links fixed to "
          "the root do not move and are not part of the dynamics)")
    return 0
