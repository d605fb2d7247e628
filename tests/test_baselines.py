"""Fair baselines: computed torque on the nominal or the true model, and ``--mass-scale NAME=X``.

The heavier little finger (its masses and inertias x3, the controller not told) is the comparison
that makes the paper's case: computed torque built on the nominal URDF misses it by tens of
degrees, built on the true plant it tracks; the default is the nominal model.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import prosthand.cli.simulate as simulate_cli
from prosthand.cli import main
from prosthand.config import SimulateConfig, from_dict, load_config
from prosthand.errors import ConfigError


def _simulate(args, capsys):
    """``prosthand simulate --quiet --no-files --json ARGS``: (exit status, summary or None, stderr)."""
    code = main(["simulate", "--quiet", "--no-files", "--json", *args])
    out, err = capsys.readouterr()
    return code, json.loads(out) if code == 0 else None, err


def _errors_after_1s(info) -> dict[str, float]:
    return {j["name"]: j["max_abs_err_after_1s_deg"] for j in info["joints"]}


# computed torque's model -------------------------------------------------------------------------

def test_computed_torque_defaults_to_the_nominal_model_and_misses_a_heavier_little_finger(capsys):
    """x3 on the little finger over 2 s: the default (nominal) model leaves a little joint more than 5 deg
    off after 1 s, the true model keeps every joint below 1 deg; the summary records which."""
    base = ["--controller", "computed-torque", "--mass-scale", "little=3", "--duration", "2"]
    code, nominal, err = _simulate(base, capsys)
    assert code == 0, err
    code, true, err = _simulate([*base, "--model", "true"], capsys)
    assert code == 0, err
    assert (nominal["controller"], nominal["model"], true["model"]) == ("computed-torque", "nominal", "true")
    off, tracked = _errors_after_1s(nominal), _errors_after_1s(true)
    assert max(off[name] for name in off if name.startswith("little_")) > 5.0
    assert max(tracked.values()) < 1.0
    # the other digits' models are right either way: only the little finger is off
    assert max(off[name] for name in off if not name.startswith("little_")) < 1.0


def test_model_round_trips_and_old_files_keep_working(tmp_path):
    assert SimulateConfig().model == "nominal"
    config = SimulateConfig(controller="computed-torque", model="true").with_options(mass_scale={"little": 3.0})
    assert config.to_dict()["model"] == "true" and from_dict(config.to_dict()) == config
    old = tmp_path / "old.toml"
    old.write_text('controller = "computed-torque"\n')
    assert load_config(old).model == "nominal"
    new = tmp_path / "new.toml"
    new.write_text('controller = "computed-torque"\nmodel = "true"\n')
    assert load_config(new) == SimulateConfig(controller="computed-torque", model="true")


@pytest.mark.parametrize("controller, message", [
    ("adaptive", "model: 'true' applies to computed-torque only; the adaptive law never reads the model's "
                 "parameter values (it estimates them)"),
    ("pd", "model: 'true' applies to computed-torque only; the pd law has no model"),
])
def test_the_true_model_is_refused_for_laws_that_read_no_parameter(controller, message, capsys):
    with pytest.raises(ConfigError) as info:
        SimulateConfig(controller=controller, model="true")
    assert str(info.value) == message
    assert SimulateConfig(controller=controller, model="nominal").model == "nominal"  # what they are built on
    code, _, err = _simulate(["--controller", controller, "--model", "true", "--duration", "0.5"], capsys)
    assert code == 2 and err == f"prosthand simulate: error: {message}\n"


def test_model_values_and_overrides_are_checked_together():
    with pytest.raises(ConfigError, match="^model: expected one of nominal, true$"):
        from_dict({"controller": "computed-torque", "model": "exact"})
    true = SimulateConfig(controller="computed-torque", model="true")
    # the controller and the model change at once: the new law is not checked against the old model
    assert true.with_options(controller="adaptive", model="nominal").controller == "adaptive"
    with pytest.raises(ConfigError, match="^model: 'true' applies to computed-torque only"):
        true.with_options(controller="pd")


# --mass-scale NAME=X on the command line ---------------------------------------------------------

def test_mass_scale_names_on_the_command_line_scale_those_bodies(monkeypatch, capsys):
    """Comma-separated and repeated entries merge; a body's own entry wins over its digit's."""
    outcomes = []
    real_run = simulate_cli.run

    def recording_run(hand, config, **kwargs):
        outcomes.append((hand, config, real_run(hand, config, **kwargs)))
        return outcomes[-1][2]

    monkeypatch.setattr(simulate_cli, "run", recording_run)
    code, info, err = _simulate(["--mass-scale", "little=3,little_distal=0.5", "--mass-scale", "index_middle=2",
                                 "--duration", "0.5"], capsys)
    assert code == 0 and info["duration_s"] == pytest.approx(0.5), err
    hand, config, outcome = outcomes[0]
    assert config.plant.perturbation.mass_scale == {"little": 3.0, "little_distal": 0.5, "index_middle": 2.0}
    ratio = outcome.plant.parameters().reshape(-1, 10)[:, 0] / hand.parameters().reshape(-1, 10)[:, 0]
    expected = {"little_proximal": 3.0, "little_middle": 3.0, "little_distal": 0.5, "index_middle": 2.0}
    np.testing.assert_allclose(ratio, [expected.get(name, 1.0) for name in hand.body_names], rtol=1e-12)
    code, _, err = _simulate(["--mass-scale", "3", "--duration", "0.5"], capsys)  # a plain number: every body
    assert code == 0, err
    np.testing.assert_allclose(outcomes[1][2].plant.parameters()[::10], 3 * hand.parameters()[::10], rtol=1e-12)


@pytest.mark.parametrize("args, message", [
    (["--mass-scale", "little=3x"], "argument --mass-scale: little: expected a decimal number such as 1.5 or "
                                    "2e-3, got '3x'"),
    (["--mass-scale", "little=1_0"], "got '1_0'"),
    (["--mass-scale", "little=0"], "little: expected a positive number, got 0"),
    (["--mass-scale", "little=3,"], "expected X or NAME=X[,NAME=X...]"),
    (["--mass-scale", "=3"], "expected X or NAME=X[,NAME=X...]"),
    (["--mass-scale", "little=3,little=4"], "'little' is given twice in 'little=3,little=4'"),
])
def test_malformed_mass_scales_are_refused_by_the_parser(args, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "--no-files", *args])
    assert exit_.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--mass-scale", "pinky=3"], "plant.mass_scale: 'pinky' is neither a digit (thumb, index, middle, ring, "
                                  "little) nor a body (index_proximal,"),
    (["--mass-scale", "little=3", "--mass-scale", "little=4"], "plant.mass_scale.little: is given twice (3.0 and 4.0)"),
    (["--mass-scale", "2", "--mass-scale", "little=3"], "plant.mass_scale: a plain number scales every body"),
    (["--mass-scale", "little=1e300"], "plant.mass_scale.little: 1e+300 is outside [1e-06, 1e+06]"),
])
def test_mass_scales_that_cannot_apply_are_one_line(args, message, capsys):
    code, _, err = _simulate([*args, "--duration", "0.5"], capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("prosthand simulate: error: ")
    assert message in err
