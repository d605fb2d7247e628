"""Robots shipped with example-robot-data, by name: ``prosthand.models``, ``erd:NAME``, ``prosthand models``."""

from __future__ import annotations

import importlib.metadata
import json
import shutil
from collections import Counter
from pathlib import Path

import pytest

import prosthand
from prosthand import models
from prosthand.cli import main
from prosthand.errors import InputError, URDFWarning


def _installed_urdfs() -> list[Path]:
    """The distribution's URDF files under robots/, read independently of prosthand.models."""
    dist = importlib.metadata.distribution("example-robot-data")
    return [Path(str(dist.locate_file(f))).resolve() for f in dist.files
            if f.suffix == ".urdf" and "robots" in Path(str(f)).parts]


def test_find_the_allegro_hand_and_the_pendulum_by_name_and_load_them():
    allegro, pendulum = models.find("allegro_right_hand"), models.find("double_pendulum_simple")
    assert allegro.is_file() and allegro.parts[-3:] == ("allegro_hand_description", "urdf", "allegro_right_hand.urdf")
    assert pendulum.is_file() and pendulum.name == "double_pendulum_simple.urdf"
    assert models.find("erd:allegro_right_hand") == allegro  # the prefix load_hand sees is accepted
    with pytest.warns(URDFWarning, match="triangle inequality"):
        hand = prosthand.load_hand("erd:allegro_right_hand", lenient_inertia=True)
    assert (hand.nq, Path(hand.urdf_path).resolve()) == (16, allegro)
    by_path = prosthand.load_hand(pendulum)
    by_name = prosthand.load_hand("erd:double_pendulum_simple")
    assert by_name.joint_names == by_path.joint_names == ["joint1", "joint2"]


def test_available_lists_every_installed_urdf_once_with_the_embedded_hand_first():
    listed = models.available()
    assert listed[0] == ("prosthand", prosthand.default_urdf_path())
    assert models.find("prosthand") == prosthand.default_urdf_path()
    files = _installed_urdfs()
    assert sorted(path for _, path in listed[1:]) == sorted(files)
    names = [name for name, _ in listed]
    assert len(set(names)) == len(names) == len(files) + 1
    shared = {stem for stem, n in Counter(f.stem for f in files).items() if n > 1}
    for name, path in listed[1:]:  # a shared stem is package/stem, any other the stem alone
        expected = f"{path.relative_to(models.robots_folder()).parts[0]}/{path.stem}" if path.stem in shared \
            else path.stem
        assert name == expected and models.find(name) == path


def test_an_ambiguous_stem_lists_its_qualified_names():
    stem, count = Counter(f.stem for f in _installed_urdfs()).most_common(1)[0]
    if count < 2:
        pytest.skip("this example-robot-data has no stem shared by two packages")
    qualified = [name for name, _ in models.available() if name.endswith(f"/{stem}")]
    with pytest.raises(InputError, match=f"'{stem}' names {count} robots of example-robot-data; give one of "
                       + ", ".join(f"'{q}'" for q in qualified)):
        models.find(stem)


def test_an_unknown_name_lists_close_matches():
    with pytest.raises(InputError, match=r"^model: 'allegro_rigth_hand' is neither the embedded hand 'prosthand' "
                       r"nor a robot of example-robot-data [\d.]+; close matches: 'allegro_right_hand', "
                       r"'allegro_left_hand'.*; `prosthand models` lists all \d+$"):
        prosthand.load_hand("erd:allegro_rigth_hand")
    with pytest.raises(InputError, match="'qwertyuiop' is neither .*; no close match;"):
        models.find("qwertyuiop")
    with pytest.raises(InputError, match=r"^model: expected a model name \(a str .*\), got int 3$"):
        models.find(3)


def test_a_file_whose_name_starts_with_erd_is_still_a_file(tmp_path, monkeypatch):
    shutil.copy(models.find("double_pendulum_simple"), tmp_path / "erd:copy.urdf")
    monkeypatch.chdir(tmp_path)
    assert prosthand.load_hand("./erd:copy.urdf").nq == prosthand.load_hand(Path("erd:copy.urdf")).nq == 2


def test_models_lists_names_and_paths(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{len(models.available())} models; load one with --urdf erd:NAME. ")
    rows = {line.split()[0]: line.split()[1] for line in out[1:]}
    assert rows["allegro_right_hand"] == "allegro_hand_description/urdf/allegro_right_hand.urdf"
    assert rows["double_pendulum_simple"] == "double_pendulum_description/urdf/double_pendulum_simple.urdf"
    assert rows["prosthand"] == str(prosthand.default_urdf_path())


def test_models_json_lists_the_same_as_available(capsys):
    assert main(["models", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert listing["robots"] == str(models.robots_folder())
    assert [(m["name"], Path(m["path"])) for m in listing["models"]] == models.available()


def test_models_check_says_ok_lenient_or_refused_with_the_reason(capsys):
    names = ["double_pendulum_simple", "allegro_right_hand", "double_pendulum_continuous"]
    assert main(["models", "--check", "--json", *names]) == 0
    checked = {m["name"]: m for m in json.loads(capsys.readouterr().out)["models"]}
    assert list(checked) == names
    assert checked["double_pendulum_simple"] | {"path": None} == {
        "name": "double_pendulum_simple", "path": None, "status": "ok", "reason": None, "warnings": []}
    allegro = checked["allegro_right_hand"]
    assert allegro["status"] == "lenient" and allegro["reason"].startswith("link 'link_3.0' inertial: inertia")
    assert allegro["warnings"] and all("triangle inequality" in w for w in allegro["warnings"])
    continuous = checked["double_pendulum_continuous"]
    assert continuous["status"] == "refused" and continuous["reason"].startswith("joint 'joint1': type 'continuous'")
    assert main(["models", "--check", *names]) == 0  # the table: the status, the reason under it
    table = capsys.readouterr().out.splitlines()
    assert table[1].split()[:2] == ["double_pendulum_simple", "ok"] and table[2].split()[:2] == [
        "allegro_right_hand", "lenient"]
    assert table[3].strip() == allegro["reason"] and table[5].strip() == continuous["reason"]


def test_an_unknown_name_on_the_command_line_is_one_line_and_status_2(capsys):
    assert main(["models", "allegro_rigth_hand"]) == 2
    assert main(["info", "--urdf", "erd:allegro_rigth_hand"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all("close matches: 'allegro_right_hand'" in line for line in err)
    assert err[1].startswith("prosthand info: error: model: 'allegro_rigth_hand'")


def test_simulate_a_shipped_robot_by_name(capsys):
    assert main(["simulate", "--urdf", "erd:double_pendulum_simple", "--duration", "0.3", "--no-files",
                 "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["duration_s"] == 0.3 and [j["name"] for j in summary["joints"]] == ["joint1", "joint2"]
