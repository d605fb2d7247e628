"""``prosthand simulate`` end to end: the JSON shape, the files, the options, faults and bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ALLEGRO
from prosthand.cli import main
from prosthand.config import SimulateConfig, from_dict, load_config
from prosthand.errors import ConfigError
from prosthand.simulation import SimulationResult

JOINT_KEYS = {"name", "digit", "max_abs_err_after_1s_deg", "settle_time_s", "rms_err_deg", "peak_torque_Nm"}
TOP_KEYS = {"scenario", "controller", "params", "duration_s", "wall_time_s", "steps", "joints",
            "all_below_1deg_after_1s"}


def _simulate(args, capsys):
    code = main(["simulate", "--quiet", *args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """The default run (the paper's scenario, 20 s) with every output file, once for this module."""
    out = tmp_path_factory.mktemp("run")
    proc = subprocess.run([sys.executable, "-m", "prosthand", "simulate", "--json", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out


def test_default_run_reproduces_the_paper_and_writes_every_file(paper_run, hand):
    info, out = paper_run
    assert TOP_KEYS <= set(info) and info["scenario"] == "paper" and info["controller"] == "adaptive"
    assert info["duration_s"] == pytest.approx(20.0) and info["steps"] > 0
    assert [j["name"] for j in info["joints"]] == [hand.joint_names[i] for idx in hand.digits.values() for i in idx]
    assert all(set(j) == JOINT_KEYS for j in info["joints"])
    assert info["all_below_1deg_after_1s"] is True
    assert all(j["max_abs_err_after_1s_deg"] < 1.0 and j["settle_time_s"] < 1.0 for j in info["joints"])
    for name in ["results.npz", "results.csv", "estimates.csv", "summary.json", "torques.png", "estimates.png",
                 "scene.html"] + [f"{k}_{d}.png" for d in hand.digits for k in ("errors", "angles")]:
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob(".*")), "temporary files left behind"
    assert json.loads((out / "summary.json").read_text())["joints"] == info["joints"]
    # the plan's limit report: the little finger's DIP starts below 0 and ends above 80 deg (docs/model.md, Table 1)
    assert {(v["joint"], v["bound"]) for v in info["plan_limit_violations"]} == {("little_dip", "lower"),
                                                                                 ("little_dip", "upper")}


def test_the_default_folder_is_small_and_its_estimates_are_the_npz_decimated(paper_run):
    """The default run's folder stays under 5 MB; estimates.csv holds results.npz's estimates every 0.1 s
    (and at the end), to 7 significant digits."""
    info, out = paper_run
    total = sum(p.stat().st_size for p in out.iterdir() if p.is_file())
    assert total < 5e6, {p.name: p.stat().st_size for p in out.iterdir()}
    res = SimulationResult.load(out / "results.npz")
    assert res.t.size == 1001  # 50 Hz over 20 s, both ends
    table = np.loadtxt(out / "estimates.csv", delimiter=",", skiprows=3)
    rows = np.searchsorted(res.t, table[:, 0] - 1e-9)
    np.testing.assert_allclose(np.diff(table[:, 0]), 0.1, rtol=1e-6)
    assert table[-1, 0] == pytest.approx(res.t[-1]) and table.shape == (201, 1 + len(res.state_names))
    np.testing.assert_allclose(table[:, 1:], res.state[rows], rtol=6e-7, atol=1e-30)


def test_saved_results_reproduce_the_printed_metrics(paper_run):
    info, out = paper_run
    res = SimulationResult.load(out / "results.npz")
    by_name = {m.name: m for m in res.metrics()}
    for j in info["joints"]:
        assert by_name[j["name"]].max_abs_err_after_deg == pytest.approx(j["max_abs_err_after_1s_deg"])
    meta = res.metadata
    assert meta["seed"] == 0 and meta["urdf"] == "" and "pin" in meta["versions"]
    assert meta["config"]["gains"]["Gamma_inv"] == 3e-3
    csv = np.loadtxt(out / "results.csv", delimiter=",", skiprows=3)  # 2 comment lines, the column row
    np.testing.assert_allclose(csv[:, 0], res.t, rtol=1e-9)


def test_table_output_and_options(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default --out would land here
    code, out, _ = _simulate(["--duration", "1.5", "--controller", "pd", "--no-files"], capsys)
    assert code == 0
    assert "pd control" in out and "thumb_mcp" in out and "every joint below 1 deg after 1 s" in out
    assert not list(tmp_path.iterdir())


def test_base_parameters_and_mass_scale(capsys):
    code, out, _ = _simulate(["--duration", "2", "--params", "base", "--mass-scale", "2", "--json", "--no-files"],
                             capsys)
    info = json.loads(out)
    assert code == 0 and info["params"] == "base"
    assert max(j["max_abs_err_after_1s_deg"] for j in info["joints"]) < 1.0


def test_config_file_overrides_and_unknown_keys(tmp_path, capsys):
    good = tmp_path / "good.toml"
    good.write_text('controller = "computed-torque"\n[gains]\nLambda = 8.0\n[simulation]\nduration = 1.0\n')
    config = load_config(good)
    assert config.controller == "computed-torque" and config.gains.Lambda == 8.0
    assert config.simulation.duration == 1.0
    code, out, _ = _simulate(["--config", str(good), "--json", "--no-files"], capsys)
    assert code == 0 and json.loads(out)["controller"] == "computed-torque"
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains]\nLamda = 8.0\n")
    with pytest.raises(ConfigError, match="gains.Lamda: unknown key"):
        load_config(bad)
    code, _, err = _simulate(["--config", str(bad), "--no-files"], capsys)
    assert code == 2 and err.count("\n") == 1 and "Lamda" in err and "Traceback" not in err


def test_allegro_tracks_a_joint_space_cubic(tmp_path, capsys):
    code, out, err = _simulate(["--urdf", str(ALLEGRO), "--lenient-inertia", "--duration", "3", "--json",
                                "--out", str(tmp_path)], capsys)
    info = json.loads(out)
    assert code == 0 and info["scenario"] == "joint-cubic" and len(info["joints"]) == 16
    assert all(np.isfinite(j["rms_err_deg"]) for j in info["joints"])
    assert (tmp_path / "scene.html").exists() and (tmp_path / "results.npz").exists()


def test_a_fault_saves_the_results_so_far(tmp_path, capsys):
    cfg = tmp_path / "explode.toml"
    cfg.write_text('controller = "pd"\n[gains]\nKp = 0.5\n[simulation]\nmax_speed = 5.0\nduration = 2.0\n')
    code, _, err = _simulate(["--config", str(cfg), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and "blow-up at t =" in err and "joint '" in err and "Traceback" not in err
    partial = SimulationResult.load(tmp_path / "out" / "results_partial.npz")
    assert 0 < partial.t[-1] < 2.0


@pytest.mark.parametrize("args,message", [
    (["--duration", "-1"], "expected a positive number"),
    (["--controller", "lqr"], "invalid choice"),
    (["--mass-scale", "nan"], "expected a decimal number"),
])
def test_bad_options_exit_2(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", *args])
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_unwritable_output_folder_is_a_clear_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = _simulate(["--duration", "0.5", "--out", str(blocker / "sub")], capsys)
    assert code == 2 and "output folder" in err


def test_config_round_trips_through_its_dict():
    config = SimulateConfig(params="base").with_options(mass_scale={"little": 2.0}, duration=3.0, seed=4)
    data = config.to_dict()
    assert data["plant"]["mass_scale"] == {"little": 2.0} and data["simulation"]["duration"] == 3.0
    assert from_dict(data) == config


@pytest.mark.parametrize("text,key", [
    ('[gains]\nLambda = "abc"', "gains.Lambda"),
    ('[gains]\nLambda = true', "gains.Lambda"),
    ('[gains]\nKD = {a = 1}', "gains.KD"),
    ('[gains]\nKD = [0.01, 0.02]', "gains.KD"),
    ('[simulation]\nduration = true', "simulation.duration"),
    ('[simulation]\nduration = -1.0', "simulation.duration"),
    ('[simulation]\nseed = -1', "simulation.seed"),
    ('[simulation]\nq0 = "abc"', "simulation.q0"),
    ('[simulation]\nq0 = [0.0, 1.0]', "simulation.q0"),
    ('[simulation]\njacobian_every = true', "simulation.jacobian_every"),
    ('[simulation]\nposition_jacobian_every = 0', "simulation.position_jacobian_every"),
    ('[simulation]\nvelocity_rtol = -1e-3', "simulation.velocity_rtol"),
    ('[simulation]\nmax_growth = 0.5', "simulation.max_growth"),
    ('[simulation]\ncontrol = "sampled"\nrate = 30.0\nduration = 0.05', "simulation.duration"),
    ('[plant.disturbance]\nbias = "x"', "plant.disturbance.bias"),
    ('[plant.disturbance]\nbias = [0.1, 0.2]', "plant.disturbance.bias"),
    ('[plant.disturbance]\nphase = "x"', "plant.disturbance.phase"),
    ('[plant]\nmass_scale = 0.0', "plant.mass_scale"),
    ('[plant]\nmass_scale = {pinky = 2.0}', "plant.mass_scale"),
    ('controller = "pd"\n[gains]\nKD = [0.01, 0.02]', "gains.KD"),
])
def test_bad_configuration_values_are_one_line_errors(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    code, _, err = _simulate(["--config", str(path), "--no-files", "--duration", "0.2"]
                             if "duration" not in text else ["--config", str(path), "--no-files"], capsys)
    assert code == 2 and err.count("\n") == 1 and key in err and "Traceback" not in err, err


def test_a_new_run_replaces_the_previous_runs_files(tmp_path, capsys):
    out = tmp_path / "out"
    assert _simulate(["--duration", "1.2", "--out", str(out)], capsys)[0] == 0
    assert (out / "estimates.csv").exists()
    assert _simulate(["--duration", "1.2", "--controller", "pd", "--out", str(out)], capsys)[0] == 0
    assert not (out / "estimates.csv").exists() and not (out / "estimates.png").exists()
    info = json.loads((out / "summary.json").read_text())
    assert info["controller"] == "pd" and sorted(Path(p).name for p in info["outputs"]) == sorted(
        p.name for p in out.iterdir())


def test_a_run_shorter_than_one_second_gives_null_not_nan(capsys):
    code, out, _ = _simulate(["--duration", "0.5", "--json", "--no-files"], capsys)
    info = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert code == 0 and info["all_below_1deg_after_1s"] is None
    assert all(j["max_abs_err_after_1s_deg"] is None for j in info["joints"])


def test_plan_option_selects_the_fingertip_plan(capsys):
    code, out, err = _simulate(["--plan", "fingertip", "--no-files", "--duration", "1.5", "--json"], capsys)
    assert code == 0, err
    info = json.loads(out)
    assert info["scenario"] == "fingertip" and info["config"]["plan"]["kind"] == "fingertip"
    assert from_dict(info["config"]).plan["kind"] == "fingertip"  # the run's config says how to re-run it
