#!/usr/bin/env python3
"""Generate ``urdf/prosthand.urdf``, the 14-DOF hand, from the one specification below.

This script is the only place where the hand's numbers are written by a person.
Everything else (Pinocchio, the closed-form model, the scene) reads the URDF it
writes, and ``tests/test_urdf_generation.py`` proves that the committed URDF is
exactly this script's output.

Sources (see ``docs/model.md``, Tables 1 and 2): link lengths and joint limits from the
paper's Table 1 and text; digit placements from Table 2 read as moving-frame
compositions (fingers ``Rot_x(90 deg) Trans(d_j)``, thumb ``Rot_z(45 deg) Rot_x(90 deg)``);
link radius 0.010 m (paper); density 1160 kg/m^3 (hand segment, Dempster via
Winter; chosen), centre of mass at L/2, solid-cylinder inertia about the centre
of mass (chosen; the paper's eq. 40 is an inertia about the link's end).

Contact geometry (chosen): each ``<digit>_tip`` link carries a massless fingertip pad, a
sphere of radius ``PAD_RADIUS`` centred on the tip frame, as ``<collision>`` named
``<digit>_pad`` (collision only: the scene of ``prosthand grasp`` draws the pads itself). The link cylinders (radius 10 mm) are fatter than
the paper's rod (10 x 10 mm) and would penetrate it at the paper's final pose; the pads
are the only geometry a contact simulation lets touch an object (``prosthand.contact``).

Frames (ROS REP-103): every joint rotates about its local +z; every link lies
along its local +x; the hand frame is the palm link's frame, gravity along -Z.

Usage::

    python urdf/generate.py            # rewrite urdf/prosthand.urdf
    python urdf/generate.py --check    # exit 1 if the committed file differs
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

RADIUS = 0.010  # m, link cylinder radius [paper]
DENSITY = 1160.0  # kg/m^3 [chosen]
EFFORT = 0.5  # N m, per joint [chosen, plausible for a prosthetic digit]
VELOCITY = 10.0  # rad/s, per joint [chosen]
PALM_CENTRE = (-0.010, 0.030, 0.0)  # m, palm box centre in the hand frame [chosen]
PALM_SIZE = (0.070, 0.084, 0.020)  # m [chosen]
PAD_RADIUS = 0.003  # m, fingertip pad sphere at each tip frame: the hand's contact geometry [chosen]

# name: (base xyz in the hand frame (m), base rpy (rad), [(joint, link, length m, lower deg, upper deg)])
DIGITS = {
    "thumb": ((0.0, 0.0, 0.0), (math.pi / 2, 0.0, math.pi / 4), [
        ("mcp", "proximal", 0.04, 0.0, 90.0),
        ("ip", "distal", 0.04, -80.0, 0.0),
    ]),
    "index": ((0.035, 0.0, 0.0), (math.pi / 2, 0.0, 0.0), [
        ("mcp", "proximal", 0.04, 0.0, 90.0),
        ("pip", "middle", 0.04, 0.0, 110.0),
        ("dip", "distal", 0.03, 0.0, 80.0),
    ]),
    "middle": ((0.040, 0.020, 0.0), (math.pi / 2, 0.0, 0.0), [
        ("mcp", "proximal", 0.04, 0.0, 90.0),
        ("pip", "middle", 0.04, 0.0, 110.0),
        ("dip", "distal", 0.03, 0.0, 80.0),
    ]),
    "ring": ((0.035, 0.040, 0.0), (math.pi / 2, 0.0, 0.0), [
        ("mcp", "proximal", 0.04, 0.0, 90.0),
        ("pip", "middle", 0.04, 0.0, 110.0),
        ("dip", "distal", 0.03, 0.0, 80.0),
    ]),
    "little": ((0.025, 0.060, 0.0), (math.pi / 2, 0.0, 0.0), [
        ("mcp", "proximal", 0.04, 0.0, 90.0),
        ("pip", "middle", 0.04, 0.0, 110.0),
        ("dip", "distal", 0.03, 0.0, 80.0),
    ]),
}

COLOURS = {"palm": "0.80 0.72 0.62 1", "link": "0.93 0.80 0.69 1", "tip": "0.85 0.35 0.30 1"}


def num(x: float) -> str:
    """Shortest text that reads back as the same double."""
    return repr(float(x)) if x != 0 else "0"


def vec(xs) -> str:
    return " ".join(num(x) for x in xs)


def cylinder_link(name: str, length: float) -> str:
    """A solid cylinder along local +x from 0 to `length`."""
    mass = DENSITY * math.pi * RADIUS**2 * length
    axial = 0.5 * mass * RADIUS**2
    transverse = 0.25 * mass * RADIUS**2 + mass * length**2 / 12.0
    geom = (f'<origin xyz="{vec((length / 2, 0, 0))}" rpy="{vec((0, math.pi / 2, 0))}"/>\n'
            f'      <geometry><cylinder radius="{num(RADIUS)}" length="{num(length)}"/></geometry>')
    return f"""  <link name="{name}">
    <inertial>
      <origin xyz="{vec((length / 2, 0, 0))}" rpy="0 0 0"/>
      <mass value="{num(mass)}"/>
      <inertia ixx="{num(axial)}" ixy="0" ixz="0" iyy="{num(transverse)}" iyz="0" izz="{num(transverse)}"/>
    </inertial>
    <visual>
      {geom}
      <material name="link"/>
    </visual>
    <collision>
      {geom}
    </collision>
  </link>
"""


def pad_link(digit: str) -> str:
    """The massless ``<digit>_tip`` link: a sphere of radius PAD_RADIUS centred on the tip frame."""
    geom = (f'<origin xyz="0 0 0" rpy="0 0 0"/>\n'
            f'      <geometry><sphere radius="{num(PAD_RADIUS)}"/></geometry>')
    return f"""  <link name="{digit}_tip">
    <collision name="{digit}_pad">
      {geom}
    </collision>
  </link>
"""


def revolute(name: str, parent: str, child: str, xyz, rpy, lower_deg: float, upper_deg: float) -> str:
    return f"""  <joint name="{name}" type="revolute">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{vec(xyz)}" rpy="{vec(rpy)}"/>
    <axis xyz="0 0 1"/>
    <limit lower="{num(math.radians(lower_deg))}" upper="{num(math.radians(upper_deg))}" effort="{num(EFFORT)}" velocity="{num(VELOCITY)}"/>
  </joint>
"""


def fixed(name: str, parent: str, child: str, xyz) -> str:
    return f"""  <joint name="{name}" type="fixed">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{vec(xyz)}" rpy="0 0 0"/>
  </joint>
"""


def generate() -> str:
    """Return the URDF text of the hand."""
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- GENERATED by urdf/generate.py from its specification: do not edit by hand. -->\n",
        "<!-- prosthand: 14-DOF five-fingered prosthetic hand (Chen, Naidu, Schoen 2011). SI units. -->\n",
        '<robot name="prosthand">\n',
    ]
    parts += [f'  <material name="{k}"><color rgba="{v}"/></material>\n' for k, v in COLOURS.items()]
    palm_geom = (f'<origin xyz="{vec(PALM_CENTRE)}" rpy="0 0 0"/>\n'
                 f'      <geometry><box size="{vec(PALM_SIZE)}"/></geometry>')
    parts.append(f"""  <!-- The palm is the fixed base; its mass does not enter the dynamics, so it carries no inertial. -->
  <link name="palm">
    <visual>
      {palm_geom}
      <material name="palm"/>
    </visual>
    <collision>
      {palm_geom}
    </collision>
  </link>
""")
    for digit, (xyz, rpy, joints) in DIGITS.items():
        parts.append(f"  <!-- {digit} -->\n")
        parent, origin, origin_rpy = "palm", xyz, rpy
        for joint, link, length, lower, upper in joints:
            link_name = f"{digit}_{link}"
            parts.append(revolute(f"{digit}_{joint}", parent, link_name, origin, origin_rpy, lower, upper))
            parts.append(cylinder_link(link_name, length))
            parent, origin, origin_rpy = link_name, (length, 0.0, 0.0), (0.0, 0.0, 0.0)
        parts.append(fixed(f"{digit}_tip_joint", parent, f"{digit}_tip", origin))
        parts.append(pad_link(digit))
    parts.append("</robot>\n")
    return "".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("prosthand.urdf"))
    args = parser.parse_args(argv)
    text = generate()
    if args.check:
        same = args.out.exists() and args.out.read_text(encoding="utf-8") == text
        print(f"{args.out}: {'up to date' if same else 'differs from urdf/generate.py output'}")
        return 0 if same else 1
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
