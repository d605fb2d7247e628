"""Running trials where the work is done: one hand and one plan per worker, one row per trial, no files.

:func:`run_chunk` is the task every engine sends to its workers: a :class:`Job` (the sweep's
stored form, picklable and small) and a list of trial ids. A worker keeps, per thread, the hand
it loaded, the sweeps it has parsed and the plans it has built (keyed by the ``[plan]`` table),
so that a trial costs its simulation and little else: the plan's inverse kinematics and the
sampling of its reference table are done once per worker. A trial that fails (any
:class:`~prosthand.errors.ProsthandError`, a fault of the integrator, a non-finite metric, even a
bug) becomes a ``failed`` row with a one-line reason; nothing a trial does stops the sweep.
"""

from __future__ import annotations

import json
import math
import os
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import ProsthandError

__all__ = ["Job", "run_chunk", "run_trial", "pin_blas_threads", "blas_threads_pinned", "BLAS_THREAD_VARIABLES", "metric_columns"]

BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                         "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")
"""Read by the BLAS libraries when they load: set to 1 in a worker's environment before numpy is imported
(the trials are small dense problems; a worker per core is the parallelism)."""


def pin_blas_threads() -> dict[str, str | None]:
    """Set every :data:`BLAS_THREAD_VARIABLES` to "1" in ``os.environ``; returns the old values (None: unset)."""
    old = {name: os.environ.get(name) for name in BLAS_THREAD_VARIABLES}
    for name in BLAS_THREAD_VARIABLES:
        os.environ[name] = "1"
    return old


@contextmanager
def blas_threads_pinned() -> Iterator[None]:
    """Within the block, ``os.environ`` has every BLAS thread variable at 1 (for the processes started in it)."""
    saved = pin_blas_threads()
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@dataclass(frozen=True)
class Job:
    """What a worker needs to run trials of a sweep (plain data: it travels to other machines).

    Attributes:
        spec: The sweep's stored form (``SweepSpec.data``). trials, seed: Its count and seed.
        urdf: The hand's URDF path ("" for the embedded hand). lenient_inertia: As ``load_hand``'s.
    """

    spec: dict[str, Any]
    trials: int
    seed: int
    urdf: str = ""
    lenient_inertia: bool = False

    @property
    def key(self) -> str:
        return json.dumps([self.spec, self.trials, self.seed, self.urdf, self.lenient_inertia], sort_keys=True)


class _CachedPlan:
    """A plan whose ``sample`` remembers its first large request (the reference table's knots).

    ``simulate`` tabulates the plan on the same knots in every trial of a sweep; the plan's
    inverse kinematics then runs once per worker. The arrays returned are copies of the ones
    first computed, so a trial gives exactly the numbers of a fresh plan.
    """

    def __init__(self, plan: Any) -> None:
        self._plan = plan
        self._key: bytes | None = None
        self._value: tuple[np.ndarray, ...] | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plan, name)

    def sample(self, t):
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 2:
            return self._plan.sample(t)
        key = t.tobytes()
        if key != self._key:
            self._key, self._value = key, tuple(np.array(x, dtype=float) for x in self._plan.sample(t))
        return tuple(x.copy() for x in self._value)


class _Worker:
    """A worker thread's state: the hand, the parsed sweeps, the plans built."""

    def __init__(self) -> None:
        self.hands: dict[tuple[str, bool], Any] = {}
        self.specs: dict[str, Any] = {}
        self.plans: dict[str, _CachedPlan] = {}


_local = threading.local()


def _worker() -> _Worker:
    state = getattr(_local, "state", None)
    if state is None:
        state = _local.state = _Worker()
    return state


def _hand_and_spec(job: Job):
    from ..model import load_hand
    from .spec import SweepSpec

    state = _worker()
    hand_key = (job.urdf, job.lenient_inertia)
    if hand_key not in state.hands:
        state.hands[hand_key] = load_hand(job.urdf or None, lenient_inertia=job.lenient_inertia)
    if job.key not in state.specs:
        if len(state.specs) > 8:
            state.specs.clear()
        state.specs[job.key] = SweepSpec.from_dict(job.spec, trials=job.trials, seed=job.seed)
    return state.hands[hand_key], state.specs[job.key], state


def metric_columns(joint_names: list[str]) -> list[str]:
    """The per-joint metric columns, joint by joint: max |e| after 1 s (deg), settle time (s), peak |tau| (N m)."""
    return [f"{metric}.{name}" for name in joint_names
            for metric in ("max_abs_err_after_1s_deg", "settle_time_s", "peak_torque_Nm")]


def run_chunk(job: Job, trial_ids: list[int]) -> list[dict[str, Any]]:
    """Run the trials `trial_ids` of `job`; one row (a dict of the table's columns) per trial, in order."""
    hand, spec, state = _hand_and_spec(job)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    return [run_trial(hand, spec, int(i), plans=state.plans, worker=worker) for i in trial_ids]


def run_trial(hand, spec, trial_id: int, *, plans: dict | None = None, worker: str = "") -> dict[str, Any]:
    """One trial as a table row: id, seed, status and reason, the sampled factors, the metrics.

    Args:
        hand: The nominal :class:`~prosthand.Hand`. spec: The :class:`~prosthand.sweep.SweepSpec`.
        trial_id: In [0, spec.trials). plans: A cache of plans by ``[plan]`` table (None: no cache).
        worker: Where it ran (host:pid), for the row.

    Returns:
        The row: ``status`` "ok" or "failed" (then ``reason`` says why in one line and the metrics are
        None); metrics from the run's summary (``prosthand simulate --json``'s numbers).
    """
    from ..experiment import assemble
    from ..outputs import summary

    started = time.perf_counter()
    trial = spec.trial(hand, trial_id)
    row: dict[str, Any] = {"trial": trial_id, "seed": trial.seed, "status": "ok", "reason": None, **trial.factors}
    try:
        experiment = assemble(hand, trial.config)
        if plans is not None:
            key = json.dumps(trial.config.plan, sort_keys=True) + experiment.scenario
            if key not in plans:
                plans[key] = _CachedPlan(experiment.plan)
            experiment = replace(experiment, plan=plans[key])
        result = experiment.run().result
        config = trial.config
        info = summary(result, experiment.scenario, config.controller,
                       config.params if config.controller == "adaptive" else None)
        row.update(_metrics(info))
    except ProsthandError as exc:
        row.update(status="failed", reason=_one_line(str(exc)))
    except Exception as exc:  # a bug or a numerical library's error: the trial fails, the sweep goes on
        row.update(status="failed", reason=_one_line(f"internal error: {type(exc).__name__}: {exc}"))
    row["wall_time_s"] = time.perf_counter() - started
    row["worker"] = worker
    return row


def _metrics(info: dict[str, Any]) -> dict[str, Any]:
    """The row's metric columns from a run's summary (an error if one is missing or not finite)."""
    out: dict[str, Any] = {}
    worst, worst_joint = -math.inf, None
    for joint in info["joints"]:
        late = joint["max_abs_err_after_1s_deg"]
        for metric in ("max_abs_err_after_1s_deg", "settle_time_s", "peak_torque_Nm"):
            value = joint[metric]
            if value is not None and not math.isfinite(value):
                raise ProsthandError(f"{metric} of {joint['name']} is {value}")
            out[f"{metric}.{joint['name']}"] = value
        if late is not None and late > worst:
            worst, worst_joint = late, joint["name"]
    out.update(worst_deg=None if worst_joint is None else worst, worst_joint=worst_joint,
               all_below_1deg=info["all_below_1deg_after_1s"], steps=info["steps"])
    return out


def _one_line(text: str) -> str:
    line = text.strip().splitlines()[0] if text.strip() else "failed"
    return line if len(line) <= 500 else line[:497] + "..."
