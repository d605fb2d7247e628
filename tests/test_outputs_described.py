"""Self-describing outputs: the run's configuration, versions, seed and commit in summary.json and the CSV
headers; unambiguous CSV columns; ``prosthand config --dump`` and its round trip."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from prosthand.cli import main
from prosthand.config import SimulateConfig, from_dict, load_config, to_toml
from prosthand.errors import InputError
from prosthand.experiment import run, source_commit
from prosthand.simulation import SimulationResult

NON_DEFAULT_TOML = """
controller = "pd"
[gains]
Lambda = 12.0
KD = 0.02
[plan]
tf = 10.0
[plant]
mass_scale = {little = 2.0}
noise_q = 1e-4
[simulation]
duration = 0.3
seed = 7
output_rate = 200.0
"""
RUN_KEYS = ("config", "versions", "seed", "commit", "urdf")
KINDS = ("q_rad", "q_desired_rad", "q_dot_rad_s", "q_dot_desired_rad_s", "error_rad", "tau_Nm")


def _flat_keys(data: dict, prefix: str = "") -> list[str]:
    out = []
    for key, value in data.items():
        if isinstance(value, dict) and key != "mass_scale":
            out += _flat_keys(value, f"{prefix}{key}.")
        else:
            out.append(prefix + key)
    return out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A 0.3 s PD run of a non-default configuration, written by ``prosthand simulate``, once for the module."""
    folder = tmp_path_factory.mktemp("described")
    config_path = folder / "run.toml"
    config_path.write_text(NON_DEFAULT_TOML)
    out = folder / "out"
    assert main(["simulate", "--quiet", "--config", str(config_path), "--out", str(out)]) == 0
    return load_config(config_path), out


def test_dump_prints_every_key_with_a_comment_and_loads_back_into_the_defaults(tmp_path, capsys):
    assert main(["config", "--dump"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "dumped.toml"
    path.write_text(text)
    assert load_config(path) == SimulateConfig()
    lines = text.splitlines()
    for key in _flat_keys(SimulateConfig().to_dict()):
        name = key.rsplit(".", 1)[-1]
        matching = [line for line in lines if line.lstrip("# ").startswith(f"{name} = ")]
        assert matching and all(" # " in line.lstrip("# ") for line in matching), key
    for key in ("t0", "tf", "start", "end", "elbow"):  # the paper's plan, commented out
        assert any(line.startswith(f"# {key} = ") for line in lines), key


def test_a_non_default_configuration_round_trips_through_toml(tmp_path):
    config = from_dict({"controller": "computed-torque", "model": "true",
                        "gains": {"Lambda": [8.0 + i for i in range(14)], "Kp": 50.0},
                        "plan": {"tf": 12.0, "little": {"end": [0.03, 0.06]}},
                        "plant": {"mass_scale": {"little": 3.0, "index_distal": 0.5}, "inertia_scale": 2.0,
                                  "torque_limit": True, "disturbance": {"bias": 0.001, "frequency": 2.0}},
                        "simulation": {"duration": 5.0, "q0": [0.01] * 14, "fixed_step": 1e-4, "seed": 3}})
    path = tmp_path / "c.toml"
    path.write_text(to_toml(config))
    assert load_config(path) == config


def test_config_without_dump_is_refused_with_usage(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["config"])
    assert exc.value.code == 2 and "--dump" in capsys.readouterr().err


def test_summary_config_rebuilds_the_same_run(short_run, hand):
    config, out = short_run
    info = json.loads((out / "summary.json").read_text())
    assert config != SimulateConfig()
    assert from_dict(info["config"]) == config
    assert info["seed"] == 7 and info["urdf"] == "" and info["commit"] == source_commit()
    assert {"python", "prosthand", "pin", "numpy"} <= set(info["versions"])
    again = run(hand, from_dict(info["config"])).result.metrics()
    for joint, metrics in zip(info["joints"], again):
        assert joint["name"] == metrics.name
        assert joint["rms_err_deg"] == pytest.approx(metrics.rms_err_deg, rel=1e-9)
        assert joint["peak_torque_Nm"] == pytest.approx(metrics.peak_torque_Nm, rel=1e-9)


def test_results_csv_names_its_run_and_its_columns(short_run, hand):
    _, out = short_run
    info = json.loads((out / "summary.json").read_text())
    lines = (out / "results.csv").read_text().splitlines()
    assert lines[0].startswith("# prosthand: ") and "skiprows=3" in lines[0]
    assert lines[1].startswith("# run: ")
    assert json.loads(lines[1][len("# run: "):]) == {key: info[key] for key in RUN_KEYS}
    assert next(csv.reader([lines[2]])) == ["t_s"] + [f"{k}_{n}" for k in KINDS for n in hand.joint_names]
    table = np.loadtxt(out / "results.csv", delimiter=",", skiprows=3)
    res = SimulationResult.load(out / "results.npz")
    nv = hand.nv
    for k, expected in enumerate((res.q, res.q_desired, res.v, res.q_dot_desired, res.q_desired - res.q, res.tau)):
        np.testing.assert_allclose(table[:, 1 + k * nv:1 + (k + 1) * nv], expected, rtol=1e-9, atol=1e-12)


def _small_result(metadata: dict) -> SimulationResult:
    rng = np.random.default_rng(5)
    arrays = {k: rng.normal(size=(3, 2)) for k in ("q", "v", "q_desired", "q_dot_desired", "tau")}
    return SimulationResult(t=np.arange(3) * 0.1, state=rng.normal(size=(3, 2)), joint_names=["a", "b"],
                            digits={"d": (0, 1)}, state_names=["m_a", "m_b"], metadata=metadata, **arrays)


def test_estimates_csv_has_the_same_header_and_missing_keys_are_null(tmp_path):
    result = _small_result({"seed": 4, "config": {"controller": "adaptive"}})
    lines = result.estimates_to_csv(tmp_path / "e.csv").read_text().splitlines()
    assert json.loads(lines[1][len("# run: "):]) == {"config": {"controller": "adaptive"}, "versions": None,
                                                      "seed": 4, "commit": None, "urdf": None}
    assert lines[2] == "t_s,m_a,m_b"
    np.testing.assert_allclose(np.loadtxt(tmp_path / "e.csv", delimiter=",", skiprows=3)[:, 1:], result.state)


def test_estimates_csv_at_a_lower_rate_keeps_every_kth_row_and_the_last(tmp_path):
    rng = np.random.default_rng(5)
    n = 23  # 0.1 s apart: 2.2 s
    arrays = {k: np.zeros((n, 2)) for k in ("q", "v", "q_desired", "q_dot_desired", "tau")}
    result = SimulationResult(t=np.arange(n) * 0.1, state=rng.normal(size=(n, 2)), joint_names=["a", "b"],
                              digits={"d": (0, 1)}, state_names=["m_a", "m_b"], metadata={}, **arrays)
    table = np.loadtxt(result.estimates_to_csv(tmp_path / "e.csv", rate=2.0, digits=7), delimiter=",", skiprows=3)
    rows = [0, 5, 10, 15, 20, 22]
    np.testing.assert_allclose(table[:, 0], result.t[rows], rtol=1e-12)
    np.testing.assert_allclose(table[:, 1:], result.state[rows], rtol=5e-7)
    assert not np.allclose(table[:, 1:], result.state[rows], rtol=1e-9)  # 7 digits, not 10
    for key, value in (("rate", 0.0), ("rate", float("nan")), ("rate", True), ("digits", 0), ("digits", 18),
                       ("digits", 2.5)):
        with pytest.raises(InputError, match=key):
            result.estimates_to_csv(tmp_path / "bad.csv", **{key: value})
    assert not (tmp_path / "bad.csv").exists()


def test_commit_is_null_without_git_and_never_fails_a_run(tmp_path):
    code = "from prosthand.experiment import source_commit; print(source_commit())"
    env = {**os.environ, "PATH": str(tmp_path)}  # no git on the PATH
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "None", proc.stderr
    commit = source_commit()
    assert commit is None or (len(commit) == 40 and int(commit, 16) >= 0)


def test_to_dataframe_without_pandas_says_so(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(InputError, match="to_dataframe needs pandas"):
        _small_result({}).to_dataframe()


def test_to_dataframe_has_the_csv_columns():
    pytest.importorskip("pandas")
    result = _small_result({"seed": 1})
    frame = result.to_dataframe()
    assert list(frame.columns) == ["t_s"] + [f"{k}_{n}" for k in KINDS for n in ("a", "b")]
    np.testing.assert_array_equal(frame["error_rad_b"].to_numpy(), result.q_desired[:, 1] - result.q[:, 1])
    assert frame.attrs["run"]["seed"] == 1


def test_output_rate_from_the_command_line_sets_the_results_grid(tmp_path, capsys):
    from prosthand.cli import main
    from prosthand.simulation import SimulationResult

    out = tmp_path / "out"
    assert main(["simulate", "--quiet", "--controller", "pd", "--duration", "1", "--output-rate", "100",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    result = SimulationResult.load(out / "results.npz")
    np.testing.assert_allclose(np.diff(result.t), 0.01, rtol=1e-9)
    assert result.t.size == 101 and result.metadata["config"]["simulation"]["output_rate"] == 100.0
