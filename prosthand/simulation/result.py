"""Simulation results: time histories, per-joint metrics, and their files.

:class:`SimulationResult` is frozen; ``save`` writes ``.npz`` (arrays plus the
metadata as JSON) and ``to_csv`` a CSV of the time histories, both atomically
(a temporary file in the same folder, then ``os.replace``), so an interrupt never
leaves a half-written file.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._deprecation import renamed, renamed_keywords
from ..errors import InputError
from .._files import write_atomic
from .._reading import read_npz
from .._arrays import jsonable

__all__ = ["SimulationResult", "JointMetrics", "ERROR_BOUND_DEG", "MAX_RESULTS_BYTES", "MAX_RESULTS_INFLATED"]

MAX_RESULTS_BYTES = 2**30
"""Largest results file read back (:meth:`SimulationResult.load`, ``scene --from``), bytes (a 20 s run
writes a few MB; ``prosthand simulate`` caps a run's result arrays at
:data:`prosthand.simulation.simulator.MAX_ARRAY_BYTES`, 1 GiB, so anything it writes fits)."""
MAX_RESULTS_INFLATED = 2 * MAX_RESULTS_BYTES
"""Budget on the arrays' uncompressed sizes in a results file, bytes (each and in total)."""
_KEYS = ("t", "q", "v", "q_desired", "q_dot_desired", "tau", "state", "true_state", "tau_peak", "joint_names",
         "state_names", "digits", "metadata", "qd", "qd_dot")  # qd, qd_dot: the reference in earlier releases' files

ERROR_BOUND_DEG = 1.0  # the paper's claim: every joint's error below 1 degree after convergence


@dataclass(frozen=True)
class JointMetrics:
    """Tracking metrics of one joint (degrees for people, as in the paper's figures).

    Attributes:
        name, digit: Joint and digit names.
        max_abs_err_after_deg: max |e| over t >= t0 + ``after_s``, deg (``None`` for a shorter run).
        settle_time_s: Time after t0 from which |e| stays below the bound (1 deg) (``None`` if it never does).
        rms_err_deg: RMS of e over the whole run, deg.
        peak_torque_Nm: max |tau|, N m.
        after_s: The time after t0 from which ``max_abs_err_after_deg`` is taken, s
            (``SimulationResult.metrics(after=...)``, default 1 s).

    ``max_abs_err_after_1s_deg`` is the deprecated name of ``max_abs_err_after_deg`` (it was the
    error after ``after_s`` whatever that was).
    """

    name: str
    digit: str
    max_abs_err_after_deg: float | None
    settle_time_s: float | None
    rms_err_deg: float
    peak_torque_Nm: float
    after_s: float = 1.0

    max_abs_err_after_1s_deg = renamed("max_abs_err_after_1s_deg", "max_abs_err_after_deg", "JointMetrics")


@dataclass(frozen=True)
class SimulationResult:
    """A closed-loop run.

    Attributes:
        t: (N,) time, s.
        q, v: (N, nv) joint angles (rad) and speeds (rad/s) of the plant.
        q_desired, q_dot_desired: (N, nv) the reference, rad and rad/s (``qd``, ``qd_dot``: their
            deprecated names, read-only attributes and constructor keywords, with a DeprecationWarning).
        tau: (N, nv) commanded torque (after saturation, before the disturbance), N m.
        tau_peak: (nv,) largest |tau| over every integration step (not only the output grid,
            which a transient of a few ms falls between), N m; empty for old files.
        state: (N, ns) the controller's internal state (the parameter estimate).
        joint_names: nv names; digits: digit -> joint indices; state_names: ns names.
        true_state: (ns,) the true value of the estimated parameters, or empty.
        metadata: JSON-able description (configuration, versions, seed, integrator, timings).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_desired: np.ndarray
    q_dot_desired: np.ndarray
    tau: np.ndarray
    state: np.ndarray
    joint_names: list[str]
    digits: dict[str, tuple[int, ...]]
    state_names: list[str]
    true_state: np.ndarray = field(default_factory=lambda: np.zeros(0))
    metadata: dict[str, Any] = field(default_factory=dict)
    tau_peak: np.ndarray = field(default_factory=lambda: np.zeros(0))

    qd = renamed("qd", "q_desired", "SimulationResult")
    qd_dot = renamed("qd_dot", "q_dot_desired", "SimulationResult")

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], plan, hand, controller, metadata: dict, *,
                    true_state=None, tau_peak=None) -> "SimulationResult":
        """Build from the simulator's histories (keys t, q, v, tau, state) and the plan."""
        t = arrays["t"]
        q_desired, q_dot_desired, _ = plan.sample(t) if t.size else (np.zeros((0, hand.nv)),) * 3
        return cls(t=t, q=arrays["q"], v=arrays["v"], q_desired=np.asarray(q_desired),
                   q_dot_desired=np.asarray(q_dot_desired),
                   tau=arrays["tau"], state=arrays["state"], joint_names=list(hand.joint_names),
                   digits=dict(hand.digits), state_names=list(controller.state_names),
                   true_state=np.zeros(0) if true_state is None else np.asarray(true_state, dtype=float),
                   metadata=metadata, tau_peak=np.zeros(0) if tau_peak is None else np.asarray(tau_peak))

    # metrics --------------------------------------------------------------------------------------
    @property
    def error(self) -> np.ndarray:
        """(N, nv) tracking error e = q_desired - q, rad."""
        return self.q_desired - self.q

    def digit_of(self, index: int) -> str:
        return next(d for d, idx in self.digits.items() if index in idx)

    def metrics(self, *, after: float = 1.0, bound_deg: float = ERROR_BOUND_DEG) -> list[JointMetrics]:
        """Per-joint :class:`JointMetrics`, in digit order, on the output grid (peak torque over every step).

        Args:
            after: ``max_abs_err_after_deg`` is the largest error from t0 + `after` on, s (stored as
                ``after_s``).
            bound_deg: The settle bound, deg.
        """
        err = np.degrees(np.abs(self.error))
        t_rel = self.t - self.t[0]
        late = t_rel >= after - 1e-12
        out = []
        for i in (i for idx in self.digits.values() for i in idx):
            above = np.flatnonzero(err[:, i] >= bound_deg)
            if above.size == 0:
                settle: float | None = 0.0
            elif above[-1] + 1 < len(self.t):
                settle = float(t_rel[above[-1] + 1])
            else:
                settle = None
            out.append(JointMetrics(
                name=self.joint_names[i], digit=self.digit_of(i),
                max_abs_err_after_deg=float(err[late, i].max()) if late.any() else None,
                settle_time_s=settle, rms_err_deg=float(np.sqrt(np.mean(err[:, i] ** 2))),
                peak_torque_Nm=float(max(np.abs(self.tau[:, i]).max(), *self.tau_peak[i:i + 1])),
                after_s=float(after)))
        return out

    def all_below(self, *, after: float = 1.0, bound_deg: float = ERROR_BOUND_DEG) -> bool | None:
        """Every joint's |e| below `bound_deg` for t >= t0 + `after` (``None`` when the run is shorter)."""
        worst = [m.max_abs_err_after_deg for m in self.metrics(after=after, bound_deg=bound_deg)]
        return None if None in worst else all(w < bound_deg for w in worst)

    # files ----------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the result as ``.npz`` (atomically). Keys: t, q, v, q_desired, q_dot_desired, tau, state,
        true_state, tau_peak, joint_names, state_names, digits (JSON), metadata (JSON), urdf. (Files of
        earlier releases have ``qd``, ``qd_dot`` for the reference: :meth:`load` reads both.)"""
        buf = io.BytesIO()
        np.savez_compressed(
            buf, t=self.t, q=self.q, v=self.v, q_desired=self.q_desired, q_dot_desired=self.q_dot_desired,
            tau=self.tau, state=self.state,
            true_state=self.true_state, tau_peak=self.tau_peak, joint_names=np.array(self.joint_names),
            state_names=np.array(self.state_names, dtype=str),
            digits=np.array(json.dumps({d: list(i) for d, i in self.digits.items()})),
            metadata=np.array(json.dumps(self.metadata, default=jsonable)),
            urdf=np.array(str(self.metadata.get("urdf", ""))))
        return write_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "SimulationResult":
        """Read a file written by :meth:`save`.

        The file is checked before anything is loaded, as ``scene --from`` checks it
        (:func:`prosthand._reading.read_npz`: a regular file of at most :data:`MAX_RESULTS_BYTES`,
        ``NAME.npy`` members only, sizes and headers consistent, no pickles).

        Raises:
            InputError: The file is missing, too large, or not a prosthand result.
        """
        def bad(message: str) -> InputError:
            return InputError("path", f"{path} {message}; expected a prosthand simulation result", str(path))

        z = read_npz(path, _KEYS, max_bytes=MAX_RESULTS_BYTES, max_inflated=MAX_RESULTS_INFLATED, fail=bad,
                     what="results files")
        try:
            old = "q_desired" not in z  # a file of an earlier release: the reference under qd, qd_dot
            return cls(t=z["t"], q=z["q"], v=z["v"], q_desired=z["qd" if old else "q_desired"],
                       q_dot_desired=z["qd_dot" if old else "q_dot_desired"], tau=z["tau"],
                       state=z["state"], joint_names=[str(n) for n in z["joint_names"]],
                       digits={d: tuple(i) for d, i in json.loads(str(z["digits"])).items()},
                       state_names=[str(n) for n in z["state_names"]], true_state=z["true_state"],
                       metadata=json.loads(str(z["metadata"])), tau_peak=z.get("tau_peak", np.zeros(0)))
        except (KeyError, ValueError, TypeError, AttributeError) as exc:
            raise bad(f"lacks or mangles a key ({type(exc).__name__}: {exc})") from None

    @classmethod
    def load_run(cls, path: str | Path) -> "SimulationResult":
        """Read a run: an output folder of ``prosthand simulate`` (its ``results.npz``) or a file :meth:`save` wrote.

        Raises:
            InputError: A folder without ``results.npz``, or a file that is not a prosthand result.
        """
        folder = Path(path)
        if folder.is_dir():
            if not (folder / "results.npz").is_file():
                raise InputError("path", f"{folder} holds no results.npz (expected an output folder of prosthand "
                                 f"simulate, or a results .npz file)", str(path))
            return cls.load(folder / "results.npz")
        return cls.load(path)

    # plots ----------------------------------------------------------------------------------------
    def plot(self, kind: str = "errors", digit: str | None = None, ax=None, **options: Any):
        """Plot this run (python-control style): ``result.plot("angles", digit="little", hand=hand)``.

        Args:
            kind: "errors", "angles", "torques" or "estimates" (:mod:`prosthand.plots`' plot_<kind>).
            digit: One digit, or ``None`` for every digit (one row of panels each).
            ax: A matplotlib Axes, or a sequence of them (see the plot function), instead of a new figure.
            options: Passed on: path (saved, format from the suffix), figsize, column, hand or limits,
                time_scale, decimate, title, dpi; estimates for "estimates".

        Returns:
            The matplotlib Figure.

        Raises:
            InputError: An unknown kind or digit, or a bad option (see the plot function).
        """
        from ..plots import plot_result

        return plot_result(self, kind, digit=digit, ax=ax, **options)

    def to_csv(self, path: str | Path) -> Path:
        """Write the time histories as CSV (atomically), the run described in its first lines.

        Two comment lines (starting with ``# ``) come first: what the file holds and how to read it,
        then ``# run: {...}``, one line of JSON with the run's ``config`` (``SimulateConfig.to_dict()``,
        which ``prosthand.config.from_dict`` reads back), ``versions``, ``seed``, ``commit`` (``null``
        outside a git checkout of prosthand) and ``urdf`` ("" for the embedded hand), each ``null``
        when the metadata lacks it. Then the column row (quoted by the csv module's rules, so that a
        joint name holding a comma stays one column) and one row per time, ``%.10g``. The columns:
        ``t_s``, then per joint, in ``joint_names`` order, grouped by quantity: ``q_rad_<joint>``,
        ``q_desired_rad_<joint>``, ``q_dot_rad_s_<joint>``, ``q_dot_desired_rad_s_<joint>``,
        ``error_rad_<joint>`` (desired minus actual) and ``tau_Nm_<joint>`` (rad, rad/s and N m; m and
        m/s for a prismatic joint). ``numpy.loadtxt(path, delimiter=",", skiprows=3)`` or
        ``pandas.read_csv(path, skiprows=2)`` reads it (the first line gives the counts).

        Returns:
            The path written.

        Raises:
            OSError: The file cannot be written (nothing is left behind).
        """
        columns, table = self._history_table()
        return _write_csv(path, columns, table, "time histories of one run", self.metadata)

    def estimates_to_csv(self, path: str | Path, *, rate: float | None = None, digits: int = 10) -> Path:
        """Write t (s) and the controller's internal state (parameter estimates, SI) as CSV (atomically).

        The same header as :meth:`to_csv` (two comment lines, the run's JSON on the second), then the
        columns ``t_s`` and ``state_names``.

        Args:
            path: The file.
            rate: Rows per second, Hz: every k-th time of the result's grid with k the grid's rate over
                `rate` rounded (at least 1), and always the last one; ``None``: every time. ``prosthand
                simulate`` writes 10 Hz: 140 estimates at the grid's rate were most of an output folder,
                and the full history is in ``results.npz``.
            digits: Significant digits per number, 1 to 17 (7 is float32's precision).

        Returns:
            The path written.

        Raises:
            InputError: `rate` not a positive finite number, `digits` not an integer in [1, 17].
        """
        rows = _every(self.t, rate)
        if isinstance(digits, bool) or not isinstance(digits, (int, np.integer)) or not 1 <= digits <= 17:
            raise InputError("digits", f"expected an integer from 1 to 17 (significant digits), got {digits!r}",
                             digits)
        return _write_csv(path, ["t_s"] + self.state_names, np.column_stack([self.t[rows], self.state[rows]]),
                          "the controller's state (parameter estimates, SI) over time", self.metadata,
                          fmt=f"%.{int(digits)}g")

    def to_dataframe(self):
        """The time histories as a ``pandas.DataFrame``: the columns of :meth:`to_csv`, one row per time.

        ``DataFrame.attrs["run"]`` holds the run's description (config, versions, seed, commit, urdf).
        pandas is optional: prosthand does not depend on it.

        Returns:
            A DataFrame of N rows and 1 + 6 nv columns.

        Raises:
            InputError: pandas is not installed.
        """
        try:
            import pandas
        except ImportError:
            raise InputError("pandas", "SimulationResult.to_dataframe needs pandas, which is not installed "
                             "(pip install pandas; to_csv and the arrays t, q, ... need nothing more)") from None
        columns, table = self._history_table()
        frame = pandas.DataFrame(table, columns=columns)
        frame.attrs["run"] = _run_description(self.metadata)
        return frame

    def _history_table(self) -> tuple[list[str], np.ndarray]:
        """The columns of :meth:`to_csv` and their (N, 1 + 6 nv) values."""
        quantities = (("q_rad", self.q), ("q_desired_rad", self.q_desired), ("q_dot_rad_s", self.v),
                      ("q_dot_desired_rad_s", self.q_dot_desired), ("error_rad", self.error), ("tau_Nm", self.tau))
        columns = ["t_s"] + [f"{kind}_{name}" for kind, _ in quantities for name in self.joint_names]
        return columns, np.column_stack([self.t, *(values for _, values in quantities)])


SimulationResult.__init__ = renamed_keywords({"qd": "q_desired", "qd_dot": "q_dot_desired"})(SimulationResult.__init__)

_RUN_KEYS = ("config", "versions", "seed", "commit", "urdf")  # what identifies a run, in summary.json too


def _run_description(metadata: dict[str, Any]) -> dict[str, Any]:
    """The keys of `metadata` that identify a run (``None`` for a missing one)."""
    return {key: metadata.get(key) for key in _RUN_KEYS}


def _every(t: np.ndarray, rate: float | None) -> np.ndarray:
    """Indices of the rows of the uniform grid `t` at about `rate` Hz (every k-th, the last one always)."""
    if rate is None or t.size < 2:
        return np.arange(t.size)
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)) \
            or not np.isfinite(rate) or rate <= 0:
        raise InputError("rate", f"expected a positive number of rows per second (Hz), got {rate!r}", rate)
    spacing = float(t[-1] - t[0]) / (t.size - 1)
    k = max(1, int(round(1.0 / (rate * spacing)))) if spacing > 0 else 1
    rows = np.arange(0, t.size, k)
    return rows if rows[-1] == t.size - 1 else np.append(rows, t.size - 1)


def _write_csv(path: str | Path, columns: list[str], table: np.ndarray, what: str,
               metadata: dict[str, Any], *, fmt: str = "%.10g") -> Path:
    """Two comment lines (what the file holds, the run as one line of JSON), a header row (names quoted by
    the csv module's rules, so that a joint name holding a comma, a quote or a line break stays one column)
    and the numbers, in `fmt`."""
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow(columns)
    column_lines = header.getvalue().count("\n")  # more than 1 only for a name holding a line break
    run = json.dumps(_run_description(metadata), default=jsonable)  # one line: \n is escaped
    buf = io.StringIO()
    buf.write(f"# prosthand: {what}; comment lines, then a row of column names: read with numpy.loadtxt(path, "
              f'delimiter=",", skiprows={2 + column_lines}) or pandas.read_csv(path, skiprows=2)\n')
    buf.write(f"# run: {run}\n")
    buf.write(header.getvalue())
    np.savetxt(buf, table, fmt=fmt, delimiter=",")
    return write_atomic(path, buf.getvalue().encode())
