"""The grasp scenario: statics of the held rod, held and dropped cases, the JSON shape, bad input, faults."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from prosthand.cli import main
from prosthand.contact import GraspConfig, run_grasp
from prosthand.errors import ConfigError, SimulationError

SHORT = dict(approach_time=1.5, release_time=2.0, duration=2.6)  # a cheap grasp: drops show within 0.6 s
JSON_KEYS = {"scenario", "plant", "controller", "object_mass_kg", "friction", "duration_s", "release_time_s",
             "wall_time_s", "steps", "held", "drop_time_s", "slip_mm", "contacts", "joints", "object_mass_estimate_kg"}


@pytest.fixture(scope="module")
def default_grasp(hand):
    return run_grasp(hand, GraspConfig())


@pytest.mark.slow
def test_default_grasp_holds_within_the_targets(default_grasp, hand):
    r = default_grasp
    assert r.held and r.drop_time is None
    assert r.slip_mm <= 2.0
    assert r.in_contact[-1].all()
    after = r.simulation.t > r.config["approach_time"]
    assert np.all(np.abs(r.simulation.tau[after]) <= hand.effort)
    assert np.all(r.friction_ratio()[r.t >= r.release_time] < 1.0)  # inside the friction cone while held


@pytest.mark.slow
def test_statics_of_the_held_rod(default_grasp, hand):
    """At the held pose: tau - g(q) = sum_i J_i(p_i)^T f_i (Pinocchio's Jacobians at the reported contact points),
    and the pads' vertical forces carry the rod's weight."""
    r, sim = default_grasp, default_grasp.simulation
    q, tau = sim.q[-1], sim.tau[-1]
    assert np.abs(sim.v[-1]).max() < 1e-3  # held still
    data = hand.model.createData()
    pin.computeJointJacobians(hand.model, data, q)
    pin.updateFramePlacements(hand.model, data)
    joint_torque = np.zeros(hand.nv)
    for k, digit in enumerate(r.digits):
        frame = hand.model.frames[hand.frame_id(hand.fingertip_frames[digit])]
        jac = pin.getJointJacobian(hand.model, data, frame.parentJoint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        arm = r.contact_point[-1, k] - data.oMi[frame.parentJoint].translation
        linear = jac[:3] - pin.skew(arm) @ jac[3:]  # the velocity of the contact point on the pad
        joint_torque += linear.T @ r.contact_force[-1, k]  # the pads push the rod: the rod pushes back
    residual = tau - hand.gravity(q) - joint_torque
    assert np.abs(residual).max() <= 0.01 * np.abs(tau).max()
    weight = r.config["object_mass"] * 9.81
    np.testing.assert_allclose(r.contact_force[-1, :, 2].sum(), weight, rtol=0.01)
    np.testing.assert_allclose(r.contact_force[-1, :, :2].sum(axis=0), 0.0, atol=0.01 * weight)


@pytest.mark.slow
@pytest.mark.parametrize("case", [dict(object_mass=2.0, friction=0.8), dict(object_mass=0.05, friction=0.05)],
                         ids=["too heavy", "too slippery"])
def test_dropped_rod_is_reported_with_its_drop_time(hand, case):
    r = run_grasp(hand, GraspConfig(**case, **SHORT))
    s = r.summary()
    assert not s["held"] and s["drop_time_s"] is not None
    assert SHORT["release_time"] < s["drop_time_s"] <= SHORT["duration"]
    fall = r.object_pose[:, 2] - r.object_pose[np.searchsorted(r.t, SHORT["release_time"]), 2]
    assert fall.min() < -r.config["drop_distance"]  # it fell: the verdict follows the pose


def _cli(*args, cwd, capsys, monkeypatch):
    """``prosthand grasp ARGS`` in this process (what the console script runs), in the folder `cwd`."""
    monkeypatch.chdir(cwd)
    capsys.readouterr()
    status = main(["grasp", *args])
    out, err = capsys.readouterr()
    return SimpleNamespace(returncode=status, stdout=out, stderr=err)


@pytest.mark.slow
def test_cli_json_has_the_issue_shape(tmp_path, capsys, monkeypatch):
    config = tmp_path / "short.toml"
    config.write_text("[grasp]\n" + "".join(f"{k} = {v}\n" for k, v in SHORT.items()), encoding="utf-8")
    done = _cli("--config", str(config), "--object-mass", "0.02", "--friction", "0.6", "--json", "--out", "out",
                cwd=tmp_path, capsys=capsys, monkeypatch=monkeypatch)
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert JSON_KEYS <= set(info)
    assert (info["scenario"], info["plant"], info["object_mass_kg"], info["friction"]) == ("grasp", "mujoco", 0.02, 0.6)
    assert isinstance(info["held"], bool) and info["duration_s"] == pytest.approx(SHORT["duration"])
    assert [c["digit"] for c in info["contacts"]] == ["thumb", "index", "middle", "ring", "little"]
    assert all(set(c) >= {"digit", "mean_normal_force_N", "max_normal_force_N", "max_friction_ratio"}
               for c in info["contacts"])
    assert len(info["joints"]) == 14 and all(j["effort_limit_Nm"] == 0.5 for j in info["joints"])
    assert all(set(j) >= {"name", "digit", "peak_torque_Nm", "effort_limit_Nm"} for j in info["joints"])
    written = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"results.npz", "results.csv", "contacts.csv", "summary.json", "scene.html", "forces.png",
            "friction.png", "slip.png", "torques.png", "prosthand-run.json"} <= written
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["held"] == info["held"]
    contacts = np.loadtxt(tmp_path / "out" / "contacts.csv", delimiter=",", skiprows=2)
    assert contacts.shape[1] == 8 + 6 * 5
    # the scene's rod moves with the simulation: its animation ends where results.npz says the rod is
    page = (tmp_path / "out" / "scene.html").read_text(encoding="utf-8")
    encoded = json.loads(re.search(r"var commands = (\[.*?\]);", page).group(1))
    animation = next(c for c in (umsgpack.unpackb(base64.b64decode(e)) for e in encoded) if c["type"] == "set_animation")
    rod = next(a for a in animation["animations"] if a["path"] == "/objects/rod")
    track = next(t for t in rod["clip"]["tracks"] if t["name"] == ".position")
    with np.load(tmp_path / "out" / "results.npz") as z:
        np.testing.assert_allclose(track["keys"][-1]["value"], z["object_pose"][-1, :3], atol=1e-6)
        np.testing.assert_allclose(track["keys"][0]["value"], z["object_pose"][0, :3], atol=1e-6)


@pytest.mark.parametrize("args, words", [(["--object-mass", "-1"], "object.mass"), (["--friction", "nan"], "object.friction"),
                                         (["--object-size", "0.01", "0", "0.01"], "object.size"),
                                         (["--release-time", "20"], "release_time")])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, args, words):
    done = _cli(*args, "--no-files", cwd=tmp_path, capsys=capsys, monkeypatch=monkeypatch)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], done.stderr


def test_urdf_without_pads_is_one_line_and_exit_2(hand, tmp_path, capsys, monkeypatch):
    text = Path(hand.urdf_path).read_text(encoding="utf-8")
    (tmp_path / "bare.urdf").write_text(re.sub(r'\s*<collision name="\w+_pad">.*?</collision>', "", text, flags=re.S))
    done = _cli("--urdf", "bare.urdf", "--no-files", cwd=tmp_path, capsys=capsys, monkeypatch=monkeypatch)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "pad" in done.stderr


def test_simulation_fault_names_the_time_and_digit_and_keeps_partial_results(hand):
    with pytest.raises(SimulationError) as caught:  # a squeeze no pad can take: a penetration blow-up
        run_grasp(hand, GraspConfig(squeeze=5000.0, **SHORT))
    exc = caught.value
    assert exc.joint in ("thumb", "index", "middle", "ring", "little") and exc.joint in str(exc)
    assert f"t = {exc.time:.6g} s" in str(exc) and SHORT["approach_time"] - 0.5 < exc.time < SHORT["duration"]
    assert exc.partial is not None and exc.partial.t[-1] <= exc.time + 1e-9


def test_config_refuses_a_release_after_the_end():
    with pytest.raises(ConfigError, match="release_time"):
        GraspConfig(release_time=12.0)
