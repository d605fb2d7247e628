"""Plots of a simulation for people (degrees), in the manner of the paper's Figures 8-17.

Each function writes one PNG atomically and returns its path. Matplotlib runs
on its non-interactive Agg backend: no window, no display needed.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ._files import write_atomic  # noqa: E402
from .simulation import ERROR_BOUND_DEG, SimulationResult  # noqa: E402

__all__ = ["plot_errors", "plot_angles", "plot_torques", "plot_estimates", "plot_all"]


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return write_atomic(path, buf.getvalue())


def _joints(result: SimulationResult, digit: str) -> list[int]:
    return list(result.digits[digit])


def plot_errors(result: SimulationResult, digit: str, path: Path) -> Path:
    """Tracking errors e = qd - q (deg) of one digit against time: whole run and a zoom on +-2 deg."""
    t, err = result.t, np.degrees(result.error)
    fig, (ax, zoom) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for i in _joints(result, digit):
        ax.plot(t, err[:, i], label=result.joint_names[i])
        zoom.plot(t, err[:, i])
    for a in (ax, zoom):
        a.axhline(ERROR_BOUND_DEG, color="0.5", lw=0.8, ls="--")
        a.axhline(-ERROR_BOUND_DEG, color="0.5", lw=0.8, ls="--")
        a.grid(alpha=0.3)
    zoom.set_ylim(-2 * ERROR_BOUND_DEG, 2 * ERROR_BOUND_DEG)
    ax.set_ylabel("error (deg)")
    zoom.set_ylabel("error, zoom (deg)")
    zoom.set_xlabel("time (s)")
    ax.legend(loc="upper right")
    ax.set_title(f"Tracking errors, {digit} ({result.metadata.get('controller', '')}); dashed: +-1 deg")
    fig.tight_layout()
    return _save(fig, path)


def plot_angles(result: SimulationResult, digit: str, path: Path) -> Path:
    """Desired (dashed) and actual joint angles (deg) of one digit against time."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in _joints(result, digit):
        line, = ax.plot(result.t, np.degrees(result.q[:, i]), label=f"{result.joint_names[i]}")
        ax.plot(result.t, np.degrees(result.qd[:, i]), ls="--", color=line.get_color())
    ax.set_xlabel("time (s)")
    ax.set_ylabel("angle (deg)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(f"Desired (dashed) and actual angles, {digit}")
    fig.tight_layout()
    return _save(fig, path)


def plot_torques(result: SimulationResult, path: Path) -> Path:
    """Commanded joint torques (N m), one panel per digit."""
    digits = list(result.digits)
    fig, axes = plt.subplots(len(digits), 1, figsize=(7, 1.8 * len(digits) + 0.8), sharex=True, squeeze=False)
    for ax, digit in zip(axes[:, 0], digits):
        for i in _joints(result, digit):
            ax.plot(result.t, result.tau[:, i], label=result.joint_names[i])
        ax.set_ylabel(f"{digit}\n(N m)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title("Joint torques")
    fig.tight_layout()
    return _save(fig, path)


def plot_estimates(result: SimulationResult, path: Path, names: list[str], history: np.ndarray,
                   true: np.ndarray) -> Path:
    """Parameter estimates over time divided by their true values (1 = exact), one panel per digit.

    Args:
        names: k names, prefixed by their digit ("index.ZZ1R").
        history: (N, k) estimates over time. true: (k,) true values.
    """
    digits = list(result.digits)
    fig, axes = plt.subplots(len(digits), 1, figsize=(7, 1.8 * len(digits) + 0.8), sharex=True, squeeze=False)
    scale = np.where(np.abs(true) > 1e-15, true, 1.0)
    for ax, digit in zip(axes[:, 0], digits):
        for k, name in enumerate(names):
            if name.split(".")[0] == digit:
                ax.plot(result.t, history[:, k] / scale[k], label=name.split(".", 1)[1])
        ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
        ax.set_ylabel(f"{digit}\nestimate/true")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=6, ncol=3)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title("Identifiable parameter estimates / true values")
    fig.tight_layout()
    return _save(fig, path)


def plot_all(result: SimulationResult, folder: Path, estimates: tuple[list[str], np.ndarray, np.ndarray] | None
             ) -> list[Path]:
    """Every plot of a run into `folder`: errors_<digit>.png, angles_<digit>.png, torques.png, estimates.png."""
    out = []
    for digit in result.digits:
        out.append(plot_errors(result, digit, folder / f"errors_{digit}.png"))
        out.append(plot_angles(result, digit, folder / f"angles_{digit}.png"))
    out.append(plot_torques(result, folder / "torques.png"))
    if estimates is not None:
        out.append(plot_estimates(result, folder / "estimates.png", *estimates))
    return out
