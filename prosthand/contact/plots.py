"""Pictures of a grasp run, in prosthand's plotting style (bare matplotlib Figures, print-size fonts).

``plot_grasp(result, kind, path=...)`` with kind ``"forces"`` (normal force per digit),
``"friction"`` (|f_t| / (mu f_n) per digit: 1 is sliding), ``"slip"`` (the rod's displacement from
its pose at the release, mm) or ``"torques"`` (joint torques per digit against the URDF's effort limit).
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure

from ..errors import InputError
from ..plots._figure import finish, key, panels
from .result import GraspResult

__all__ = ["plot_grasp", "KINDS"]

KINDS = ("forces", "friction", "slip", "torques")


def _release(ax, result: GraspResult, style) -> None:
    ax.axvline(result.release_time, color="0.5", lw=0.6, ls="--", label="support released")
    ax.set_xlabel("time (s)", **style.fonts())


def plot_grasp(result: GraspResult, kind: str = "forces", *, path: str | os.PathLike[str] | None = None,
               dpi: float | None = None) -> Figure:
    """One plot of `result` (see the module docstring); saved to `path` when given (format from its suffix).

    Raises:
        InputError: `result` is not a GraspResult or `kind` is unknown.
    """
    if not isinstance(result, GraspResult):
        raise InputError("result", f"expected a GraspResult (prosthand.contact.run_grasp), got "
                         f"{type(result).__name__}", result)
    if kind not in KINDS:
        raise InputError("kind", f"expected one of {', '.join(KINDS)}, got {kind!r}", kind)
    if kind == "torques":
        return _torques(result, path, dpi)
    p = panels(None, 1, 1, figsize=None, column=True, row_height=2.2, what=kind)
    ax, style = p.axes[0, 0], p.style
    t = result.t
    if kind == "forces":
        for k, digit in enumerate(result.digits):
            ax.plot(t, result.normal_force[:, k], lw=0.9, label=digit)
        ax.set_ylabel("normal force (N)", **style.fonts())
    elif kind == "friction":
        ratio = result.friction_ratio()
        for k, digit in enumerate(result.digits):
            ax.plot(t, ratio[:, k], lw=0.9, label=digit)
        ax.axhline(1.0, color="k", lw=0.6, label="sliding")
        ax.set_ylabel(r"$|f_t| / (\mu f_n)$", **style.fonts())
    else:
        ax.plot(t, 1e3 * result.displacement(), lw=0.9, color="C3", label="rod centre")
        ax.axhline(2.0, color="k", lw=0.6, ls=":", label="2 mm target")
        ax.set_ylabel("slip from release pose (mm)", **style.fonts())
    _release(ax, result, style)
    key(ax, style, ncol=3)
    return finish(p, path, dpi)


def _torques(result: GraspResult, path, dpi) -> Figure:
    sim = result.simulation
    digits = list(sim.digits)
    p = panels(None, len(digits), 1, figsize=None, column=True, row_height=1.3, what="one panel per digit")
    effort = sim.metadata.get("effort")
    for row, digit in enumerate(digits):
        ax, style = p.axes[row, 0], p.style
        for j in sim.digits[digit]:
            ax.plot(sim.t, sim.tau[:, j], lw=0.8, label=sim.joint_names[j])
        if effort is not None:
            limit = float(np.max(np.asarray(effort)[list(sim.digits[digit])]))
            ax.axhline(limit, color="k", lw=0.6, ls="--", label="effort limit")
            ax.axhline(-limit, color="k", lw=0.6, ls="--")
        ax.set_ylabel("N m", **style.fonts())
        ax.axvline(result.release_time, color="0.5", lw=0.6, ls="--")
        key(ax, style, ncol=4)
    p.axes[-1, 0].set_xlabel("time (s)", **p.style.fonts())
    return finish(p, path, dpi)
