"""The output folder of ``prosthand grasp``: results, contact forces, plots and the scene with the moving rod.

As a Python API (what ``prosthand grasp --out DIR`` runs)::

    from prosthand.contact.outputs import grasp_to_folder
    result, info, files = grasp_to_folder(out="grasp-out")

The folder follows :mod:`prosthand.run_folder`'s rules, as ``prosthand simulate``'s does: a run
replaces only files an earlier prosthand run wrote there, ``prosthand-run.json`` records the run
and says ``"complete"`` once every file is written; on a simulation fault the results so far are
written as ``results_partial.npz`` and ``contacts_partial.csv`` and the record says ``"failed"``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._arrays import jsonable
from ..errors import SimulationError
from ..model import Hand, load_hand
from ..run_folder import RunFolder
from ..visualization import export_scene
from ..visualization.objects import Box, Sphere
from .plots import KINDS, plot_grasp
from .result import GraspResult
from .scenario import GraspConfig, run_grasp

__all__ = ["grasp_to_folder", "GRASP_FILES", "export_grasp_scene"]

GRASP_FILES = ("results.npz", "results.csv", "contacts.csv", "summary.json", "scene.html",
               *(f"{kind}.png" for kind in KINDS), "results_partial.npz", "contacts_partial.csv")


def export_grasp_scene(hand: Hand, result: GraspResult, path: str | Path, *, fps: float = 30.0) -> Path:
    """``scene.html`` of a grasp: the hand's motion, the rod moving with the simulation, the pads on the tips."""
    sim = result.simulation
    rod = Box("rod", size=tuple(result.config["object_size"]), centre=tuple(result.object_pose[0, :3]))
    radius = float(sim.metadata.get("pad_radius", 0.003))
    pads = [Sphere(f"{d}_pad", radius=radius, centre=(0.0, 0.0, 0.0)) for d in result.digits]
    data = hand.model.createData()
    tips = np.zeros((sim.t.size, len(result.digits), 7))
    tips[:, :, 3] = 1.0
    frames = [hand.frame_id(hand.fingertip_frames[d]) for d in result.digits]
    for i, q in enumerate(sim.q):
        pin.framesForwardKinematics(hand.model, data, q)
        for k, f in enumerate(frames):
            tips[i, k, :3] = data.oMf[f].translation
    motion = {"rod": (result.t, result.object_pose)}
    motion.update({f"{d}_pad": (sim.t, tips[:, k]) for k, d in enumerate(result.digits)})
    return export_scene(hand, path, trajectory=(sim.t, sim.q), objects=[rod, *pads], fps=fps, object_motion=motion)


def grasp_to_folder(hand: Hand | None = None, config: GraspConfig = GraspConfig(), out: str | Path = "grasp-out", *,
                    progress: Callable[[float], None] | None = None,
                    report: Callable[[dict[str, Any]], None] | None = None,
                    scene: bool = True) -> tuple[GraspResult, dict[str, Any], list[Path]]:
    """Run the grasp of `config` and write every output into `out` (what ``prosthand grasp --out`` does).

    Returns:
        (result, summary, files written).

    Raises:
        OutputError: The folder cannot be used. SimulationError: The run failed (its message names the
            partial files). ConfigError, URDFError: As :func:`~prosthand.contact.run_grasp`.
    """
    hand = load_hand() if hand is None else hand
    with RunFolder(out, GRASP_FILES, command="grasp", final="summary.json",
                   metadata={"config": config.to_dict()}) as folder:
        try:
            result = run_grasp(hand, config, progress=progress)
        except SimulationError as exc:
            partial = exc.partial
            kept = folder.previous_text()
            if partial is not None:
                folder.record(partial.save(folder.path("results_partial.npz")))
                folder.record(partial.to_csv(folder.path("contacts_partial.csv")))
                message = f"{exc}; the results so far are in {folder.folder}/results_partial.npz and contacts_partial.csv"
            else:
                message = str(exc)
            folder.fail(str(exc).splitlines()[0])
            raise SimulationError(message + kept, time=exc.time, joint=exc.joint, partial=partial) from None
        info = result.summary()
        if report is not None:
            report(info)
        folder.record(result.save(folder.path("results.npz")))
        folder.record(result.simulation.to_csv(folder.path("results.csv")))
        folder.record(result.to_csv(folder.path("contacts.csv")))
        for kind in KINDS:
            figure = plot_grasp(result, kind)
            folder.record(_save_png(figure, folder.path(f"{kind}.png")))
        if scene:
            folder.record(export_grasp_scene(hand, result, folder.path("scene.html")))
        folder.complete(json.dumps(info, indent=2, default=jsonable).encode("utf-8") + b"\n")
        files = folder.files
    return result, info, files


def _save_png(figure, path: Path) -> Path:
    from ..plots._figure import save_figure

    return save_figure(figure, path)
