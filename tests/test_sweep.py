"""prosthand sweep: distributions, pure trials, the Parquet table, resume after SIGKILL, dead workers, bad input.

The trials are cheap on purpose (1.2 s of the paper's scenario at a loose tolerance, about 0.06 s each):
what is tested is the sweep's machinery, not the controller.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pyarrow.parquet as pq
import pytest
from scipy import stats

from prosthand.config import from_dict, to_toml
from prosthand import load_hand
from prosthand.errors import ConfigError, OutputError
from prosthand.simulation import Perturbation, perturbed_hand
from prosthand.sweep import Distribution, LocalEngine, SweepSpec, WorkerLost, load_sweep, rerun_trial, run_sweep
from prosthand.sweep.table import TABLE, part_files
from prosthand.sweep.trial import run_trial

ROOT = Path(__file__).resolve().parents[1]
CHEAP = {"simulation": {"duration": 1.2, "tolerance": 1e-2, "output_rate": 100.0}}
SWEEP = {"base": CHEAP, "mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0}}}
VOLATILE = ("wall_time_s", "worker")  # where and how fast a trial ran: everything else is the trial's


def cheap_spec(trials: int = 8, **more) -> SweepSpec:
    return SweepSpec.from_dict({**SWEEP, **more}, trials=trials)


def rows_by_trial(folder: Path) -> dict[int, dict]:
    rows = pq.read_table(folder / TABLE).to_pylist()
    out = {r["trial"]: {k: v for k, v in r.items() if k not in VOLATILE} for r in rows}
    assert len(out) == len(rows), "a trial id appears twice"
    return out


# distributions and trials ---------------------------------------------------------------------------------
@pytest.mark.parametrize("data,reference", [
    ({"dist": "uniform", "low": 0.5, "high": 2.0}, stats.uniform(0.5, 1.5)),
    ({"dist": "log-uniform", "low": 0.1, "high": 10.0}, stats.loguniform(0.1, 10.0)),
    ({"dist": "normal", "mean": 1.0, "std": 0.3, "low": 0.6, "high": 1.2},
     stats.truncnorm((0.6 - 1.0) / 0.3, (1.2 - 1.0) / 0.3, loc=1.0, scale=0.3)),
])
def test_distributions_draw_their_law(data, reference):
    dist = Distribution.parse("x", data, (0.0, math.inf), "a factor")
    rng = np.random.default_rng(7)
    x = np.array([dist.draw(rng) for _ in range(4000)])
    assert x.min() >= data["low"] and x.max() <= data["high"]
    assert stats.kstest(x, reference.cdf).pvalue > 1e-3  # the law scipy computes, independently
    assert Distribution.parse("x", dist.to_dict(), (0.0, math.inf), "") == dist


def test_a_trial_is_a_pure_function_of_seed_and_id_and_maps_to_its_configuration(hand):
    spec = cheap_spec(50, com_shift={"index_distal": [0.0, {"dist": "uniform", "low": -2e-3, "high": 2e-3}, 0.0]},
                      gains={"Lambda": {"dist": "log-uniform", "low": 5.0, "high": 20.0}})
    a, b = spec.trial(hand, 17), spec.trial(hand, 17)
    assert a == b and a != spec.trial(hand, 18)
    assert a.config.gains.Lambda == a.factors["gains.Lambda"]
    pert = a.config.plant.perturbation
    for body in hand.body_names:
        assert pert.mass_scale[body] == a.factors[f"mass_scale.{body}"]
    assert pert.com_shift["index_distal"] == (0.0, a.factors["com_shift.index_distal.y"], 0.0)
    # each factor has its own stream: adding factors leaves the others' draws as they were
    plain = cheap_spec(50).trial(hand, 17)
    assert {k: v for k, v in a.factors.items() if k.startswith("mass_scale.")} == plain.factors
    # another seed, other draws
    assert SweepSpec.from_dict(SWEEP, trials=50, seed=1).trial(hand, 17).factors != plain.factors


def test_specific_names_win_and_fixed_factors_are_not_columns(hand):
    spec = SweepSpec.from_dict({**SWEEP, "mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0},
                                                         "thumb": 3.0, "index_distal": 0.25}}, trials=3)
    trial = spec.trial(hand, 1)
    scales = trial.config.plant.perturbation.mass_scale
    assert scales["thumb_proximal"] == scales["thumb_distal"] == 3.0 and scales["index_distal"] == 0.25
    assert "mass_scale.thumb_proximal" not in trial.factors and trial.factors["mass_scale.thumb"] == 3.0
    assert [n for n, _ in spec.columns(hand)] == list(trial.factors)


def test_drawn_factors_replace_the_bases_for_their_bodies_only(hand):
    spec = SweepSpec.from_dict({"base": {"plant": {"mass_scale": {"little": 2.0}}},
                                "mass_scale": {"thumb": {"dist": "uniform", "low": 0.5, "high": 1.0}},
                                "inertia_scale": {"index_distal": 3.0}}, trials=2)
    trial = spec.trial(hand, 1)
    pert = trial.config.plant.perturbation
    thumb = trial.factors["mass_scale.thumb"]
    expected = {b: 2.0 if b.startswith("little") else thumb if b.startswith("thumb") else 1.0 for b in hand.body_names}
    assert pert.mass_scale == expected
    assert pert.inertia_scale == {**expected, "index_distal": 3.0}  # the others' inertia follows their mass


def test_the_default_sweep_is_the_throughput_target():
    spec = load_sweep(None)
    assert spec.trials == 1000 and spec.base.controller == "adaptive" and spec.base.params == "standard"
    assert spec.data["mass_scale"] == {"each_body": {"dist": "uniform", "low": 0.5, "high": 2.0}}
    assert "inertia_scale" not in spec.data and spec.base.plant.perturbation.inertia_scale is None  # as the mass


def test_controller_names_are_the_configurations(hand):
    from prosthand import config

    spec = SweepSpec.from_dict({**SWEEP, "controller": list(config.CONTROLLERS)}, trials=40)
    seen = {spec.trial(hand, i).config.controller for i in range(40)}
    assert seen == set(config.CONTROLLERS)


# the centre-of-mass shift of the plant --------------------------------------------------------------------
def test_a_com_shift_moves_the_first_moment_and_keeps_the_inertia_about_the_centre(hand):
    shift = (0.003, -0.002, 0.001)
    plant = perturbed_hand(hand, Perturbation(mass_scale={"thumb": 2.0}, com_shift={"index_distal": shift}))
    k = hand.body_names.index("index_distal")
    old, new = hand.model.inertias[k + 1], plant.model.inertias[k + 1]
    np.testing.assert_allclose(new.lever, np.asarray(old.lever) + shift, rtol=0, atol=1e-15)
    np.testing.assert_allclose(new.inertia, old.inertia, rtol=1e-12, atol=1e-18)  # about the centre of mass
    pi = plant.parameters()[10 * k:10 * k + 10]
    np.testing.assert_allclose(pi[1:4], old.mass * (np.asarray(old.lever) + shift), rtol=1e-12)
    # gravity torque at the distal joint: m g x (c + shift), computed here from the vectors
    q = np.zeros(hand.nv)
    data = plant.model.createData()
    pin.forwardKinematics(plant.model, data, q)
    joint = data.oMi[k + 1]
    arm = joint.rotation @ (np.asarray(old.lever) + shift)
    g = plant.model.gravity.linear
    expected = -np.cross(arm, old.mass * g) @ (joint.rotation @ np.array([0.0, 0.0, 1.0]))
    axis_torque = plant.gravity(q)[k]
    descendants = [j for j in range(hand.nv) if j != k and plant.model.parents[j + 1] == k + 1]
    assert not descendants  # the distal body carries nothing else
    np.testing.assert_allclose(axis_torque, expected, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("shift,match", [({"index_distal": [float("nan"), 0, 0]}, "index_distal"),
                                         ({"index_distal": [2.0, 0, 0]}, "outside"),
                                         ({"index_distal": [0.0, 0.0]}, r"\[x, y, z\]")])
def test_bad_com_shifts_are_refused(shift, match):
    with pytest.raises(ConfigError, match=match):
        Perturbation(com_shift=shift)


def test_an_unknown_body_in_a_com_shift_is_refused(hand):
    with pytest.raises(ConfigError, match="'pinky' is neither a digit"):
        perturbed_hand(hand, Perturbation(com_shift={"pinky": (0.0, 0.0, 0.0)}))


def test_com_shift_round_trips_through_toml_and_the_dump_shows_it():
    config = from_dict({"plant": {"com_shift": {"thumb": [0.0, 0.001, 0.0]}}})
    text = to_toml(config)
    assert any(line.startswith("com_shift = {thumb = [0.0, 0.001, 0.0]}") and "# m, centre-of-mass shift" in line
               for line in text.splitlines())
    assert any(line.startswith("com_shift = {}") for line in to_toml().splitlines())
    import tomllib

    assert from_dict(tomllib.loads(text)) == config


# running sweeps -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory):
    """A sweep of 8 cheap trials on a pool of two processes."""
    out = tmp_path_factory.mktemp("sweep") / "out"
    outcome = run_sweep(cheap_spec(8), out, workers=2)
    return out, outcome


def test_the_table_has_one_row_per_trial_with_factors_metrics_and_versions(pool_sweep, hand):
    out, outcome = pool_sweep
    table = pq.read_table(out / TABLE)
    assert sorted(table.column("trial").to_pylist()) == list(range(8))
    meta = json.loads(table.schema.metadata[b"prosthand.sweep"])
    assert meta["versions"]["pin"] == pin.__version__ and meta["identity"]["trials"] == 8
    names = table.column_names
    for joint in hand.joint_names:
        assert {f"max_abs_err_after_1s_deg.{joint}", f"settle_time_s.{joint}", f"peak_torque_Nm.{joint}"} <= set(names)
    for row in table.to_pylist():
        worst = max(row[f"max_abs_err_after_1s_deg.{j}"] for j in hand.joint_names)
        assert row["status"] == "ok" and row["worst_deg"] == worst
        assert row[f"max_abs_err_after_1s_deg.{row['worst_joint']}"] == worst
    assert not part_files(out)  # compacted


def test_the_summary_has_the_issues_shape_and_agrees_with_the_table(pool_sweep):
    out, outcome = pool_sweep
    summary = json.loads((out / "summary.json").read_text())
    assert {"trials", "completed", "failed", "fraction_all_below_1deg", "worst_deg", "p95_worst_deg", "wall_time_s",
            "trials_per_s", "engine", "workers"} <= set(summary)
    rows = pq.read_table(out / TABLE).to_pylist()
    worst = np.array([r["worst_deg"] for r in rows])
    assert summary["trials"] == 8 and summary["completed"] == 8 and summary["failed"] == 0
    assert summary["engine"] == "local" and summary["workers"] == 2
    assert summary["worst_deg"] == worst.max()
    assert summary["p95_worst_deg"] == pytest.approx(np.percentile(worst, 95), rel=1e-12)
    assert summary["fraction_all_below_1deg"] == np.mean([r["all_below_1deg"] for r in rows])
    for name in ("sweep_worst.png", "sweep_factors.png", "sweep_failures.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"


def test_one_core_and_the_pool_give_the_same_rows_to_the_last_digit(pool_sweep, hand):
    out, _ = pool_sweep
    spec = cheap_spec(8)
    pooled = rows_by_trial(out)
    for trial_id in (0, 5):
        alone = {k: v for k, v in run_trial(hand, spec, trial_id).items() if k not in VOLATILE}
        assert alone == pooled[trial_id]


def test_a_rerun_writes_the_trials_simulate_outputs_with_the_rows_metrics(pool_sweep, tmp_path):
    out, _ = pool_sweep
    row = rows_by_trial(out)[3]
    run = rerun_trial(out, 3, tmp_path / "run", scene=False)
    info = json.loads((tmp_path / "run" / "summary.json").read_text())
    for joint in info["joints"]:
        for metric in ("max_abs_err_after_1s_deg", "settle_time_s", "peak_torque_Nm"):
            assert joint[metric] == row[f"{metric}.{joint['name']}"]
    assert info["steps"] == row["steps"] and run.info["config"]["simulation"]["seed"] == row["seed"]


def test_a_failed_trial_is_a_row_with_its_reason(hand, tmp_path):
    spec = SweepSpec.from_dict({"base": {"simulation": {**CHEAP["simulation"], "max_speed": 0.5}}}, trials=2)
    out = run_sweep(spec, tmp_path / "out", workers=1).folder  # plots of a sweep without a point to show, too
    rows = rows_by_trial(out)
    assert {r["status"] for r in rows.values()} == {"failed"}
    assert all("blow-up" in r["reason"] and "\n" not in r["reason"] for r in rows.values())
    assert json.loads((out / "summary.json").read_text())["failed"] == 2


# nothing lost ---------------------------------------------------------------------------------------------
def test_a_dying_pool_worker_costs_a_retry_not_the_sweep(tmp_path):
    import functools

    from _sweep_tasks import die_once

    task = functools.partial(die_once, str(tmp_path))
    with LocalEngine(2) as engine:
        engine.max_attempts = 2
        results = dict(engine.run(task, [(i,) for i in range(6)]))  # trial 5 kills its worker once
        assert results == {(i,): [{"trial": i}] for i in range(6)} and engine.retries >= 1
        retries = engine.retries
        results = list(engine.run(task, [(4, 6), (7,)]))  # trial 6 kills every worker it meets
    assert sorted(results, key=str) == sorted([((7,), [{"trial": 7}]), ((4,), [{"trial": 4}]),
                                               ((6,), WorkerLost(2, "a worker process died"))], key=str)
    assert engine.retries - retries >= 4  # (4, 6) twice, then 6 alone twice
    import multiprocessing

    assert not multiprocessing.active_children()  # no worker left behind (one would hang the interpreter's exit)


_KILLED_SWEEP = textwrap.dedent("""
    import json, sys
    from prosthand.sweep import SweepSpec, run_sweep
    spec = SweepSpec.from_dict(json.loads(sys.argv[1]), trials=int(sys.argv[2]))
    run_sweep(spec, sys.argv[3], workers=2, batch_rows=3, resume=True)
""")


def test_a_sweep_killed_halfway_resumes_without_losing_or_repeating_a_trial(tmp_path):
    trials = 20
    out = tmp_path / "killed"
    with subprocess.Popen([sys.executable, "-c", _KILLED_SWEEP, json.dumps(SWEEP), str(trials), str(out)],
                          start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) as process:
        try:
            deadline = time.monotonic() + 120
            while len(part_files(out)) < 2 and process.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
        finally:
            os.killpg(process.pid, signal.SIGKILL)  # the sweep and its workers, as a job scheduler kills a job
        process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL, process.stderr.read().decode()[-2000:]
    assert not (out / TABLE).exists()
    kept = sum(pq.ParquetFile(p).metadata.num_rows for p in part_files(out))
    assert 0 < kept < trials  # killed halfway: some rows are written, not all
    record = json.loads((out / "prosthand-sweep.json").read_text())
    assert record["status"] == "running"  # as the kill left it
    ran = []
    outcome = run_sweep(cheap_spec(trials), out, workers=2, resume=True, plots=False,
                        progress=lambda done, failed, total, retries: ran.append(done))
    assert outcome.summary["this_session"]["trials_run"] == trials - kept  # only the missing ones
    resumed = rows_by_trial(out)
    assert sorted(resumed) == list(range(trials))
    spec = cheap_spec(trials)  # a clean run, trial by trial (equal to the pool's: see above)
    hand = load_hand()
    for trial_id in range(trials):
        assert resumed[trial_id] == {k: v for k, v in run_trial(hand, spec, trial_id).items() if k not in VOLATILE}


# bad input ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("data,match", [
    ({"mass_scale": {"each_body": {"dist": "uniform", "low": 2.0, "high": 0.5}}}, "low = 2 is above high = 0.5"),
    ({"mass_scale": {"thumb": {"dist": "uniform", "low": -0.5, "high": 2.0}}}, r"mass_scale\.thumb: low = -0\.5 is outside"),
    ({"inertia_scale": {"thumb": -1.0}}, r"inertia_scale\.thumb: value = -1"),
    ({"mass_scale": {"each_body": {"dist": "log-uniform", "low": 0.0, "high": 2.0}}}, "outside"),
    ({"mass_scale": {"each_body": {"dist": "normal", "mean": 1.0, "std": 0.0, "low": 0.5, "high": 2.0}}}, "std"),
    ({"mass_scale": {"each_body": {"dist": "gamma", "low": 1.0, "high": 2.0}}}, r"dist: expected one of"),
    ({"mass_scale": {"each_body": {"dist": "uniform", "low": 1.0}}}, r"high: missing key"),
    ({"gains": {"Lambda": {"dist": "uniform", "low": 0.0, "high": 2.0}}}, "gains.Lambda: a gain must be positive"),
    ({"mass_scale": {"each_body": 1.0, "all_bodies": 2.0}}, "give one of them"),
    ({"masses": {}}, "masses: unknown key of a sweep"),
    ({"gains": {"lambda": 1.0}}, r"gains\.lambda: unknown key"),
    ({"scenario": "grasp"}, "'grasp' is not a sweep scenario \\(it does not exist yet"),
    ({"scenario": "walk"}, "expected one of paper"),
    ({"controller": "sliding-mode"}, "controller: 'sliding-mode'"),
    ({"params": ["standard", "standard"]}, "distinct names"),
    ({"trials": 0}, r"trials: expected an integer in \[1,"),
    ({"base": {"simulation": {"duraton": 1.0}}}, r"simulation\.duraton: unknown key"),
])
def test_bad_sweep_files_are_refused_naming_the_key(data, match):
    with pytest.raises(ConfigError, match=match):
        SweepSpec.from_dict(data)


def test_an_unknown_body_is_refused_listing_the_bodies(hand):
    spec = SweepSpec.from_dict({"mass_scale": {"index_distl": 2.0}})
    with pytest.raises(ConfigError, match=r"mass_scale\.index_distl: 'index_distl' is neither each_body, all_bodies, "
                       r"a digit \(thumb, index"):
        spec.check(hand)


def test_a_folder_that_is_not_a_sweep_is_refused_and_left_alone(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="is not empty and holds no sweep \\(it has 'notes.txt'\\)"):
        run_sweep(cheap_spec(2), tmp_path, workers=1)
    assert sorted(os.listdir(tmp_path)) == ["notes.txt"] and (tmp_path / "notes.txt").read_text() == "mine"


def test_resume_of_another_sweep_is_refused_naming_what_differs(pool_sweep):
    out, _ = pool_sweep
    before = (out / TABLE).read_bytes()
    other = SweepSpec.from_dict({**SWEEP, "mass_scale": {"each_body": {"dist": "uniform", "low": 0.5, "high": 3.0}}},
                                trials=8, seed=4)
    with pytest.raises(OutputError, match=r"holds another sweep, refused for --resume: seed: 0 in the folder, 4 asked; "
                       r"spec\.mass_scale\.each_body\.high: 2\.0 in the folder, 3\.0 asked"):
        run_sweep(other, out, workers=1, resume=True)
    with pytest.raises(OutputError, match="holds a sweep \\(complete, .*continue it with --resume"):
        run_sweep(cheap_spec(8), out, workers=1)
    assert (out / TABLE).read_bytes() == before


def test_resume_refuses_an_output_changed_since_the_sweep_wrote_it(pool_sweep, tmp_path):
    import shutil

    out, _ = pool_sweep
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "summary.json").write_text("{}\n")
    with pytest.raises(OutputError, match="summary.json was changed after prosthand wrote it"):
        run_sweep(cheap_spec(8), copy, workers=1, resume=True)
    assert (copy / "summary.json").read_text() == "{}\n"


def _cli(*args: str, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "prosthand", "sweep", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def _main(capsys, monkeypatch, cwd: Path, *args: str) -> tuple[int, str, str]:
    from prosthand.cli import main

    monkeypatch.chdir(cwd)
    status = main(["sweep", *args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


@pytest.mark.parametrize("args,line", [
    (["--trials", "0"], "prosthand sweep: error: --trials: expected an integer >= 1, got '0'"),
    (["--trials", "-5"], "prosthand sweep: error: --trials: expected an integer >= 1, got '-5'"),
    (["--trials", "1e3"], "prosthand sweep: error: --trials: expected an integer >= 1, got '1e3'"),
    (["--workers", "0"], "prosthand sweep: error: --workers: expected an integer >= 1, got '0'"),
    (["--seed", "x"], "prosthand sweep: error: --seed: expected an integer >= 0, got 'x'"),
    (["--config", "missing.toml"], "missing.toml"),
    (["--rerun", "o", "1"], "prosthand sweep: error: --out: --rerun needs the folder"),
])
def test_bad_command_lines_print_one_line_and_exit_2(tmp_path, capsys, monkeypatch, args, line):
    status, _, err = _main(capsys, monkeypatch, tmp_path, *args, *([] if "--rerun" in args else ["--out", "o"]))
    assert status == 2, err
    assert len(err.strip().splitlines()) == 1 and line in err
    assert not (tmp_path / "o").exists()


def test_an_unreachable_scheduler_is_one_line_naming_the_address_within_10_s(tmp_path, capsys, monkeypatch):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    started = time.monotonic()
    status, _, err = _main(capsys, monkeypatch, tmp_path, "--scheduler", address, "--trials", "2", "--out", "o")
    assert time.monotonic() - started < 10.0  # the issue's bound on the answer
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert f"--scheduler: cannot reach a Dask scheduler at {address}" in err
    assert not (tmp_path / "o").exists()


def test_the_command_line_runs_resumes_and_reruns(tmp_path, capsys, monkeypatch):
    (tmp_path / "sweep.toml").write_text(textwrap.dedent("""
        trials = 3
        [base.simulation]
        duration = 1.2
        tolerance = 1e-2
        output_rate = 100.0
        [mass_scale]
        each_body = {dist = "log-uniform", low = 0.5, high = 2.0}
    """))
    proc = _cli("--config", "sweep.toml", "--out", "o", "--workers", "1", "--json", cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["trials"] == 3 and summary["completed"] + summary["failed"] == 3
    status, out, err = _main(capsys, monkeypatch, tmp_path, "--config", "sweep.toml", "--out", "o", "--workers", "1",
                             "--resume", "--json")
    assert status == 0 and json.loads(out)["this_session"]["trials_run"] == 0, err
    status, out, err = _main(capsys, monkeypatch, tmp_path, "--rerun", "o", "2", "--out", "run", "--json")
    assert status == 0, err
    row = rows_by_trial(tmp_path / "o")[2]
    joints = json.loads(out)["joints"]
    assert [j["max_abs_err_after_1s_deg"] for j in joints] == [row[f"max_abs_err_after_1s_deg.{j['name']}"] for j in joints]
    status, _, err = _main(capsys, monkeypatch, tmp_path, "--rerun", "o", "3", "--out", "run2")
    assert status == 2 and "trial: expected a trial id in [0, 3), got 3" in err
