"""``export_scene``: the hand, a pose or a motion, and objects, as one self-contained HTML file."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._arrays import vector
from ..errors import InputError, URDFError
from ..model import Hand, default_urdf_path
from .meshcat_scene import load_visuals, pack, scene_commands
from .objects import PAPER_ROD, Box, SceneObject, Sphere
from .._files import output_file, write_atomic
from .page import static_page

__all__ = ["export_scene", "MAX_FRAMES", "MAX_FPS", "LIMIT_TOLERANCE"]

MAX_FRAMES = 20_000  # 11 minutes at 30 fps; more would make a file of hundreds of MB
MAX_FPS = 240.0
LIMIT_TOLERANCE = 1e-9  # rad or m: a q this far past a limit (round-off) is accepted and shown as given


def export_scene(hand: Hand, path: str | os.PathLike[str], q=None, trajectory=None,
                 objects: Sequence[SceneObject] | None = None, *, fps: float = 30.0,
                 object_motion: dict | None = None) -> Path:
    """Write the hand (and objects) as one self-contained HTML file, static or animated.

    The file embeds meshcat's viewer script and the scene; it needs no server and no network
    (it works opened from ``file://``, offline), and no listening socket is opened to make it.
    The hand's visual geometry comes from its URDF (boxes, cylinders, spheres, meshes, with the
    URDF's material colours); the camera frames everything shown (over the whole motion).
    Open the page's controls (top right) to scrub an animation; the URL fragment ``#t=SECONDS``
    (or ``#t=end``) opens it paused at that time (see :mod:`prosthand.visualization.page`).
    The file is written atomically: on any error nothing is left at `path`.

    Args:
        hand: The hand (a whole hand, not a :meth:`Hand.digit` sub-model).
        path: The HTML file to write (replaced if it exists).
        q: (nq,) static pose, rad (m for prismatic joints), in ``hand.joint_names`` order; it must
            be within the joint limits (to :data:`LIMIT_TOLERANCE`). Default: zeros, moved into
            the limits of joints whose range excludes zero (display only).
        trajectory: ``(t, q)`` with t (N,) strictly increasing times, s, and q (N, nq) joint
            positions, rad; shown as a meshcat animation (time 0 is ``t[0]``), resampled by linear
            interpolation at `fps` plus the final sample. Shown as given: a simulated motion may
            leave the joint limits. Give `q` or `trajectory`, not both.
        objects: Boxes and spheres (:mod:`prosthand.visualization.objects`) in the root frame.
            ``None``: the paper's rod (:data:`PAPER_ROD`) for the default hand, nothing otherwise.
        fps: Animation frames per second, 1/s, in (0, :data:`MAX_FPS`].
        object_motion: With `trajectory`: object name -> ``(t, pose)``, t (M,) s increasing and pose
            (M, 7) its centre (m) and quaternion (w, x, y, z) in the root frame (e.g. a grasped rod,
            ``prosthand grasp``); the object moves with the animation (linear interpolation of the
            centre, nearest sample of the orientation).

    Returns:
        The absolute path of the file written.

    Raises:
        InputError: `hand` is not a Hand; `path` is not a path (empty, None, an unexpanded ``~``);
            wrong shapes, non-finite values, `q` outside the limits (naming the joint, its value
            and limits), times not increasing, too many frames, bad objects or `fps`.
        URDFError: A visual mesh named by the URDF is missing or unreadable (naming link and file).
        OutputError: `path` cannot be written, or is not a regular file (a link, a device: never replaced).
    """
    if not isinstance(hand, Hand):
        raise InputError("hand", f"expected a prosthand Hand (from load_hand), got {type(hand).__name__}", hand)
    output_file(path, "path")  # before the work: a None path, or /dev/null, is refused at once
    fps = _check_fps(fps)
    if q is not None and trajectory is not None:
        raise InputError("q", "give a static pose q or a trajectory, not both", q)
    if trajectory is not None:
        configurations, frame_numbers = _resample(hand, trajectory, fps)
    else:
        configurations, frame_numbers = _static_pose(hand, q)[None, :], None
    shown = _objects(hand, objects)
    visuals = load_visuals(hand)
    moving = _object_motion(object_motion, shown, frame_numbers, fps, trajectory)
    commands, camera_target = scene_commands(hand, visuals, configurations, frame_numbers, shown, fps,
                                             object_poses=moving)
    page = static_page(f"{hand.description.name} (prosthand)", pack(commands), camera_target)
    return write_atomic(path, page.encode("utf-8"))


def _object_motion(motion, shown, frame_numbers, fps: float, trajectory) -> dict[str, np.ndarray] | None:
    """Object name -> (F, 4, 4) placements at the animation's frames, from ``(t, pose)`` tracks."""
    if not motion:
        return None
    if frame_numbers is None:
        raise InputError("object_motion", "a moving object needs a trajectory (an animation)", motion)
    names = {item.name for item in shown}
    start = float(np.asarray(trajectory[0], dtype=float)[0])
    times = start + np.asarray(frame_numbers) / fps
    out = {}
    for name, track in motion.items():
        if name not in names:
            raise InputError("object_motion", f"no object named '{name}' in the scene ({', '.join(sorted(names))})",
                             name)
        t, pose = (np.asarray(x, dtype=float) for x in track)
        if t.ndim != 1 or pose.shape != (t.size, 7) or not (np.isfinite(t).all() and np.isfinite(pose).all()) \
                or np.any(np.diff(t) <= 0):
            raise InputError("object_motion", f"'{name}': expected increasing times (M,) and finite poses (M, 7)", name)
        placements = np.tile(np.eye(4), (times.size, 1, 1))
        placements[:, :3, 3] = np.column_stack([np.interp(times, t, pose[:, j]) for j in range(3)])
        nearest = np.clip(np.searchsorted(t, times), 0, t.size - 1)
        for f, k in enumerate(nearest):
            w, x, y, z = pose[k, 3:]
            placements[f, :3, :3] = pin.Quaternion(w, x, y, z).normalized().matrix()
        out[name] = placements
    return out


def _check_fps(fps) -> float:
    try:
        value = float(fps)
    except (TypeError, ValueError):
        raise InputError("fps", f"expected a number of frames per second, got {fps!r}", fps) from None
    if not (math.isfinite(value) and 0 < value <= MAX_FPS):
        raise InputError("fps", f"{value} frames per second; expected a value in (0, {MAX_FPS:g}]", fps)
    return value


def _value_text(hand: Hand, index: int, value: float) -> str:
    if hand.joint_types[index] == "revolute":
        return f"{math.degrees(value):.4g} deg"
    return f"{value:.4g} m"


def _static_pose(hand: Hand, q) -> np.ndarray:
    if q is None:
        return np.clip(hand.neutral(), hand.lower, hand.upper)
    q = vector("q", q, hand.nq)
    outside = np.flatnonzero((q < hand.lower - LIMIT_TOLERANCE) | (q > hand.upper + LIMIT_TOLERANCE))
    if outside.size:
        i = int(outside[0])
        raise InputError("q", f"joint '{hand.joint_names[i]}' = {_value_text(hand, i, q[i])} is outside its limits "
                         f"{hand.limit_text(i)} ({outside.size} joint(s) outside)", q)
    return q


def _resample(hand: Hand, trajectory, fps: float) -> tuple[np.ndarray, np.ndarray | None]:
    """(F, nq) configurations at the animation's frames and their (F,) frame numbers."""
    try:
        t, q = trajectory
    except (TypeError, ValueError):
        raise InputError("trajectory", "expected a pair (t, q) of arrays (N,) s and (N, nq) rad", trajectory) from None
    try:
        t = np.asarray(t, dtype=float)
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise InputError("trajectory", "t and q must be numeric arrays", trajectory) from None
    if t.ndim != 1 or t.size == 0:
        raise InputError("trajectory", f"t must have shape (N,) with N >= 1, got {t.shape}", t)
    if q.shape != (t.size, hand.nq):
        raise InputError("trajectory", f"q must have shape ({t.size}, {hand.nq}) (one row per time), got {q.shape}", q)
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise InputError("trajectory", "t and q must be finite", trajectory)
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise InputError("trajectory", f"t must increase strictly: t[{k}] = {t[k]:.6g} s, t[{k + 1}] = {t[k + 1]:.6g} s", t)
    if t.size == 1:
        return q, None
    duration = float(t[-1] - t[0])
    count = math.floor(duration * fps + 1e-9) + 1
    if count > MAX_FRAMES:
        raise InputError("trajectory", f"{duration:.6g} s at {fps:g} fps makes {count} frames; at most {MAX_FRAMES} "
                         f"(lower fps, or check that t is in seconds)", t)
    times = t[0] + np.arange(count) / fps
    if t[-1] - times[-1] > 1e-9 * max(1.0, abs(t[-1])):
        times = np.append(times, t[-1])  # the final pose is always a key
    resampled = np.column_stack([np.interp(times, t, q[:, j]) for j in range(hand.nq)])
    return resampled, (times - t[0]) * fps


def _is_default_hand(hand: Hand) -> bool:
    try:
        return Path(hand.urdf_path).resolve() == default_urdf_path().resolve()
    except (OSError, URDFError):
        return False


def _objects(hand: Hand, objects) -> tuple[SceneObject, ...]:
    if objects is None:
        return (PAPER_ROD,) if _is_default_hand(hand) else ()
    if isinstance(objects, (Box, Sphere)):
        objects = (objects,)
    try:
        items = tuple(objects)
    except TypeError:
        raise InputError("objects", f"expected a sequence of Box or Sphere, got {type(objects).__name__}", objects) from None
    names: set[str] = set()
    for item in items:
        if not isinstance(item, (Box, Sphere)):
            raise InputError("objects", f"expected Box or Sphere objects, got {type(item).__name__}", item)
        if item.name in names:
            raise InputError("objects", f"two objects are named '{item.name}'; names must be unique", item.name)
        names.add(item.name)
    return items
