"""Running a sweep into its folder, and re-running one of its trials alone.

::

    from prosthand.sweep import load_sweep, run_sweep, rerun_trial
    outcome = run_sweep(load_sweep("sweep.toml"), "sweep-out", workers=2)   # or scheduler="tcp://host:8786"
    outcome.summary["fraction_all_below_1deg"]
    rerun_trial("sweep-out", 17, "trial-17")   # that trial's full prosthand simulate outputs

The order of a session: the sweep is checked against the hand and the engine started (an
unreachable scheduler is refused before the folder is touched), the folder is opened (see
:mod:`prosthand.sweep.folder`), the trial ids without a row are chunked and run, rows stream into
part files as chunks finish, and at the end the parts are compacted into ``trials.parquet``, the
summary and plots written, and the record marked complete. An interrupt keeps every row written
so far: ``--resume`` runs only the others.
"""

from __future__ import annotations

import functools
import importlib.metadata
import json
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._files import output_path, write_atomic
from ..errors import ConfigError, OutputError
from ..model import Hand, load_hand
from .engine import Engine, WorkerLost
from .folder import RECORD, SweepFolder, read_sweep_record
from .plots import PLOTS, plot_factors, plot_failure_map, plot_worst_histogram
from .report import summarize
from .spec import SweepSpec
from .table import TABLE, PartWriter, compact, done_mask, schema
from .trial import Job, metric_columns, run_chunk

__all__ = ["run_sweep", "rerun_trial", "stored_spec", "SweepOutcome", "sweep_versions", "OUTPUTS", "make_engine"]

OUTPUTS = [TABLE, "summary.json", *PLOTS]
Progress = Callable[[int, int, int, int], None]
"""Called as progress(done, failed, total, retries) after each chunk (done includes earlier sessions')."""


@dataclass(frozen=True)
class SweepOutcome:
    """A finished sweep session. summary: ``summary.json``'s content. folder: The folder. files: The outputs."""

    summary: dict[str, Any]
    folder: Path
    files: list[Path]


def sweep_versions() -> dict[str, str]:
    """Versions of Python and the packages a sweep depends on (stored in the table's metadata)."""
    from ..experiment import package_versions

    out = package_versions()
    for name in ("pyarrow", "dask", "distributed", "scipy"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _urdf_record(hand: Hand) -> str:
    from ..experiment import _urdf_record as record

    return record(hand)


def make_engine(workers: int | None = None, scheduler: str | None = None) -> Engine:
    """The engine: Dask at `scheduler` when one is given (`workers` must then be None), else a local pool."""
    if scheduler is not None:
        if workers is not None:
            raise ConfigError("--workers", "the Dask scheduler's workers run the trials: give --workers or "
                              "--scheduler, not both", workers)
        from .dask_engine import DaskEngine

        return DaskEngine(scheduler)
    from .local import LocalEngine

    return LocalEngine(workers)


def _chunks(todo: np.ndarray, size: int) -> Iterator[tuple[int, ...]]:
    for start in range(0, todo.size, size):
        yield tuple(int(i) for i in todo[start:start + size])


def _chunk_size(todo: int, workers: int) -> int:
    """Small enough to balance the load and lose little to a dead worker, large enough to cost no dispatch."""
    return int(max(1, min(8, todo // (16 * workers))))


def run_sweep(spec: SweepSpec, out: str | os.PathLike[str], *, hand: Hand | None = None, urdf: str | None = None,
              lenient_inertia: bool = False, workers: int | None = None, scheduler: str | None = None,
              engine: Engine | None = None, resume: bool = False, progress: Progress | None = None,
              batch_rows: int = 256, plots: bool = True) -> SweepOutcome:
    """Run `spec`'s trials (those without a row, with `resume`) into the folder `out`.

    Args:
        spec: The sweep (:func:`~prosthand.sweep.load_sweep`). out: Its folder.
        hand, urdf, lenient_inertia: The nominal hand (default: ``load_hand(urdf)``); the workers load
            the same URDF.
        workers: Local worker processes (default: the cores). scheduler: A Dask scheduler's address.
        engine: An engine to use instead (it is closed at the end).
        resume: Continue the sweep the folder holds. progress: See :data:`Progress`.
        batch_rows: Rows per part file (also written every 5 s). plots: Also write the plots.

    Raises:
        ConfigError: A name or value that does not fit the hand. InputError: An unreachable scheduler.
        OutputError: The folder cannot be used (see :mod:`prosthand.sweep.folder`).
    """
    out = output_path(out, "--out")
    hand = load_hand(urdf, lenient_inertia=lenient_inertia) if hand is None else hand
    spec.check(hand)
    urdf_record = _urdf_record(hand)
    job = Job(spec.data, spec.trials, spec.seed, urdf_record, lenient_inertia)
    factor_columns = spec.columns(hand)
    identity = {**spec.identity, "urdf": urdf_record, "lenient_inertia": lenient_inertia}
    versions = sweep_versions()
    metadata = {"identity": identity, "factor_columns": [n for n, _ in factor_columns],
                "joint_names": list(hand.joint_names), "versions": versions}
    table_schema = schema(factor_columns, metric_columns(hand.joint_names), metadata)
    engine = make_engine(workers, scheduler) if engine is None else engine
    with engine, SweepFolder(out, identity, OUTPUTS, resume=resume, metadata={"versions": versions}) as folder:
        done = done_mask(folder.path, spec.trials)
        todo = np.flatnonzero(~done)
        writer = PartWriter(folder.path, table_schema, batch_rows=batch_rows)
        counts = {"done": int(done.sum()), "failed": _failed_so_far(folder.path), "run": 0}
        folder.session(engine=engine.name, workers=engine.workers, trials_run=0, retries=0)
        task = functools.partial(run_chunk, job)
        try:
            for chunk, rows in engine.run(task, _chunks(todo, _chunk_size(todo.size, engine.workers))):
                if isinstance(rows, WorkerLost):
                    rows = [_lost_row(hand, spec, i, rows) for i in chunk]
                writer.add(rows)
                counts["done"] += len(rows)
                counts["run"] += len(rows)
                counts["failed"] += sum(r["status"] != "ok" for r in rows)
                if progress is not None:
                    progress(counts["done"], counts["failed"], spec.trials, engine.retries)
        finally:
            writer.flush()  # every finished row is kept, however the session ends
            folder.session(engine=engine.name, workers=engine.workers, trials_run=counts["run"],
                           retries=engine.retries)
        folder.written(compact(folder.path, table_schema))
        sessions = folder.record["sessions"]
        wall = sum(s.get("wall_time_s") or 0.0 for s in sessions)
        summary = summarize(folder.path, trials=spec.trials, wall_time_s=wall,
                            trials_run=sum(s.get("trials_run") or 0 for s in sessions), engine=engine.name,
                            workers=engine.workers,
                            extra={"seed": spec.seed, "sweep_hash": spec.identity_hash, "sessions": len(sessions),
                                   "retries": sum(s.get("retries") or 0 for s in sessions),
                                   "this_session": {"trials_run": counts["run"],
                                                    "wall_time_s": sessions[-1]["wall_time_s"]},
                                   "table": TABLE, "versions": versions})
        written = [folder.path / TABLE]
        if plots:
            for name, plot in zip(PLOTS, (plot_worst_histogram, plot_factors, plot_failure_map)):
                plot(folder.path, folder.path / name)
                written.append(folder.written(folder.path / name))
        summary_bytes = (json.dumps(summary, indent=2) + "\n").encode()
        written.append(folder.written(write_atomic(folder.path / "summary.json", summary_bytes)))
        folder.complete()
    return SweepOutcome(summary, folder.path, written + [folder.path / RECORD])


def _failed_so_far(folder: Path) -> int:
    from .table import read_columns

    status = read_columns(folder, ["status"])["status"]
    return int(np.count_nonzero(status != "ok"))


def _lost_row(hand: Hand, spec: SweepSpec, trial_id: int, lost: WorkerLost) -> dict[str, Any]:
    trial = spec.trial(hand, trial_id)
    return {"trial": trial_id, "seed": trial.seed, "status": "failed", **trial.factors,
            "reason": f"the worker died while running this trial ({lost.attempts} attempts; {lost.detail})",
            "worker": ""}


def stored_spec(folder: str | os.PathLike[str]) -> tuple[SweepSpec, dict[str, Any]]:
    """The sweep a folder holds, rebuilt from its record (and the record).

    Raises:
        OutputError: No sweep record in `folder`.
    """
    folder = output_path(folder, "--rerun")
    record = read_sweep_record(folder)
    if record is None:
        raise OutputError(f"{folder} holds no sweep (no {RECORD}); give the --out folder of a prosthand sweep")
    identity = record["identity"]
    spec = SweepSpec.from_dict(identity["spec"], source=str(folder / RECORD), trials=identity["trials"],
                               seed=identity["seed"])
    return spec, record


def rerun_trial(folder: str | os.PathLike[str], trial_id: int, out: str | os.PathLike[str], *,
                hand: Hand | None = None, **simulate_options: Any):
    """Re-run trial `trial_id` of the sweep in `folder` alone, writing its full ``prosthand simulate``
    outputs into `out` (:func:`prosthand.outputs.simulate_to_folder`; `simulate_options` go to it).

    Returns:
        The :class:`~prosthand.outputs.FolderRun`.

    Raises:
        OutputError: `folder` holds no sweep; `out` cannot be used. ConfigError: `trial_id` out of range.
    """
    from ..outputs import simulate_to_folder

    spec, record = stored_spec(folder)
    identity = record["identity"]
    if hand is None:
        hand = load_hand(identity.get("urdf") or None, lenient_inertia=bool(identity.get("lenient_inertia")))
    trial = spec.trial(hand, trial_id)
    return simulate_to_folder(hand, trial.config, out, **simulate_options)

