"""``prosthand scene``: the hand in a pose, or a simulated motion, as one self-contained HTML file.

The file (meshcat's viewer with the scene embedded) opens in any browser from ``file://``,
offline, and can be shared as it is. With ``--from``, it animates the results of
``prosthand simulate``: open the page's controls (top right) to play, pause and scrub, or add
``#t=SECONDS`` (or ``#t=end``) to its URL to open it paused at that time.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from .._files import output_file
from .._reading import read_npz
from ..simulation.result import MAX_RESULTS_BYTES, MAX_RESULTS_INFLATED
from ..errors import InputError
from ..model import Hand, load_hand


def add_parser(sub) -> None:
    from . import add_urdf_options, number, positive_number

    p = sub.add_parser("scene", help="write the hand (pose or simulated motion) as a self-contained HTML file",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_urdf_options(p)
    shown = p.add_mutually_exclusive_group()
    shown.add_argument("--q", nargs="+", type=number, metavar="DEG",
                       help="a static pose: one angle per joint in degrees (metres for prismatic joints), in the "
                            "order of `prosthand info --json`'s joint_names (default: zeros)")
    shown.add_argument("--from", dest="results", metavar="RESULTS.npz",
                       help="animate the results of `prosthand simulate` (keys t, q, joint_names, urdf); their URDF "
                            "is used unless --urdf is given")
    p.add_argument("--out", default="hand.html", metavar="PATH",
                   help="the HTML file to write (default: hand.html); an existing regular file is replaced, a link "
                        "or a device never")
    p.add_argument("--fps", type=positive_number, default=30.0, help="animation frames per second (default: 30)")
    p.set_defaults(func=run)




def read_results(path: str) -> tuple[np.ndarray, np.ndarray, list[str], str]:
    """The trajectory in a simulator's ``.npz``: t (N,) s, q (N, nq) rad, joint names, URDF path.

    The file is checked before anything is loaded (:func:`prosthand._reading.read_npz`): a regular
    file of at most :data:`MAX_RESULTS_BYTES`, ``NAME.npy`` members only, their declared sizes under
    :data:`MAX_RESULTS_INFLATED`, each ``.npy`` header consistent with its member's size, no pickles.

    Raises:
        InputError: The path is not a regular file, too large, not an ``.npz`` of plain arrays (a
            truncated or corrupt zip, an odd member, a zip bomb), or lacks a key or has one of the
            wrong shape or type (the message names the file and the key or member).
    """
    def bad(message: str) -> InputError:
        return InputError(str(path), message, path)

    archive = read_npz(path, ("t", "q", "joint_names", "urdf"), max_bytes=MAX_RESULTS_BYTES,
                       max_inflated=MAX_RESULTS_INFLATED, fail=bad, what="results files")
    missing = [key for key in ("t", "q", "joint_names") if key not in archive]
    if missing:
        raise bad(f"lacks the key(s) {', '.join(missing)}; expected the results of `prosthand simulate` "
                  "(keys t, q, joint_names, urdf)")
    t, q, names = archive["t"], archive["q"], archive["joint_names"]
    urdf = archive.get("urdf", np.array(""))
    if names.ndim != 1 or names.dtype.kind != "U":
        raise bad(f"joint_names must be a 1-D array of strings, got dtype {names.dtype} and shape {names.shape}")
    if urdf.ndim != 0 or urdf.dtype.kind != "U":
        raise bad(f"urdf must be a 0-d string (a path, or '' for the embedded hand), got {urdf.dtype} {urdf.shape}")
    if t.dtype.kind not in "fiu" or q.dtype.kind not in "fiu":
        raise bad(f"t and q must be numeric, got {t.dtype} and {q.dtype}")
    if t.ndim != 1 or q.shape != (t.size, names.size):
        raise bad(f"t must be (N,) and q (N, {names.size}) (one column per joint name), got {t.shape} and {q.shape}")
    return t.astype(float), q.astype(float), names.tolist(), str(urdf)


def _check_joint_names(hand: Hand, names: list[str], path: str) -> None:
    if names == hand.joint_names:
        return
    if len(names) != hand.nq:
        raise InputError(path, f"has {len(names)} joints, the hand {hand.urdf_path} has {hand.nq}; give the --urdf "
                         "it was simulated with", names)
    k = next(i for i, (a, b) in enumerate(zip(names, hand.joint_names)) if a != b)
    raise InputError(path, f"joint {k} is '{names[k]}' but the hand {hand.urdf_path} has '{hand.joint_names[k]}' there; "
                     "give the --urdf it was simulated with", names)


def _pose(hand: Hand, values: list[float]) -> np.ndarray:
    if len(values) != hand.nq:
        raise InputError("--q", f"got {len(values)} value(s); expected {hand.nq}, one per joint in this order: "
                         f"{' '.join(hand.joint_names)}", values)
    return np.array([math.radians(v) if kind == "revolute" else v for v, kind in zip(values, hand.joint_types)])


def _limit_notes(hand: Hand, q: np.ndarray) -> list[str]:
    notes = []
    for i, name in enumerate(hand.joint_names):
        low, high = float(q[:, i].min()), float(q[:, i].max())
        if low < hand.lower[i] - 1e-9 or high > hand.upper[i] + 1e-9:
            scale, unit = (180.0 / math.pi, "deg") if hand.joint_types[i] == "revolute" else (1.0, "m")
            notes.append(f"note: {name} leaves its limits {hand.limit_text(i)} (from {low * scale + 0.0:.2f} to "
                         f"{high * scale + 0.0:.2f} {unit}); shown as simulated")
    return notes


def run(args: argparse.Namespace) -> int:
    output_file(args.out, "--out")  # refused before any work
    trajectory, urdf = None, args.urdf
    if args.results is not None:
        t, q, names, recorded = read_results(args.results)
        if urdf is None and recorded:
            if not Path(recorded).is_file():
                raise InputError(args.results, f"was simulated with the URDF {recorded}, which is not a file here; "
                                 "give --urdf PATH", recorded)
            urdf = recorded
        hand = load_hand(urdf, lenient_inertia=args.lenient_inertia)
        _check_joint_names(hand, names, args.results)
        trajectory = (t, q)
    else:
        hand = load_hand(urdf, lenient_inertia=args.lenient_inertia)
    pose = None if args.q is None else _pose(hand, args.q)
    start = time.perf_counter()
    try:
        from ..visualization import export_scene  # meshcat and its imports only when a scene is made

        path = export_scene(hand, args.out, q=pose, trajectory=trajectory, fps=args.fps)
    except InputError as exc:
        if trajectory is not None and exc.name == "trajectory":  # say which file holds it
            raise InputError(args.results, str(exc), exc.value) from None
        raise
    elapsed = time.perf_counter() - start
    if trajectory is not None:
        for note in _limit_notes(hand, trajectory[1]):
            print(note)
    size = path.stat().st_size
    print(f"wrote {path} ({size / 1e6:.2f} MB, {size} bytes) in {elapsed:.2f} s")
    return 0
