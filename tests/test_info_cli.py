"""``prosthand info``: the hand's description, as text and JSON, from a subprocess.

The expected numbers come from docs/model.md (Table 1 lengths, the paper's limits, the
chosen radius and density) and, for the double pendulum, from yourdfpy's reading of
the file; none is read from prosthand.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from conftest import ALLEGRO, DOUBLE_PENDULUM
from test_hand import DENSITY, LENGTHS, RADIUS  # docs/model.md's numbers, written once for the tests

TIMEOUT = 60  # s, a hang guard
JOINTS = {"thumb": ("mcp", "ip"), **{f: ("mcp", "pip", "dip") for f in ("index", "middle", "ring", "little")}}
LIMITS_DEG = {"thumb": ((0, 90), (-80, 0)), **{f: ((0, 90), (0, 110), (0, 80)) for f in ("index", "middle", "ring",
                                                                                         "little")}}


def info(*args: str) -> subprocess.CompletedProcess:
    script = Path(sys.executable).with_name("prosthand")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "prosthand"]
    return subprocess.run([*command, "info", *args], capture_output=True, text=True, timeout=TIMEOUT)


@pytest.fixture(scope="module")
def described() -> dict:
    run = info("--json")
    assert run.returncode == 0 and run.stderr == "", run.stderr
    return json.loads(run.stdout)


def test_json_describes_14_joints_in_5_digits(described):
    assert {"nq", "nv", "joint_names", "digits", "bodies", "total_mass"} <= set(described)
    assert described["nq"] == described["nv"] == 14 and len(described["joint_names"]) == 14
    assert described["digits"] == {d: [f"{d}_{j}" for j in joints] for d, joints in JOINTS.items()}
    assert sorted(described["joint_names"]) == sorted(n for names in described["digits"].values() for n in names)
    limits = {j["name"]: (j["lower"], j["upper"]) for j in described["joints"]}
    for digit, joints in JOINTS.items():
        for joint, (lo, hi) in zip(joints, LIMITS_DEG[digit]):
            np.testing.assert_allclose(np.degrees(limits[f"{digit}_{joint}"]), (lo, hi), atol=1e-12)


def test_json_masses_lengths_and_inertias(described):
    bodies = {b["name"]: b for b in described["bodies"]}
    assert len(bodies) == 14
    total = 0.0
    for digit, lengths in LENGTHS.items():
        links = ("proximal", "distal") if digit == "thumb" else ("proximal", "middle", "distal")
        for link, length in zip(links, lengths):
            body = bodies[f"{digit}_{link}"]
            mass = DENSITY * math.pi * RADIUS**2 * length
            transverse = mass * RADIUS**2 / 4 + mass * length**2 / 12
            total += mass
            assert math.isclose(body["mass"], mass, rel_tol=1e-14)
            assert math.isclose(body["length"], length, rel_tol=1e-14)
            np.testing.assert_allclose(body["com"], [length / 2, 0, 0], rtol=0, atol=1e-17)
            np.testing.assert_allclose(body["inertia"], np.diag([mass * RADIUS**2 / 2, transverse, transverse]),
                                       rtol=1e-14, atol=1e-22)
    assert math.isclose(described["total_mass"], total, rel_tol=1e-14)
    assert math.isclose(described["total_mass"], 10 * 0.014577 + 4 * 0.010933, rel_tol=1e-4)  # docs/model.md, rounded


def test_text_shows_limits_in_degrees_and_the_masses():
    run = info()
    assert run.returncode == 0 and run.stderr == ""
    lines = run.stdout.splitlines()
    assert "14 joints in 5 digits" in lines[1]
    thumb_ip = next(line for line in lines if line.startswith("thumb") and "thumb_ip" in line)
    assert "[-80.0, 0.0] deg" in thumb_ip
    index_pip = next(line for line in lines if "index_pip" in line)
    assert "[0.0, 110.0] deg" in index_pip
    little_distal = next(line for line in lines if line.startswith("little_distal"))
    assert "0.03" in little_distal and "0.010933" in little_distal
    assert "total mass 0.189501 kg" in run.stdout


def test_json_of_the_double_pendulum():
    run = info("--urdf", str(DOUBLE_PENDULUM), "--json")
    assert run.returncode == 0 and run.stderr == ""
    described = json.loads(run.stdout)
    robot = yourdfpy.URDF.load(str(DOUBLE_PENDULUM), load_meshes=False, build_scene_graph=False).robot
    masses = {link.name: (link.inertial.mass if link.inertial else 0.0) for link in robot.links}
    assert described["nq"] == described["nv"] == 2
    assert described["joint_names"] == ["joint1", "joint2"]
    assert described["digits"] == {"joint": ["joint1", "joint2"]}
    assert [(b["name"], b["mass"]) for b in described["bodies"]] == [("link1", masses["link1"]),
                                                                     ("link2", masses["link2"])]
    assert math.isclose(described["total_mass"], sum(masses.values()), rel_tol=1e-14)
    assert math.isclose(described["moving_mass"], masses["link1"] + masses["link2"], rel_tol=1e-14)
    com = {link.name: link.inertial.origin[:3, 3].tolist() for link in robot.links if link.inertial}
    assert [b["com"] for b in described["bodies"]] == [com["link1"], com["link2"]]


def test_bad_urdf_gives_one_line_and_status_2():
    bad = Path(__file__).with_name("bad_urdfs") / "negative_mass.urdf"
    run = info("--urdf", str(bad), "--json")
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.splitlines() == [run.stderr.strip()]
    assert run.stderr.startswith(f"prosthand info: error: {bad}: link 'thumb_proximal' inertial: ")
    assert "Traceback" not in run.stderr


def test_allegro_needs_the_lenient_option():
    refused = info("--urdf", str(ALLEGRO))
    assert refused.returncode == 2 and len(refused.stderr.splitlines()) == 1
    assert "--lenient-inertia" in refused.stderr
    accepted = info("--urdf", str(ALLEGRO), "--lenient-inertia", "--json")
    assert accepted.returncode == 0
    warnings = accepted.stderr.splitlines()
    assert warnings and all(w.startswith("prosthand: warning: ") for w in warnings)
    robot = yourdfpy.URDF.load(str(ALLEGRO), load_meshes=False, build_scene_graph=False).robot
    moments = [np.linalg.eigvalsh(link.inertial.inertia) for link in robot.links if link.inertial]
    breaking = sum(c > a + b for a, b, c in moments)
    assert breaking > 0 and sum("triangle inequality" in w for w in warnings) == breaking
    assert json.loads(accepted.stdout)["nq"] == 16


def test_a_finished_command_still_runs_the_exit_handlers_and_flushes_its_output(tmp_path):
    """The entry point ends the process without the interpreter's teardown (prosthand._entry._end): what an exit
    owes is still done, with a buffered standard output (a pipe, PYTHONUNBUFFERED unset): the atexit handlers run
    (one registered by a sitecustomize writes a file and prints a line) and all of it reaches the pipe (the JSON
    parsed here, its joints checked against the URDF's, then the handler's line)."""
    import os

    site = tmp_path / "site"
    site.mkdir()
    mark = tmp_path / "atexit-ran"
    (site / "sitecustomize.py").write_text(f"import atexit, pathlib\n"
                                           f"atexit.register(print, 'printed at exit')\n"
                                           f"atexit.register(pathlib.Path({str(mark)!r}).write_text, 'yes')\n")
    env = {key: value for key, value in os.environ.items() if key != "PYTHONUNBUFFERED"}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))
    proc = subprocess.run([sys.executable, "-m", "prosthand", "info", "--json"], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    document, end = json.JSONDecoder().raw_decode(proc.stdout)
    joints = [j.name for j in yourdfpy.URDF.load(str(Path(__file__).parents[1] / "urdf" / "prosthand.urdf"),
                                                   load_meshes=False).robot.joints if j.type != "fixed"]
    assert sorted(document["joint_names"]) == sorted(joints) and mark.read_text() == "yes"
    assert proc.stdout[end:].strip() == "printed at exit"


def test_the_command_run_from_another_program_or_a_profiler_returns_to_it(tmp_path):
    """Only a process that is prosthand's own program ends at once: run by runpy from a script, the command
    returns its status to the script, and under cProfile the profile is written after it."""
    script = ("import runpy, sys\nsys.argv = ['prosthand', 'info', '--json']\n"
              "try:\n    runpy.run_module('prosthand', run_name='__main__')\n"
              "except SystemExit as stop:\n    print('caller continues', stop.code)\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.rstrip().endswith("caller continues 0"), proc.stderr
    profile = tmp_path / "prof.out"
    proc = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(profile), "-m", "prosthand", "info", "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and json.loads(proc.stdout)["joint_names"], proc.stderr
    import pstats

    assert pstats.Stats(str(profile)).total_calls > 0


def test_a_closed_standard_output_is_not_an_error():
    """`prosthand info >&-`: nothing to print to; the command still succeeds, with nothing on stderr."""
    proc = subprocess.run(f"{sys.executable} -m prosthand info >&-", shell=True, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
