"""prosthand sweep on a real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes on localhost.

The same trials give the same rows on Dask as on one core (to the last digit), and a worker killed
mid-sweep costs retries, not trials.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pyarrow.parquet as pq
import pytest

distributed = pytest.importorskip("distributed", reason="the Dask engine needs dask[distributed]")

from prosthand import load_hand  # noqa: E402
from prosthand.sweep import SweepSpec, run_sweep  # noqa: E402
from prosthand.sweep.table import TABLE  # noqa: E402
from prosthand.sweep.trial import run_trial  # noqa: E402

CHEAP = {"simulation": {"duration": 1.2, "tolerance": 1e-2, "output_rate": 100.0}}
SWEEP = {"base": CHEAP, "mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0}}}
VOLATILE = ("wall_time_s", "worker")


@pytest.fixture
def cluster():
    """A scheduler and two single-threaded workers on a random free port; every process killed at the end."""
    from prosthand.sweep.dask_engine import local_cluster

    with local_cluster(2) as (address, workers):
        yield address, workers


def _rows(folder: Path) -> dict[int, dict]:
    rows = pq.read_table(folder / TABLE).to_pylist()
    out = {r["trial"]: {k: v for k, v in r.items() if k not in VOLATILE} for r in rows}
    assert len(out) == len(rows), "a trial id appears twice"
    return out


def test_dask_gives_the_rows_of_one_core_and_a_killed_worker_costs_no_trial(cluster, tmp_path):
    address, workers = cluster
    trials = 24
    spec = SweepSpec.from_dict(SWEEP, trials=trials)
    killed = []

    def kill_one_worker(done: int, failed: int, total: int, retries: int) -> None:
        if done >= 4 and not killed:  # mid-sweep: its tasks in flight go back to the scheduler
            os.killpg(workers[0].pid, signal.SIGKILL)
            killed.append(done)

    outcome = run_sweep(spec, tmp_path / "dask", scheduler=address, progress=kill_one_worker, plots=False)
    assert killed and killed[0] < trials
    assert outcome.summary["engine"] == "dask" and outcome.summary["workers"] == 2
    assert outcome.summary["completed"] == trials and outcome.summary["failed"] == 0
    rows = _rows(tmp_path / "dask")
    assert sorted(rows) == list(range(trials))
    hand = load_hand()
    for trial_id in range(trials):  # one core, in this process: the same row to the last digit
        assert rows[trial_id] == {k: v for k, v in run_trial(hand, spec, trial_id).items() if k not in VOLATILE}


def test_a_scheduler_without_workers_is_refused(tmp_path):
    from prosthand.errors import InputError
    from prosthand.sweep.dask_engine import DaskEngine, local_cluster

    with local_cluster(0) as (address, _):
        with pytest.raises(InputError, match=f"the Dask scheduler at {address} has no worker after 2 s"):
            DaskEngine(address, workers_timeout=2.0)
