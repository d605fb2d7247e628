"""Issue 12, inputs: files that are not regular or too large, hostile .npz files, option values that
would make a run endless or overflow, [plan] typos, and the errors' wording (items 7-9, 11, 17-19)."""

from __future__ import annotations

import io
import os
import struct
import subprocess
import sys
import textwrap
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

import prosthand
from prosthand import ConfigError, InputError, SimulationError
from prosthand._reading import MAX_NPZ_MEMBERS, read_regular
from prosthand.cli import main
from prosthand.cli.scene import MAX_RESULTS_BYTES, read_results
from prosthand.config import MAX_CONFIG_BYTES, SimulateConfig, from_dict, load_config
from prosthand.control import Controller, PDController
from prosthand.experiment import build_controller, build_plan, identifiable_estimates, run
from prosthand.planning import JointCubicPlan, PaperScenario, paper_plan
from prosthand.simulation import Perturbation, PlantOptions, SimulationOptions, perturbed_hand, simulate
from prosthand.simulation import simulator
from prosthand.simulation.simulator import sampled_stability

ONE_JOINT_URDF = """<?xml version="1.0"?><robot name="one"><link name="base"/>
<link name="arm"><inertial><origin xyz="0.05 0 0"/><mass value="0.1"/>
<inertia ixx="1e-5" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="swing" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""


@pytest.fixture(scope="module")
def one_joint(tmp_path_factory) -> prosthand.Hand:
    path = tmp_path_factory.mktemp("one") / "one.urdf"
    path.write_text(ONE_JOINT_URDF)
    return prosthand.load_hand(path)


@pytest.fixture(scope="module")
def plan(hand):
    return paper_plan(hand)


def save_results(path: Path, hand, samples: int = 5, compressed: bool = True) -> Path:
    t = np.linspace(0.0, 1.0, samples)
    q = np.zeros((samples, hand.nq))
    (np.savez_compressed if compressed else np.savez)(path, t=t, q=q, joint_names=np.array(hand.joint_names),
                                                      urdf=np.array(""))
    return path


def scene_error(results: Path, tmp_path: Path, capsys) -> str:
    """`prosthand scene --from results`: exit status 2 and one line on stderr (returned); nothing written."""
    out = tmp_path / "scene.html"
    assert main(["scene", "--from", str(results), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"prosthand scene: error: {results}: "), err
    assert not out.exists()
    return err


# item 7: regular files only, bounded -----------------------------------------------------------------

def test_fifos_are_refused_without_blocking(tmp_path):
    """A FIFO with no writer would block open() forever: refused by both readers, and also when the path
    becomes a FIFO between the check and the open (the open is non-blocking, fstat decides)."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    script = textwrap.dedent(f"""
        import os, stat
        import prosthand._reading as reading
        from prosthand.config import load_config
        from prosthand.cli.scene import MAX_RESULTS_BYTES, read_results
        from prosthand.errors import ProsthandError
        fifo = {str(fifo)!r}
        for read in (load_config, read_results):
            try:
                read(fifo)
            except ProsthandError as exc:
                print(type(exc).__name__, exc)
        real_stat = os.stat
        def regular_stat(path, *args, **kwargs):  # the race: a regular file when checked, a FIFO when opened
            return os.stat_result((stat.S_IFREG | 0o644,) + tuple(real_stat(path))[1:])
        reading.os.stat = regular_stat
        try:
            load_config(fifo)
        except ProsthandError as exc:
            print(type(exc).__name__, exc)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines == [f"ConfigError {fifo}: is a FIFO (named pipe); expected a regular file",
                     f"InputError {fifo}: is a FIFO (named pipe); expected a regular file",
                     f"ConfigError {fifo}: is a FIFO (named pipe); expected a regular file"]


@pytest.mark.parametrize("make, message", [
    (lambda tmp: tmp, "is a folder; expected a regular file"),
    (lambda tmp: Path("/dev/zero"), "is a character device; expected a regular file"),
    (lambda tmp: tmp / "missing.toml", "cannot be read (No such file or directory)"),
])
def test_config_path_that_is_not_a_regular_file(tmp_path, make, message):
    path = make(tmp_path)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == f"{path}: {message}"


def test_oversized_files_are_refused_unread(tmp_path, capsys):
    """Sparse files one byte over each limit (no disk used): refused by their size, before any read."""
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(MAX_CONFIG_BYTES + 1)
    with pytest.raises(ConfigError, match=f"is {MAX_CONFIG_BYTES + 1} bytes; configurations over "
                                          f"{MAX_CONFIG_BYTES} bytes are refused"):
        load_config(big)
    results = tmp_path / "results.npz"
    with open(results, "wb") as f:
        f.write(b"PK\x03\x04")
        f.truncate(MAX_RESULTS_BYTES + 1)
    assert f"is {MAX_RESULTS_BYTES + 1} bytes; results files over {MAX_RESULTS_BYTES} bytes are refused" in \
        scene_error(results, tmp_path, capsys)


def test_a_file_growing_while_read_is_read_no_further_than_the_limit(tmp_path, monkeypatch):
    """fstat saw 10 bytes; the file has a million: at most limit + 1 bytes are read, then refused."""
    path = tmp_path / "growing.toml"
    path.write_bytes(b"#" * 1_000_000)
    real_fstat = os.fstat
    monkeypatch.setattr("prosthand._reading.os.fstat",
                        lambda fd: os.stat_result(tuple(real_fstat(fd))[:6] + (10,) + tuple(real_fstat(fd))[7:]))
    with pytest.raises(ConfigError, match="grew over 100 bytes while read"):
        read_regular(path, 100, lambda m: ConfigError(str(path), m))


def test_config_path_of_the_wrong_type():
    with pytest.raises(ConfigError, match="expected a file path, got int"):
        load_config(3)


def test_config_that_is_not_utf8(tmp_path):
    path = tmp_path / "latin1.toml"
    data = 'controller = "pd" # café\n'.encode("latin-1")
    path.write_bytes(data)
    with pytest.raises(ConfigError, match=f"byte 0xe9 at offset {data.index(0xe9)} is not UTF-8"):
        load_config(path)


# item 8: scene --from a hostile .npz ------------------------------------------------------------------

def _raw_zip(members: list[tuple[str, bytes, int, int]]) -> bytes:
    """A zip of raw deflate streams, each (name, stream, declared uncompressed size, CRC): the writer of a
    hostile file need not compress anything honestly (local headers, central directory, end record)."""
    local, central = b"", b""
    for name, stream, size, crc in members:
        n = name.encode()
        central += struct.pack("<4s6H3L5H2L", b"PK\x01\x02", 20, 20, 0, 8, 0, 0, crc, len(stream), size, len(n),
                               0, 0, 0, 0, 0, len(local)) + n
        local += struct.pack("<4s5H3L2H", b"PK\x03\x04", 20, 0, 8, 0, 0, crc, len(stream), size, len(n), 0) + n + stream
    return local + central + struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, len(members), len(members), len(central),
                                         len(local), 0)


def _npy_header(shape: tuple[int, ...]) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buf.getvalue()


def test_zip_bomb_is_refused_before_inflating(tmp_path, hand, capsys):
    """3 MB of deflate inflating to 3 GiB of zeros behind a valid .npy header (built from one compressed
    1 MiB block of zeros repeated: a full flush makes each block independent of the ones before)."""
    size = 3 * 2**30
    header = _npy_header((size // 8,))
    packer = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = packer.compress(header) + packer.flush(zlib.Z_FULL_FLUSH)
    block = packer.compress(bytes(2**20)) + packer.flush(zlib.Z_FULL_FLUSH)
    stream = head + block * (size // 2**20) + packer.flush()
    assert 2e6 < len(stream) < 4e6
    good = io.BytesIO()
    np.savez(good, joint_names=np.array(hand.joint_names))
    names = zipfile.ZipFile(good).read("joint_names.npy")
    path = tmp_path / "bomb.npz"
    path.write_bytes(_raw_zip([("t.npy", stream, len(header) + size, 0),
                               ("joint_names.npy", zlib.compress(names)[2:-4], len(names), zlib.crc32(names))]))
    err = scene_error(path, tmp_path, capsys)
    assert "member 't.npy' inflates to 3221225600 bytes" in err and "are refused" in err


def test_npy_header_claiming_1e12_elements(tmp_path, hand, capsys):
    """A well-formed zip (valid CRCs) whose t.npy header claims 1e12 float64 for its 5."""
    honest = io.BytesIO()
    np.save(honest, np.linspace(0.0, 1.0, 5))
    header, claim = _npy_header((5,)), _npy_header((10**12,))
    assert len(claim) == len(header) and honest.getvalue().startswith(header)
    path = tmp_path / "results.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("t.npy", claim + honest.getvalue()[len(header):])
        names = io.BytesIO()
        np.save(names, np.array(hand.joint_names))
        archive.writestr("joint_names.npy", names.getvalue())
    err = scene_error(path, tmp_path, capsys)
    assert "member 't.npy' claims shape (1000000000000,) of float64 (8000000000000 bytes) but holds 40" in err


def test_members_that_are_not_npy(tmp_path, hand, capsys):
    path = save_results(tmp_path / "results.npz", hand)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr("notes.txt", "hello")
    assert "member 'notes.txt' is not an .npy array" in scene_error(path, tmp_path, capsys)


def test_too_many_members(tmp_path, hand, capsys):
    path = tmp_path / "many.npz"
    np.savez(path, **{f"a{k}": np.zeros(1) for k in range(MAX_NPZ_MEMBERS + 1)})
    assert f"has {MAX_NPZ_MEMBERS + 1} members; more than {MAX_NPZ_MEMBERS} are refused" in \
        scene_error(path, tmp_path, capsys)


def test_truncated_zip(tmp_path, hand, capsys):
    path = save_results(tmp_path / "results.npz", hand, samples=2000)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    assert "is not a readable .npz of plain arrays (no end-of-archive record at its end: truncated?)" in \
        scene_error(path, tmp_path, capsys)


def test_bad_crc_names_the_member(tmp_path, hand, capsys):
    path = save_results(tmp_path / "results.npz", hand, compressed=False)
    data = bytearray(path.read_bytes())
    at = data.index(_npy_header((5,))) + len(_npy_header((5,))) + 8  # t[1] = 0.25, stored
    data[at + 7] ^= 0x01
    path.write_bytes(bytes(data))
    err = scene_error(path, tmp_path, capsys)
    assert "member 't.npy'" in err and "(Bad CRC-32 for file 't.npy')" in err


def test_object_members_are_refused_unloaded(tmp_path, hand):
    path = tmp_path / "objects.npz"
    np.savez(path, t=np.zeros(2), q=np.zeros((2, hand.nq)), joint_names=np.array(hand.joint_names, dtype=object))
    with pytest.raises(InputError, match="member 'joint_names.npy' holds Python objects"):
        read_results(str(path))


def test_a_checked_results_file_still_reads(tmp_path, hand):
    t, q, names, urdf = read_results(str(save_results(tmp_path / "ok.npz", hand, samples=7)))
    assert t.shape == (7,) and q.shape == (7, hand.nq) and names == hand.joint_names and urdf == ""


# item 9: options that make a run impossible, refused before it ----------------------------------------

@pytest.mark.parametrize("table, key", [
    ({"simulation": {"control": "sampled", "rate": 1e9}}, "simulation.rate"),
    ({"simulation": {"control": "sampled", "rate": 1e4, "dt": 1e-9}}, "simulation.dt"),
    ({"simulation": {"reference_spacing": 1e-9}}, "simulation.reference_spacing"),
    ({"plan": {"tf": 1e300}}, "plan.tf"),
    ({"plan": {"t0": -1e300}}, "plan.t0"),
    ({"plan": {"tf": 1e-300}}, "plan.tf"),
    ({"simulation": {"fixed_step": 1e-9}}, "simulation.fixed_step"),
    ({"simulation": {"max_step": 1e-9}}, "simulation.max_step"),
    ({"simulation": {"tolerance": 1e-15}}, "simulation.tolerance"),
    ({"simulation": {"velocity_scale": 1e300}}, "simulation.velocity_scale"),
    ({"simulation": {"initial_step": 1e-300}}, "simulation.initial_step"),
    ({"simulation": {"duration": 1e300}}, "simulation.duration"),
    ({"simulation": {"duration": 1e-300}}, "simulation.duration"),
    ({"simulation": {"max_speed": 1e300}}, "simulation.max_speed"),
    ({"simulation": {"output_rate": 1e9}}, "simulation.output_rate"),
    ({"simulation": {"noise_rate": 1e9}}, "simulation.noise_rate"),
])
def test_impossible_options_name_their_key(table, key):
    with pytest.raises(ConfigError) as info:
        from_dict(table)
    assert info.value.key == key


def test_memory_budgets_for_the_hand_are_checked_before_the_run(hand, monkeypatch):
    """Within the counts (5e7 output samples) but 84 GB of results for 14 joints and 140 estimates."""
    monkeypatch.setattr(simulator, "_continuous", None)  # nothing may start to run
    config = from_dict({"simulation": {"duration": 1e5, "reference_spacing": 0.1, "max_step": 0.1,
                                       "noise_rate": 100.0}})
    with pytest.raises(ConfigError) as info:
        run(hand, config)
    assert info.value.key == "simulation.output_rate" and "GiB" in str(info.value)


def test_a_run_outgrowing_its_step_log_stops_with_its_results(hand, plan, monkeypatch):
    """The log's budget at a few dozen steps: the adaptive transient needs more."""
    monkeypatch.setattr(simulator, "MAX_ARRAY_BYTES", 150_000)
    law = build_controller(hand, SimulateConfig())
    options = SimulationOptions(duration=0.5, output_rate=10.0)
    with pytest.raises(SimulationError, match=r"more than 43 steps by t = .* raise the tolerance") as info:
        simulate(hand, law, plan, options)
    assert info.value.partial is not None and info.value.partial.t[-1] < 0.5


def test_duration_from_the_command_line_is_bounded(capsys):
    assert main(["simulate", "--no-files", "--duration", "1e-300"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "simulation.duration: 1e-300 s is outside [1e-06, 100000] s" in err


# item 11: [plan] keys ----------------------------------------------------------------------------------

def test_plan_digit_typo_is_an_error(hand):
    config = from_dict({"plan": {"pinky": {"start": [0.05, 0.08]}}})
    with pytest.raises(ConfigError) as info:
        build_plan(hand, config)
    assert info.value.key == "plan.pinky"
    message = str(info.value)
    assert "expected t0, tf or a digit of" in message and "(thumb, index, middle, ring, little)" in message


def test_plan_digits_on_a_hand_without_the_papers_digits(one_joint):
    with pytest.raises(ConfigError, match=r"plan.index: unknown key; .* \(swing\)"):
        build_plan(one_joint, from_dict({"plan": {"index": {"end": [0.02, 0.06]}}}))
    with pytest.raises(ConfigError, match="plan.swing: digit targets need the paper's task-space plan.*takes only "
                                          "plan.t0 and plan.tf"):
        build_plan(one_joint, from_dict({"plan": {"swing": {"start": [0.05, 0.0], "end": [0.04, 0.02]}}}))
    cubic, scenario = build_plan(one_joint, from_dict({"plan": {"t0": 1.0, "tf": 3.0}}))
    assert scenario == "joint-cubic" and (cubic.t0, cubic.tf) == (1.0, 3.0)


# item 17: noise, gains, scales, disturbances ------------------------------------------------------------

@pytest.mark.parametrize("table, key", [
    ({"plant": {"noise_q": float("nan")}}, "plant.noise_q"),
    ({"plant": {"noise_v": float("inf")}}, "plant.noise_v"),
    ({"plant": {"noise_v": -1.0}}, "plant.noise_v"),
    ({"gains": {"KD": 1e300}}, "gains.KD"),
    ({"gains": {"Lambda": 1e300}}, "gains.Lambda"),
    ({"gains": {"Gamma_inv": [[1e300]]}}, "gains.Gamma_inv"),
    ({"gains": {"Kp": float("nan")}}, "gains.Kp"),
    ({"plant": {"mass_scale": 1e300}}, "plant.mass_scale"),
    ({"plant": {"mass_scale": 1e-300}}, "plant.mass_scale"),
    ({"plant": {"mass_scale": {"little": 1e300}}}, "plant.mass_scale.little"),
    ({"plant": {"inertia_scale": float("inf")}}, "plant.inertia_scale"),
    ({"plant": {"disturbance": {"bias": float("nan")}}}, "plant.disturbance.bias"),
    ({"plant": {"disturbance": {"amplitude": [0.0, float("inf")]}}}, "plant.disturbance.amplitude"),
    ({"plant": {"disturbance": {"bias": 1e300}}}, "plant.disturbance.bias"),
    ({"plant": {"disturbance": {"frequency": 1e300}}}, "plant.disturbance.frequency"),
])
def test_out_of_range_plant_and_gain_values(table, key):
    with pytest.raises(ConfigError) as info:
        from_dict(table)
    assert info.value.key == key


def test_mass_scale_override_is_checked(capsys):
    with pytest.raises(ConfigError, match=r"plant.mass_scale: 1e\+300 is outside \[1e-06, 1e\+06\]"):
        SimulateConfig().with_options(mass_scale=1e300)
    assert main(["simulate", "--no-files", "--mass-scale", "1e300"]) == 2
    assert "plant.mass_scale: 1e+300 is outside" in capsys.readouterr().err
    assert SimulateConfig().with_options(mass_scale=2.0).plant.perturbation.mass_scale == 2.0


# item 19: which value caused a non-finite torque; no numpy warnings -------------------------------------

def test_initial_state_out_of_range():
    with pytest.raises(ConfigError, match=r"simulation.q0: entry 2 is 1e\+300; expected finite angles"):
        SimulationOptions(q0=(0.0, 0.0, 1e300))
    with pytest.raises(ConfigError, match="simulation.v0: entry 0 is nan"):
        SimulationOptions(v0=(float("nan"),))


class _LogOfQ(Controller):
    """PD, plus log(q - 1) on one joint: NaN (and numpy's 'invalid value' warning) at q = 0."""

    name = "log"

    def __init__(self, nv: int, joint: int) -> None:
        self.nv, self.joint, self.state_names = nv, joint, []

    def output(self, t, q, v, qd, qd_dot, qd_ddot, state):
        tau = 0.05 * (qd - q) + 0.01 * (qd_dot - v)
        tau[self.joint] += np.log(q[self.joint] - 1.0)
        return tau, state

    def feedback_gains(self):
        return np.diag(np.full(self.nv, 0.05)), np.diag(np.full(self.nv, 0.01))


@pytest.mark.parametrize("control", ["continuous", "sampled"])
def test_non_finite_torque_names_the_joint_and_its_values_without_numpy_warnings(hand, plan, control):
    joint = hand.joint_names.index("ring_pip")
    q0 = np.zeros(hand.nv)
    q0[joint] = 0.25
    options = SimulationOptions(duration=0.1, control=control, rate=20000.0, q0=tuple(q0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # numpy's would raise here, not the SimulationError
        with pytest.raises(SimulationError) as info:
            simulate(hand, _LogOfQ(hand.nv, joint), plan, options)
    message = str(info.value)
    assert message.startswith("non-finite torque from the controller at t = 0 s, joint 'ring_pip' (")
    assert "tau[ring_pip] = nan N m" in message and "q[ring_pip] = 0.25 rad" in message
    assert "q_desired[ring_pip] = " in message and info.value.joint == "ring_pip"


class _SqrtBelow(_LogOfQ):
    """Finite where it starts (q = 0) but NaN just above: only its Jacobian in q sees it."""

    def output(self, t, q, v, qd, qd_dot, qd_ddot, state):
        tau = 0.05 * (qd - q) + 0.01 * (qd_dot - v)
        tau[self.joint] += np.sqrt(-q[self.joint])
        return tau, state

    _groups = None


def test_non_finite_jacobian_is_reported(hand, plan):
    law = _SqrtBelow(hand.nv, hand.joint_names.index("index_dip"))
    from prosthand.control import digit_groups

    law._groups = digit_groups(hand.digits, hand.nv)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(SimulationError, match=r"non-finite torque Jacobian from the controller at t = 0 s: "
                                                  r"d tau\[index_dip\] / d \w+ = nan"):
            simulate(hand, law, plan, SimulationOptions(duration=0.1))


def test_sampled_stability_of_a_non_finite_law_is_inf(hand, plan):
    class NanGains(PDController):
        def feedback_gains(self):
            return np.full((self.nv, self.nv), np.nan), np.eye(self.nv)

    z = np.zeros(hand.nv)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        radius = sampled_stability(hand, NanGains(hand.nv), 1000.0, z, z, tuple(x[0] for x in plan.sample(0.0)),
                                   np.zeros(0))
    assert radius == np.inf


# item 18: wrong argument types -------------------------------------------------------------------------

@pytest.mark.parametrize("call, name, expected", [
    (lambda h, p: run(h, None), "config", "expected a SimulateConfig"),
    (lambda h, p: run(None), "hand", "expected a prosthand.Hand"),
    (lambda h, p: run(h, SimulateConfig(), progress=3), "progress", "expected a function"),
    (lambda h, p: build_plan(h, {}), "config", "expected a SimulateConfig"),
    (lambda h, p: build_controller("hand", SimulateConfig()), "hand", "expected a prosthand.Hand"),
    (lambda h, p: identifiable_estimates(None, h), "result", "expected a SimulationResult"),
    (lambda h, p: simulate(h, None, p), "controller", "expected a prosthand.control.Controller"),
    (lambda h, p: simulate(h, PDController(h.nv), None), "plan", "expected a joint plan"),
    (lambda h, p: simulate(h, PDController(h.nv), p, {"duration": 1.0}), "options", "expected a SimulationOptions"),
    (lambda h, p: simulate(None, PDController(h.nv), p), "plant_hand", "expected a prosthand.Hand"),
    (lambda h, p: perturbed_hand(None, Perturbation()), "hand", "expected a prosthand.Hand"),
    (lambda h, p: paper_plan(h, {"tf": 3}), "scenario", "expected a PaperScenario"),
    (lambda h, p: p.limit_report(None), "hand", "expected a prosthand.Hand"),
    (lambda h, p: PDController(0), "nv", "expected an integer >= 1"),
    (lambda h, p: prosthand.control.ComputedTorqueController(None), "dynamics", "expected a model with nv"),
    (lambda h, p: SimulateConfig(plant=None), "plant", "expected a PlantOptions"),
    (lambda h, p: PlantOptions(noise_q="0.1"), "plant.noise_q", "expected a number"),
])
def test_wrong_argument_types_are_named(hand, plan, call, name, expected):
    with pytest.raises(prosthand.ProsthandError) as info:
        call(hand, plan)
    assert isinstance(info.value, (InputError, ConfigError))
    assert (info.value.name if isinstance(info.value, InputError) else info.value.key) == name
    assert expected in str(info.value)


def test_plan_with_non_finite_references(hand):
    class Broken:
        t0, tf = 0.0, 1.0

        def sample(self, t):
            t = np.atleast_1d(t)
            qd = np.zeros((t.size, hand.nv))
            qd[t > 0.5, 3] = np.inf
            return qd, qd, qd

    with pytest.raises(InputError, match=r"plan: q_desired is inf at t = 0.52 s, column 3"):
        simulate(hand, PDController(hand.nv), Broken(), SimulationOptions(duration=1.0))
    wrong = JointCubicPlan(["a", "b"], [0.0, 0.0], [0.1, 0.1], 0.0, 1.0)
    with pytest.raises(InputError, match=r"plan: sample\(t\) must return three \(51, 14\) arrays"):
        simulate(hand, PDController(hand.nv), wrong, SimulationOptions(duration=1.0))
    with pytest.raises(ConfigError, match="plan.t0"):
        PaperScenario.from_dict({"t0": 2e5, "tf": 2e5 + 1})


def test_result_load_checks_the_archive_as_scene_does(tmp_path, hand):
    """SimulationResult.load (and so `prosthand compare`) refuses what `scene --from` refuses, before loading."""
    from prosthand.simulation import SimulationResult

    header = _npy_header((10**12 // 8,))
    path = tmp_path / "claims.npz"
    payload = header + bytes(40)
    path.write_bytes(_raw_zip([("t.npy", zlib.compress(payload)[2:-4], len(payload), zlib.crc32(payload))]))
    with pytest.raises(InputError, match="claims.npz.*expected a prosthand simulation result"):
        SimulationResult.load(path)
    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="FIFO"):
        SimulationResult.load(fifo)
